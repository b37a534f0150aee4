"""Progress of a benchmark job on stderr: trials done / total, rate and ETA (tqdm)."""

from __future__ import annotations

import sys
from typing import Any

from tqdm import tqdm


class TrialProgress:
    """A tqdm bar over trials; trials skipped on resume count as already done.

    Args:
        total: Trials in the job.
        done: Trials already finished (resumed).
        desc: Label (e.g. ``"bbirrt r2"``).
        enabled: False disables all output.
    """

    def __init__(self, total: int, done: int = 0, desc: str = "", enabled: bool = True) -> None:
        self._bar = tqdm(
            total=total,
            initial=done,
            desc=desc,
            unit="trial",
            file=sys.stderr,
            disable=not enabled,
            dynamic_ncols=True,
            smoothing=0.1,
            leave=True,
        )
        self._ok = 0
        self._n = 0

    def update(self, success: bool, **postfix: Any) -> None:
        """Count one finished trial (and show the running success rate of this session)."""
        self._n += 1
        self._ok += int(success)
        self._bar.set_postfix(sr=f"{100.0 * self._ok / self._n:.0f}%", **postfix, refresh=False)
        self._bar.update(1)

    def close(self) -> None:
        self._bar.close()

    def __enter__(self) -> TrialProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
