"""Silence C-level stdout around PyBullet calls that print (import, connect, loadURDF)."""

from __future__ import annotations

import contextlib
import ctypes
import os
from collections.abc import Iterator


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence C-level stdout (PyBullet prints on connect and load) for the enclosed block."""
    try:
        fd = os.dup(1)
    except OSError:  # no usable stdout: nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            try:
                yield
            finally:
                _libc_fflush()  # C stdio may hold the text in its buffer when stdout is a pipe
                os.dup2(fd, 1)
    finally:
        os.close(fd)


def _libc_fflush() -> None:
    with contextlib.suppress(Exception):
        ctypes.CDLL(None).fflush(None)
