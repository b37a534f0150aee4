"""Numbers reported in Liu et al. 2026 (Actuators 15, 285), Tables 2–4 and 6 — reported, never measured.

The leaderboard prints them next to the measured columns, marked with a dagger. The paper does not state
the unit of its path cost; towerbench measures the tool-tip path length in centimetres.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Footnote printed under every table that carries paper columns.
PAPER_FOOTNOTE = "† reported in Liu et al. 2026, Tables 2–4, not measured here; the paper's cost unit is not stated."

#: Paper row names in the paper's own table order.
PAPER_ALGORITHMS: tuple[str, ...] = (
    "A*",
    "Informed RRT*",
    "RRT* Connect",
    "BAS-RRT* Connect",
    "PRM-DNNCC",
    "MIT*",
    "BBI-RRT* Connect",
)


@dataclass(frozen=True)
class PaperRow:
    """One row of the paper's Tables 2–4 (50 runs per algorithm per region).

    Attributes:
        time_s: Mean planning time (s).
        time_sd_s: Standard deviation of the planning time (s).
        cost: Mean path cost (unit not stated in the paper).
        cost_sd: Standard deviation of the cost.
        success_pct: Success rate (%).
    """

    time_s: float
    time_sd_s: float
    cost: float
    cost_sd: float
    success_pct: float


def _rows(values: dict[str, tuple[float, float, float, float, float]]) -> dict[str, PaperRow]:
    return {name: PaperRow(*v) for name, v in values.items()}


#: Tables 2 (region 1), 3 (region 2) and 4 (region 3).
PAPER_TABLES: dict[int, dict[str, PaperRow]] = {
    1: _rows(
        {
            "A*": (10.58, 1.82, 46.89, 2.15, 100),
            "Informed RRT*": (7.40, 1.35, 51.71, 2.64, 92),
            "RRT* Connect": (1.22, 0.26, 62.83, 3.21, 100),
            "BAS-RRT* Connect": (0.63, 0.14, 51.71, 2.47, 100),
            "PRM-DNNCC": (0.85, 0.19, 49.22, 2.30, 98),
            "MIT*": (0.71, 0.16, 48.05, 2.11, 99),
            "BBI-RRT* Connect": (0.35, 0.08, 47.38, 1.86, 100),
        }
    ),
    2: _rows(
        {
            "A*": (1.74, 0.31, 33.52, 1.68, 100),
            "Informed RRT*": (0.96, 0.22, 35.51, 1.92, 98),
            "RRT* Connect": (0.61, 0.15, 41.54, 2.35, 100),
            "BAS-RRT* Connect": (0.49, 0.11, 40.36, 2.16, 100),
            "PRM-DNNCC": (0.56, 0.13, 36.88, 2.01, 97),
            "MIT*": (0.52, 0.12, 35.12, 1.85, 98),
            "BBI-RRT* Connect": (0.30, 0.07, 34.35, 1.71, 100),
        }
    ),
    3: _rows(
        {
            "A*": (1.19, 0.24, 30.89, 1.43, 100),
            "Informed RRT*": (0.88, 0.19, 33.36, 1.77, 96),
            "RRT* Connect": (0.52, 0.13, 45.60, 2.68, 100),
            "BAS-RRT* Connect": (0.39, 0.09, 41.56, 2.29, 100),
            "PRM-DNNCC": (0.45, 0.11, 34.61, 2.03, 96),
            "MIT*": (0.41, 0.10, 33.69, 1.88, 97),
            "BBI-RRT* Connect": (0.27, 0.06, 32.22, 1.54, 100),
        }
    ),
}


@dataclass(frozen=True)
class PaperTestARow:
    """One row of the paper's Table 6 (Test A on the physical robot).

    Attributes:
        time_s: Planning time (s).
        cost: Path cost (unit not stated).
        success_pct: Planning success (%).
        execution_pct: Execution success (%), where the paper gives one.
    """

    time_s: float
    cost: float
    success_pct: float
    execution_pct: float | None


#: Table 6 (Test A). BBI-RRT* Connect's execution rate is not given as a number in our source.
PAPER_TABLE6: dict[str, PaperTestARow] = {
    "RRT* Connect": PaperTestARow(1.12, 87.57, 100, 40),
    "BAS-RRT* Connect": PaperTestARow(0.93, 81.96, 100, 54),
    "PRM-DNNCC": PaperTestARow(1.01, 78.42, 100, 54),
    "MIT*": PaperTestARow(0.97, 75.61, 100, 64),
    "BBI-RRT* Connect": PaperTestARow(0.66, 71.89, 100, None),
}

#: towerbench planner name -> (paper row name, whether ours only stands in for the paper's algorithm).
PLANNER_TO_PAPER: dict[str, tuple[str, bool]] = {
    "bbirrt": ("BBI-RRT* Connect", False),
    "bas_rrt_star_connect": ("BAS-RRT* Connect", False),
    "rrt_star_connect": ("RRT* Connect", False),
    "informed_rrt_star": ("Informed RRT*", False),
    "a_star": ("A*", False),
    "ompl_prm_star": ("PRM-DNNCC", True),
    "ompl_bit_star": ("MIT*", True),
    "ompl_aorrtc": ("MIT*", True),
}

#: Fixed row order of the leaderboard; planners not listed follow alphabetically.
PLANNER_ORDER: tuple[str, ...] = (
    "bbirrt",
    "bbirrt_cost",
    "bbirrt_no_objective",
    "bbirrt_no_informed",
    "bas_rrt_star_connect",
    "rrt_star_connect",
    "informed_rrt_star",
    "a_star",
    "ompl_rrt_connect",
    "ompl_prm_star",
    "ompl_bit_star",
    "ompl_aorrtc",
)

#: The planner every other planner is rank-tested against.
REFERENCE_PLANNER = "bbirrt"


def display_name(planner: str) -> str:
    """The Algorithm column's label: the paper's name (``(stand-in)`` where ours substitutes) or our name."""
    if planner not in PLANNER_TO_PAPER:
        return planner
    name, stand_in = PLANNER_TO_PAPER[planner]
    return f"{name} (stand-in)" if stand_in else name


def paper_row(planner: str, region: int) -> PaperRow | None:
    """The paper's reported row for ``planner`` in ``region`` (None where the paper has none)."""
    entry = PLANNER_TO_PAPER.get(planner)
    if entry is None:
        return None
    return PAPER_TABLES.get(int(region), {}).get(entry[0])


def planner_sort_key(planner: str) -> tuple[int, str]:
    """Sort key: the fixed :data:`PLANNER_ORDER`, then by name."""
    try:
        return PLANNER_ORDER.index(planner), planner
    except ValueError:
        return len(PLANNER_ORDER), planner
