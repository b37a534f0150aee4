"""Parametric angle-steel lattice tower: sections, geometry primitives, config, parts, generator, regions, URDF."""

from towerbench.tower.config import BOLT_SPECS, BoltSpec, TowerConfig, bolt_spec
from towerbench.tower.generator import generate_tower
from towerbench.tower.parts import Bolt, Member, Plate, Tower
from towerbench.tower.primitives import KINDS, Box, Cylinder, Primitive
from towerbench.tower.regions import (
    CLIP_RADIUS,
    REACH_RADIUS,
    REGION_SPECS,
    SHOULDER_OFFSET,
    Region,
    RegionSpec,
    build_region,
    default_tower_config,
    get_region,
    region_primitives,
    shoulder_point,
)
from towerbench.tower.sections import SECTIONS, AngleSection, section
from towerbench.tower.urdf import BASE_LINK, primitives_from_urdf, tower_urdf, urdf_link_names, write_tower_urdf

__all__ = [
    "BASE_LINK",
    "BOLT_SPECS",
    "CLIP_RADIUS",
    "KINDS",
    "REACH_RADIUS",
    "REGION_SPECS",
    "SECTIONS",
    "SHOULDER_OFFSET",
    "AngleSection",
    "Bolt",
    "BoltSpec",
    "Box",
    "Cylinder",
    "Member",
    "Plate",
    "Primitive",
    "Region",
    "RegionSpec",
    "Tower",
    "TowerConfig",
    "bolt_spec",
    "build_region",
    "default_tower_config",
    "generate_tower",
    "get_region",
    "region_primitives",
    "section",
    "shoulder_point",
    "tower_urdf",
    "urdf_link_names",
    "write_tower_urdf",
    "primitives_from_urdf",
]
