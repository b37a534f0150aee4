"""Collision/visual geometry and inertia of the climbing robot: the single source of truth.

Every link lists its collision primitives in its own link frame (URDF link frames coincide with the MDH
frames of :mod:`.mdh`; ``base_link`` is MDH frame 0; ``tool`` sits at the TCP). :mod:`.urdf` turns this
data into URDF and the sphere-based collision checker reads the same data, so keep it data.

Frames of the climbing platform (``mount`` = the leg frame, z up along the leg, x towards the tower
interior): the angle-steel leg's heel lies on the z axis and its two legs extend 0.125 m towards +x +-y,
so all robot geometry stays at ``x < -0.03`` (outside the leg), apart from the arm when it reaches.

Arm sizing follows a 5-6 kg payload arm of 0.47 m reach: radii 0.06 (base/link1), 0.05 (upper arm),
0.045 (forearm), 0.04 (wrist), 0.035 (flange), 0.012 (socket-wrench tool).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from towerbench.robot.mdh import FOREARM, SHOULDER_HEIGHT, TOOL_LENGTH, UPPER_ARM, WRIST_TO_FLANGE

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Capsule:
    """Solid capsule: all points within ``radius`` of the segment ``p0``-``p1`` (link frame)."""

    p0: Vec3
    p1: Vec3
    radius: float

    @property
    def volume(self) -> float:
        h = float(np.linalg.norm(np.subtract(self.p1, self.p0)))
        return np.pi * self.radius**2 * h + 4.0 / 3.0 * np.pi * self.radius**3


@dataclass(frozen=True)
class Cylinder:
    """Solid cylinder of ``radius`` whose axis runs from ``p0`` to ``p1`` (flat ends at both points)."""

    p0: Vec3
    p1: Vec3
    radius: float

    @property
    def volume(self) -> float:
        return np.pi * self.radius**2 * float(np.linalg.norm(np.subtract(self.p1, self.p0)))


@dataclass(frozen=True)
class Box:
    """Solid box: ``center``, ``half_extents`` and rotation ``rpy`` (URDF roll-pitch-yaw, fixed axes)."""

    center: Vec3
    half_extents: Vec3
    rpy: Vec3 = (0.0, 0.0, 0.0)

    @property
    def volume(self) -> float:
        return 8.0 * float(np.prod(self.half_extents))


Primitive = Capsule | Cylinder | Box


@dataclass(frozen=True)
class LinkGeometry:
    """Collision primitives, colour (RGBA) and mass (kg, spread uniformly over the primitives' volume)."""

    name: str
    primitives: tuple[Primitive, ...]
    rgba: tuple[float, float, float, float]
    mass: float


_GREY = (0.55, 0.57, 0.60, 1.0)
_DARK = (0.20, 0.22, 0.25, 1.0)
_ORANGE = (0.95, 0.55, 0.10, 1.0)
_WHITE = (0.92, 0.92, 0.90, 1.0)
_BLUE = (0.20, 0.40, 0.70, 1.0)

#: Body of the climbing platform (platform frame): x in [-0.29, -0.05], centred on the leg in y.
PLATFORM_BODY = Box(center=(-0.17, 0.0, 0.0), half_extents=(0.12, 0.14, 0.15))
#: Height of the arm's base_link (top face of the body) and its x position, in the platform frame.
ARM_MOUNT_XYZ: Vec3 = (-0.17, 0.0, 0.15)


def base_pose(climb: float = 0.0) -> np.ndarray:
    """Pose (4x4) of base_link (MDH frame 0) in the ``mount`` frame with the platform at ``climb``."""
    pose = np.eye(4)
    pose[:3, 3] = ARM_MOUNT_XYZ
    pose[2, 3] += climb
    return pose


#: Height of the upper gripper above the platform frame at ``lead_screw = 0``.
UPPER_GRIPPER_Z = 0.35

_FLANGE_CAP = 0.035  # flange radius; the link6 capsule ends exactly at the flange face

LINKS: tuple[LinkGeometry, ...] = (
    LinkGeometry("mount", (), _GREY, 0.0),
    LinkGeometry(
        "platform",
        (
            PLATFORM_BODY,
            # Lower gripper jaws clamped on the leg's outer faces; kept at x <= -0.03 (clear of the heel).
            Box(center=(-0.04, 0.055, 0.0), half_extents=(0.01, 0.02, 0.05)),
            Box(center=(-0.04, -0.055, 0.0), half_extents=(0.01, 0.02, 0.05)),
        ),
        _BLUE,
        12.0,
    ),
    LinkGeometry(
        "upper_gripper",
        (
            # Slim body between the arm column (x <= -0.11) and the leg; 2 cm clear of link1.
            Box(center=(-0.065, 0.0, 0.0), half_extents=(0.025, 0.09, 0.05)),
            Box(center=(-0.035, 0.055, 0.0), half_extents=(0.005, 0.02, 0.04)),
            Box(center=(-0.035, -0.055, 0.0), half_extents=(0.005, 0.02, 0.04)),
        ),
        _ORANGE,
        3.0,
    ),
    LinkGeometry("base_link", (Cylinder((0.0, 0.0, 0.0), (0.0, 0.0, 0.10), 0.07),), _DARK, 3.0),
    # Column from the base up to the shoulder (frame 1 is at the shoulder, SHOULDER_HEIGHT above base).
    LinkGeometry("link1", (Capsule((0.0, 0.0, 0.11 - SHOULDER_HEIGHT), (0.0, 0.0, 0.0), 0.06),), _WHITE, 3.5),
    # Upper arm along +x2 from the shoulder to the elbow.
    LinkGeometry("link2", (Capsule((0.0, 0.0, 0.0), (UPPER_ARM, 0.0, 0.0), 0.05),), _GREY, 3.0),
    # Forearm, elbow half: along -y3 (the wrist centre is at (0, -d4, 0) in frame 3); ends 0.10 m before
    # the wrist centre so it clears the wrist housing (link5) at every theta4.
    LinkGeometry("link3", (Capsule((0.0, 0.0, 0.0), (0.0, -0.11, 0.0), 0.045),), _WHITE, 1.8),
    # Forearm, wrist half: along -z4; starts 0.105 m from the elbow so that it clears the upper arm (link2)
    # by 1 cm when the arm is stretched, and stops 0.03 m short of the wrist centre.
    LinkGeometry("link4", (Capsule((0.0, 0.0, 0.105 - FOREARM), (0.0, 0.0, -0.03), 0.045),), _GREY, 1.2),
    # Wrist: housing along joint-5 axis z5, and the segment towards the flange along -y5 (= z6).
    LinkGeometry(
        "link5",
        (
            Capsule((0.0, 0.0, -0.045), (0.0, 0.0, 0.045), 0.04),
            Capsule((0.0, 0.0, 0.0), (0.0, -0.10, 0.0), 0.04),
        ),
        _WHITE,
        0.8,
    ),
    # Flange, ending at the flange face (frame 6 origin).
    LinkGeometry(
        "link6",
        (Capsule((0.0, 0.0, 0.11 - WRIST_TO_FLANGE), (0.0, 0.0, -_FLANGE_CAP), _FLANGE_CAP),),
        _DARK,
        0.3,
    ),
    # Socket-wrench tool; frame at the TCP, the capsule spans exactly [flange, TCP].
    LinkGeometry("tool", (Capsule((0.0, 0.0, 0.012 - TOOL_LENGTH), (0.0, 0.0, -0.012), 0.012),), _ORANGE, 0.2),
)

#: Link geometry by name.
LINK_GEOMETRY: dict[str, LinkGeometry] = {link.name: link for link in LINKS}
#: All link names in URDF order.
LINK_NAMES: tuple[str, ...] = tuple(link.name for link in LINKS)
#: Parent link of every non-root link (the kinematic tree of the URDF).
LINK_PARENT: dict[str, str] = {
    "platform": "mount",
    "upper_gripper": "platform",
    "base_link": "platform",
    "link1": "base_link",
    "link2": "link1",
    "link3": "link2",
    "link4": "link3",
    "link5": "link4",
    "link6": "link5",
    "tool": "link6",
}
#: Moving arm links (joint1..joint6 children and the tool).
ARM_LINKS: tuple[str, ...] = ("link1", "link2", "link3", "link4", "link5", "link6", "tool")
#: Links of the climbing platform and the arm's fixed base.
PLATFORM_LINKS: tuple[str, ...] = ("mount", "platform", "upper_gripper", "base_link")

#: Non-adjacent pairs that are not checked, with the reason: their distance is the same at every
#: configuration (only a rotation about a symmetry axis of the geometry separates them), so they never
#: come into contact.
SELF_COLLISION_EXCLUDED: tuple[tuple[str, str, str], ...] = (
    ("platform", "link1", "constant distance: link1 is a capsule on axis 1 (0.05 m above the body)"),
    ("link5", "tool", "constant distance: only joint 6, about the tool's axis, separates them"),
)


def _pairs() -> tuple[tuple[str, str], ...]:
    adjacent = {frozenset((c, p)) for c, p in LINK_PARENT.items()}
    skip = {frozenset(x[:2]) for x in SELF_COLLISION_EXCLUDED}
    solid = [n for n in LINK_NAMES if LINK_GEOMETRY[n].primitives]
    out = []
    for i, a in enumerate(solid):
        for b in solid[i + 1 :]:
            if not ({a, b} <= set(PLATFORM_LINKS)) and frozenset((a, b)) not in adjacent | skip:
                out.append((a, b))
    return tuple(out)


#: Link pairs the world must check for self-collision: every pair with at least one arm link, minus
#: adjacent pairs (parent/child, they touch at the joint) and SELF_COLLISION_EXCLUDED. No non-adjacent pair
#: overlaps structurally at all configurations. Platform-internal pairs are rigid (lead screw aside) and
#: not checked.
SELF_COLLISION_PAIRS: tuple[tuple[str, str], ...] = _pairs()


# ----------------------------------------------------------------------------------------------------------
# Inertia
# ----------------------------------------------------------------------------------------------------------


def rotation_z_to(direction: np.ndarray) -> np.ndarray:
    """A rotation matrix whose z column is the unit vector along ``direction``."""
    z = np.asarray(direction, dtype=np.float64)
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def rpy_matrix(rpy: Vec3) -> np.ndarray:
    """URDF roll-pitch-yaw to a rotation matrix, ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_rpy(r: np.ndarray) -> Vec3:
    """Rotation matrix to URDF roll-pitch-yaw (inverse of :func:`rpy_matrix`)."""
    pitch = float(np.arctan2(-r[2, 0], np.hypot(r[0, 0], r[1, 0])))
    if abs(np.cos(pitch)) < 1e-9:  # gimbal lock: put everything into yaw
        return 0.0, pitch, float(np.arctan2(-r[0, 1], r[1, 1]))
    return float(np.arctan2(r[2, 1], r[2, 2])), pitch, float(np.arctan2(r[1, 0], r[0, 0]))


def _primitive_inertia(prim: Primitive, mass: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass and inertia tensor about it (link frame) of one solid primitive of ``mass``."""
    if isinstance(prim, Box):
        a, b, c = (2.0 * np.asarray(prim.half_extents)) ** 2
        local = mass / 12.0 * np.diag([b + c, a + c, a + b])
        rot = rpy_matrix(prim.rpy)
        return np.asarray(prim.center, float), rot @ local @ rot.T
    p0, p1 = np.asarray(prim.p0, float), np.asarray(prim.p1, float)
    h, r = float(np.linalg.norm(p1 - p0)), prim.radius
    if isinstance(prim, Cylinder):
        axial, perp = mass * r**2 / 2.0, mass * (3.0 * r**2 + h**2) / 12.0
    else:  # capsule: cylinder plus two hemispheres (hemisphere centroid 3r/8 from its flat face)
        vc, vs = np.pi * r**2 * h, 4.0 / 3.0 * np.pi * r**3
        mc, ms = mass * vc / (vc + vs), mass * vs / (vc + vs)
        axial = mc * r**2 / 2.0 + ms * 2.0 * r**2 / 5.0
        perp = mc * (h**2 / 12.0 + r**2 / 4.0) + ms * (2.0 * r**2 / 5.0 + h**2 / 4.0 + 3.0 * h * r / 8.0)
    rot = rotation_z_to(p1 - p0) if h > 0 else np.eye(3)
    return (p0 + p1) / 2.0, rot @ np.diag([perp, perp, axial]) @ rot.T


def link_inertia(link: LinkGeometry) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, centre of mass and inertia tensor about the COM (link frame) of a link.

    The mass is spread over the primitives in proportion to their volume (overlaps counted twice, which
    is fine for a simulation-grade estimate). Links without primitives get a 1 g point-like body.
    """
    if not link.primitives or link.mass <= 0.0:
        return 1e-3, np.zeros(3), np.eye(3) * 1e-6
    vols = np.array([p.volume for p in link.primitives])
    masses = link.mass * vols / vols.sum()
    parts = [_primitive_inertia(p, m) for p, m in zip(link.primitives, masses, strict=True)]
    com = sum(m * c for m, (c, _) in zip(masses, parts, strict=True)) / link.mass
    inertia = np.zeros((3, 3))
    for m, (c, i) in zip(masses, parts, strict=True):
        d = c - com
        inertia += i + m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    return link.mass, com, inertia
