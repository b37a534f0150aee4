"""BBI-RRT* Connect and its two ablations from the seed paper's comparison (Tables 2–4).

All three are :class:`~towerbench.planners.common.rrt_star_connect_core.RRTStarConnectCore` with
different switches; the algorithm, the parameters (and their ranges) and where we had to read the paper
are documented there.

* ``bbirrt`` — BBI-RRT* Connect: BAS + multi-constraint objective + informed sampling.
* ``bas_rrt_star_connect`` — BAS-RRT* Connect: BAS only.
* ``rrt_star_connect`` — RRT* Connect: none of the three.

Two more ablations show which ingredient buys what (issue 12): ``bbirrt_no_objective`` ("informed without
objective": BAS + informed, nearest-neighbour selection) and ``bbirrt_no_informed`` ("objective without
informed": BAS + objective, uniform sampling after the first solution). ``objective_cost: true`` on any of
them reads the objective as the cost the tree minimises (choose-parent and rewiring) instead of only the
node-selection rule; ``bbirrt_cost`` is BBI-RRT* Connect read that way (its own row in the leaderboard,
beside ``bbirrt``'s expansion-only reading).
"""

from __future__ import annotations

from typing import Any, ClassVar

from towerbench.planners.common.rrt_star_connect_core import RRTStarConnectCore


class BBIRRTStarConnect(RRTStarConnectCore):
    """Bidirectional Beetle-Informed RRT* Connect (the seed's method)."""

    name: ClassVar[str] = "bbirrt"
    defaults: ClassVar[dict[str, Any]] = {**RRTStarConnectCore.defaults}


class BASRRTStarConnect(RRTStarConnectCore):
    """BAS-RRT* Connect: BBI-RRT* Connect without the multi-constraint objective and informed phase."""

    name: ClassVar[str] = "bas_rrt_star_connect"
    defaults: ClassVar[dict[str, Any]] = {
        **RRTStarConnectCore.defaults,
        "multi_constraint": False,
        "informed": False,
    }


class RRTStarConnect(RRTStarConnectCore):
    """Plain bidirectional RRT* Connect (uniform sampling, nearest-neighbour selection)."""

    name: ClassVar[str] = "rrt_star_connect"
    defaults: ClassVar[dict[str, Any]] = {
        **RRTStarConnectCore.defaults,
        "bas": False,
        "multi_constraint": False,
        "informed": False,
    }


class BBIRRTNoObjective(RRTStarConnectCore):
    """Ablation "informed without objective": BBI-RRT* Connect with nearest-neighbour node selection."""

    name: ClassVar[str] = "bbirrt_no_objective"
    defaults: ClassVar[dict[str, Any]] = {**RRTStarConnectCore.defaults, "multi_constraint": False}


class BBIRRTNoInformed(RRTStarConnectCore):
    """Ablation "objective without informed": BBI-RRT* Connect without the informed phase."""

    name: ClassVar[str] = "bbirrt_no_informed"
    defaults: ClassVar[dict[str, Any]] = {**RRTStarConnectCore.defaults, "informed": False}


class BBIRRTCost(RRTStarConnectCore):
    """BBI-RRT* Connect with the multi-constraint objective as the tree's cost (choose-parent and rewiring)."""

    name: ClassVar[str] = "bbirrt_cost"
    defaults: ClassVar[dict[str, Any]] = {**RRTStarConnectCore.defaults, "objective_cost": True}
