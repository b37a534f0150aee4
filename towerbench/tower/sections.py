"""Equal-leg hot-rolled angle sections (GB/T 706-2016), in SI units.

Only the dimensions the geometry needs are kept: leg width ``b``, thickness ``t``, root radius ``r``
(not modelled in the collision geometry: the flanges are exact rectangles) and mass per metre.
"""

from __future__ import annotations

from dataclasses import dataclass

from towerbench.errors import ConfigError


@dataclass(frozen=True)
class AngleSection:
    """An equal-leg angle section.

    Attributes:
        name: Designation, e.g. ``"L125x10"``.
        b: Leg (flange) width in metres.
        t: Leg thickness in metres.
        r: Root (inner fillet) radius in metres.
        mass_per_m: Theoretical mass in kg/m.
    """

    name: str
    b: float
    t: float
    r: float
    mass_per_m: float

    @property
    def gauge(self) -> float:
        """Bolt gauge: distance of the bolt line from the heel (about 0.55 b, as in tower practice)."""
        return round(0.55 * self.b, 4)


# (b mm, t mm, r mm, kg/m) from GB/T 706-2016 table of equal angles
_TABLE_MM: dict[str, tuple[float, float, float, float]] = {
    "L40x4": (40, 4, 5.0, 2.422),
    "L45x5": (45, 5, 5.0, 3.369),
    "L50x5": (50, 5, 5.5, 3.770),
    "L56x5": (56, 5, 6.0, 4.251),
    "L63x5": (63, 5, 7.0, 4.822),
    "L63x6": (63, 6, 7.0, 5.721),
    "L70x5": (70, 5, 8.0, 5.397),
    "L75x6": (75, 6, 9.0, 6.905),
    "L80x7": (80, 7, 9.0, 8.525),
    "L90x8": (90, 8, 10.0, 10.946),
    "L100x10": (100, 10, 12.0, 15.120),
    "L110x10": (110, 10, 12.0, 16.690),
    "L125x10": (125, 10, 14.0, 19.133),
    "L140x12": (140, 12, 14.0, 25.522),
    "L160x14": (160, 14, 16.0, 33.987),
}

SECTIONS: dict[str, AngleSection] = {
    name: AngleSection(name, b / 1000.0, t / 1000.0, r / 1000.0, m) for name, (b, t, r, m) in _TABLE_MM.items()
}


def section(name: str) -> AngleSection:
    """Look up an angle section by designation.

    Args:
        name: Designation such as ``"L63x5"``.

    Returns:
        The section.

    Raises:
        ConfigError: If the designation is not in the table.
    """
    try:
        return SECTIONS[name]
    except KeyError:
        raise ConfigError(f"unknown angle section {name!r}; known: {', '.join(SECTIONS)}") from None
