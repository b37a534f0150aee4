"""Which code ran: the git commit (and a dirty flag) of the towerbench checkout, when there is one.

A trial's identity includes the code that produced it, so results from different commits are never
mistaken for one another by resume or the leaderboard. An installed wheel outside a checkout has no commit
(``None``); the package version still identifies it.
"""

from __future__ import annotations

import subprocess
from functools import lru_cache
from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent


def _git(args: list[str], cwd: Path) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


@lru_cache(maxsize=1)
def code_revision() -> tuple[str | None, bool | None]:
    """``(commit, dirty)`` of the checkout this package is imported from, or ``(None, None)``.

    Only a checkout whose top level holds this very package directory counts: a wheel installed into a
    virtual environment that happens to live inside some git repository has no commit.
    """
    top = _git(["rev-parse", "--show-toplevel"], _PACKAGE_DIR)
    if top is None or (Path(top) / "towerbench").resolve() != _PACKAGE_DIR:
        return None, None
    commit = _git(["rev-parse", "HEAD"], _PACKAGE_DIR)
    if commit is None:
        return None, None
    status = _git(["status", "--porcelain", "--untracked-files=no"], _PACKAGE_DIR)
    return commit, (None if status is None else bool(status))
