"""Typed errors raised by towerbench.

Every error a user can cause (bad region, bad query, a start in collision, a corrupt asset, an unknown
planner, a malformed config) is a :class:`TowerbenchError` subclass, so the CLI can print a one-line
message and exit non-zero instead of a traceback.
"""

from __future__ import annotations


class TowerbenchError(Exception):
    """Base class of all user-facing towerbench errors."""


class UnknownRegionError(TowerbenchError, KeyError):
    """A region id that does not exist."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0]) if self.args else "unknown region"


class QueryError(TowerbenchError):
    """A query index out of range or a malformed query."""


class InvalidStateError(TowerbenchError):
    """A start or goal that cannot be planned from: collision, joint limits, unreachable.

    Attributes:
        which: ``"start"`` or ``"goal"``.
        reason: ``"collision"``, ``"joint_limits"``, ``"unreachable"`` or ``"out_of_bounds"``.
    """

    def __init__(self, which: str, reason: str, detail: str = "") -> None:
        self.which = which
        self.reason = reason
        msg = f"{which} is invalid: {reason}"
        super().__init__(f"{msg} ({detail})" if detail else msg)

    @property
    def status(self) -> str:
        """The planner status this error maps to (``invalid_start`` / ``invalid_goal``)."""
        return f"invalid_{self.which}"


class AssetError(TowerbenchError):
    """A missing or corrupt packaged asset (e.g. a query-set hash mismatch)."""


class UnknownPlannerError(TowerbenchError, KeyError):
    """A planner name that is not registered."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "unknown planner"


class PlannerLoadError(TowerbenchError):
    """A registered planner plugin that fails to import or is not a Planner."""


class ConfigError(TowerbenchError, ValueError):
    """A malformed configuration value (negative budget, bad space name, …)."""


class OutputError(TowerbenchError):
    """The output directory cannot be written (read-only, under a file, a full disk) or is in use."""
