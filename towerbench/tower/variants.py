"""Held-out tower variants: towers no default was tuned on, from the generator's own parameters.

Each variant changes one family of :class:`~towerbench.tower.config.TowerConfig` parameters of the
benchmark tower (:func:`~towerbench.tower.regions.default_tower_config`) and keeps its outline (height,
widths, panel heights), so the three regions stay where they are while the steel the arm meets differs:

* ``heavy_legs`` — heavier sections: L140×12 legs (14 mm thicker flanges around the heel) and L63×5 diagonals
  in every panel;
* ``bolts3`` — three bolts per bracing end at a 45 mm pitch, M20 bracing bolts (more and larger heads);
* ``k_bracing`` — K bracing in the lower two panels instead of X, with the strut a K needs at level 2
  (other member crossings near regions 1–2);
* ``wide_gauge`` — the bracing bolt line 90 mm from the heel instead of 78 mm and 15 cm node eccentricity
  (different member spacing at the nodes).

A variant's query sets are held out: they are generated and screened like the regions' own
(``towerbench gen-queries region=<N> variant=<name>``, files ``region<N>.<variant>.test.json``) and only ever
used as a test set.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

from towerbench.errors import ConfigError
from towerbench.tower.config import TowerConfig
from towerbench.tower.generator import generate_tower
from towerbench.tower.parts import Tower
from towerbench.tower.regions import default_tower_config

#: Parameter changes of each held-out variant relative to the benchmark tower.
TOWER_VARIANTS: dict[str, dict[str, Any]] = {
    "heavy_legs": {"leg_section": "L140x12", "diagonal_sections": ("L63x5",) * 5},
    "bolts3": {"bolts_per_end": 3, "bolt_pitch": 0.045, "bolt_bracing": "M20"},
    "k_bracing": {"bracing": ("K", "K", "X", "X", "K"), "strut_levels": (1, 2, 3, 5)},
    "wide_gauge": {"leg_gauge": 0.09, "node_eccentricity": 0.15},
}


def variant_names() -> list[str]:
    """Names of the held-out tower variants."""
    return sorted(TOWER_VARIANTS)


def variant_config(name: str) -> TowerConfig:
    """The tower configuration of variant ``name``.

    Raises:
        ConfigError: Unknown variant (the message lists them), or the generator refuses its parameters.
    """
    if name not in TOWER_VARIANTS:
        raise ConfigError(f"unknown tower variant {name!r}; choose one of {', '.join(variant_names())}")
    return dataclasses.replace(default_tower_config(), **TOWER_VARIANTS[name])


@functools.lru_cache(maxsize=4)
def variant_tower(name: str) -> Tower:
    """The generated tower of variant ``name`` (cached: towers are immutable)."""
    return generate_tower(variant_config(name))
