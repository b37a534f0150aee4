"""Parameters of the generated tower and its bolt sizes (see :mod:`towerbench.tower.generator`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from towerbench.errors import ConfigError
from towerbench.tower.sections import section


@dataclass(frozen=True)
class BoltSpec:
    """Hex bolt dimensions (m).

    Attributes:
        name: ``"M16"`` or ``"M20"``.
        d: Shank diameter.
        across_flats: Head and nut width across flats.
        head_height: Head height.
        nut_height: Nut height.
        protrusion: Shank length past the nut.
    """

    name: str
    d: float
    across_flats: float
    head_height: float
    nut_height: float
    protrusion: float

    @property
    def hex_radius(self) -> float:
        """Circumscribed radius of the hex head/nut (used as the cylinder radius, conservative)."""
        return self.across_flats / np.sqrt(3.0)


BOLT_SPECS: dict[str, BoltSpec] = {
    "M16": BoltSpec("M16", 0.016, 0.024, 0.010, 0.013, 0.015),
    "M20": BoltSpec("M20", 0.020, 0.030, 0.0125, 0.016, 0.018),
}


def bolt_spec(name: str) -> BoltSpec:
    """Look up a bolt size; raises :class:`ConfigError` for unknown sizes."""
    try:
        return BOLT_SPECS[name]
    except KeyError:
        raise ConfigError(f"unknown bolt size {name!r}; known: {', '.join(BOLT_SPECS)}") from None


@dataclass(frozen=True)
class TowerConfig:
    """Parameters of the modelled tower section (SI units).

    Attributes:
        height: Height of the modelled section (m).
        base_width: Distance between leg heels at the foot (m).
        top_width: Distance between leg heels at ``height`` (m).
        panel_heights: Heights of the panels from the foot up (must sum to ``height``).
        bracing: Per panel, ``"X"`` (two crossing diagonals bolted at the crossing) or ``"K"`` (two
            diagonals from the panel's lower leg nodes to the middle of the strut on top of the panel).
        strut_levels: Panel-boundary indices (0 = foot, ``len(panel_heights)`` = top) with horizontal struts.
        gusset_levels: Boundary indices where members connect through gusset plates (need a strut).
        splice_heights: Heights ``z`` where the legs are spliced with outer cover plates.
        leg_section: Leg angle section.
        strut_section: Horizontal strut section.
        diagonal_sections: Diagonal section per panel.
        plate_thickness: Gusset plate thickness (m).
        splice_plate_thickness: Splice cover plate thickness (m).
        splice_plate_length: Splice cover plate length along the leg (m).
        plate_edge: Edge distance of bolts in plates (m).
        bolt_bracing: Bolt size for bracing connections.
        bolt_leg: Bolt size for gusset-to-leg and splice connections.
        bolts_per_end: Bolts at each end of a bracing member at a leg node.
        bolt_pitch: Bolt pitch along members (m).
        bolt_end_distance: Distance from the last bolt to the member end (m).
        leg_gauge: Distance of the bracing bolt line from the leg heel (m).
        gusset_bolt_clearance: Bracing bolts on a gusset lie this far beyond the leg flange tip (m).
        node_eccentricity: Diagonal working points lie this far above/below the node along the leg (m).
        k_eccentricity: K diagonals meet the strut this far either side of its middle (m).
        top_strut_drop: The top strut sits this far below the top of the legs (m).
        corner_clearance: Minimal clearance kept in a leg's corner between adjacent faces (m).
    """

    height: float = 12.0
    base_width: float = 4.0
    top_width: float = 2.4
    panel_heights: tuple[float, ...] = (2.6, 2.4, 2.4, 2.3, 2.3)
    bracing: tuple[str, ...] = ("X", "X", "X", "X", "K")
    strut_levels: tuple[int, ...] = (1, 3, 5)
    gusset_levels: tuple[int, ...] = (1,)
    splice_heights: tuple[float, ...] = (3.25,)
    leg_section: str = "L125x10"
    strut_section: str = "L63x5"
    diagonal_sections: tuple[str, ...] = ("L63x5", "L63x5", "L50x5", "L50x5", "L50x5")
    plate_thickness: float = 0.008
    splice_plate_thickness: float = 0.010
    splice_plate_length: float = 0.5
    plate_edge: float = 0.035
    bolt_bracing: str = "M16"
    bolt_leg: str = "M20"
    bolts_per_end: int = 2
    bolt_pitch: float = 0.05
    bolt_end_distance: float = 0.03
    leg_gauge: float = 0.078
    gusset_bolt_clearance: float = 0.05
    node_eccentricity: float = 0.10
    k_eccentricity: float = 0.10
    top_strut_drop: float = 0.07
    corner_clearance: float = 0.003

    def __post_init__(self) -> None:
        # accept lists (e.g. from Hydra) but store tuples so the config is hashable and immutable
        for name in (
            "panel_heights",
            "bracing",
            "strut_levels",
            "gusset_levels",
            "splice_heights",
            "diagonal_sections",
        ):
            object.__setattr__(self, name, tuple(getattr(self, name)))

    def validate(self) -> None:
        """Raise :class:`ConfigError` for inconsistent parameters."""
        n = len(self.panel_heights)
        if self.height <= 0 or self.base_width <= 0 or self.top_width <= 0:
            raise ConfigError("height, base_width and top_width must be positive")
        if n == 0 or any(h <= 0 for h in self.panel_heights):
            raise ConfigError("panel_heights must be a non-empty list of positive heights")
        if abs(sum(self.panel_heights) - self.height) > 1e-6:
            raise ConfigError(f"panel_heights sum to {sum(self.panel_heights)}, height is {self.height}")
        if len(self.bracing) != n or len(self.diagonal_sections) != n:
            raise ConfigError("bracing and diagonal_sections need one entry per panel")
        for p, pat in enumerate(self.bracing):
            if pat not in ("X", "K"):
                raise ConfigError(f"bracing pattern {pat!r} of panel {p} is not 'X' or 'K'")
            if pat == "K" and p + 1 not in self.strut_levels:
                raise ConfigError(f"K panel {p} needs a strut at level {p + 1}")
        if any(k < 1 or k > n for k in self.strut_levels):
            raise ConfigError("strut_levels must be in 1..len(panel_heights)")
        if any(k not in self.strut_levels for k in self.gusset_levels):
            raise ConfigError("every gusset level needs a strut")
        if any(not 0.5 < z < self.height - 0.5 for z in self.splice_heights):
            raise ConfigError("splice_heights must lie inside the section, 0.5 m from its ends")
        if self.bolts_per_end < 1:
            raise ConfigError("bolts_per_end must be >= 1")
        for s in (self.leg_section, self.strut_section, *self.diagonal_sections):
            section(s)
        bolt_spec(self.bolt_bracing)
        bolt_spec(self.bolt_leg)
