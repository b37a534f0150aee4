"""URDF export of the climbing robot (platform + 6-DOF arm + tool), generated from :mod:`.geometry`.

Tree: ``mount`` -(prismatic ``climb``, z)-> ``platform`` -(prismatic ``lead_screw``, z)-> ``upper_gripper``;
``platform`` -(fixed ``arm_mount``)-> ``base_link`` (MDH frame 0) -(revolute ``joint1..joint6``)->
``link1..link6`` -(fixed ``tool_joint``)-> ``tool`` (origin at the TCP).

Each arm joint origin is ``RotX(alpha) TransX(a) TransZ(d) RotZ(offset)`` (equal to the MDH transform
with ``theta = 0``) and its axis is z, so every URDF link frame coincides with its MDH frame.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from towerbench.robot.geometry import (
    ARM_LINKS,
    ARM_MOUNT_XYZ,
    LINKS,
    PLATFORM_LINKS,
    UPPER_GRIPPER_Z,
    Box,
    Capsule,
    Cylinder,
    LinkGeometry,
    Primitive,
    link_inertia,
    matrix_rpy,
    rotation_z_to,
)
from towerbench.robot.mdh import (
    EFFORT_LIMITS,
    JOINT_LOWER,
    JOINT_NAMES,
    JOINT_UPPER,
    MDH_A,
    MDH_ALPHA,
    MDH_D,
    MDH_OFFSET,
    TOOL_LENGTH,
    VELOCITY_LIMITS,
)

__all__ = [
    "ARM_LINKS",
    "PLATFORM_LINKS",
    "CLIMB_RANGE",
    "LEAD_SCREW_RANGE",
    "PLATFORM_JOINT_NAMES",
    "robot_urdf",
    "write_robot_urdf",
]

#: Travel of the climbing joint along the leg (m).
CLIMB_RANGE = (0.0, 40.0)
#: Travel of the lead screw lifting the upper gripper (m).
LEAD_SCREW_RANGE = (0.0, 0.30)
#: Names of the platform's prismatic joints.
PLATFORM_JOINT_NAMES: tuple[str, ...] = ("climb", "lead_screw")


def _f(x: float) -> str:
    return f"{float(x):.12g}"


def _vec(v: np.ndarray | tuple[float, ...]) -> str:
    return " ".join(_f(x) for x in v)


def _origin(xyz: np.ndarray | tuple[float, ...], rpy: np.ndarray | tuple[float, ...] = (0.0, 0.0, 0.0)) -> str:
    return f'<origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>'


def _shape(prim: Primitive) -> tuple[str, str]:
    """URDF ``<origin>`` and ``<geometry>`` content of a primitive."""
    if isinstance(prim, Box):
        size = 2.0 * np.asarray(prim.half_extents)
        return _origin(prim.center, prim.rpy), f'<box size="{_vec(size)}"/>'
    p0, p1 = np.asarray(prim.p0, float), np.asarray(prim.p1, float)
    length = float(np.linalg.norm(p1 - p0))
    rpy = matrix_rpy(rotation_z_to(p1 - p0)) if length > 0 else (0.0, 0.0, 0.0)
    tag = "capsule" if isinstance(prim, Capsule) else "cylinder"
    assert isinstance(prim, Capsule | Cylinder)
    # URDF capsule/cylinder run along the local z axis; a capsule's length excludes its end caps.
    return _origin((p0 + p1) / 2.0, rpy), f'<{tag} radius="{_f(prim.radius)}" length="{_f(length)}"/>'


def _link_xml(link: LinkGeometry) -> str:
    mass, com, inertia = link_inertia(link)
    lines = [f"  <link name={quoteattr(link.name)}>"]
    lines.append(
        f'    <inertial>{_origin(com)}<mass value="{_f(mass)}"/>'
        f'<inertia ixx="{_f(inertia[0, 0])}" ixy="{_f(inertia[0, 1])}" ixz="{_f(inertia[0, 2])}" '
        f'iyy="{_f(inertia[1, 1])}" iyz="{_f(inertia[1, 2])}" izz="{_f(inertia[2, 2])}"/></inertial>'
    )
    for k, prim in enumerate(link.primitives):
        origin, geom = _shape(prim)
        lines.append(
            f'    <visual name="{link.name}_v{k}">{origin}<geometry>{geom}</geometry>'
            f'<material name="{link.name}_mat"><color rgba="{_vec(link.rgba)}"/></material></visual>'
        )
        lines.append(f'    <collision name="{link.name}_c{k}">{origin}<geometry>{geom}</geometry></collision>')
    lines.append("  </link>")
    return "\n".join(lines)


def _joint_xml(
    name: str,
    kind: str,
    parent: str,
    child: str,
    xyz: np.ndarray | tuple[float, ...],
    rpy: np.ndarray | tuple[float, ...] = (0.0, 0.0, 0.0),
    limits: tuple[float, float, float, float] | None = None,
) -> str:
    body = [f'<parent link="{parent}"/>', f'<child link="{child}"/>', _origin(xyz, rpy)]
    if kind != "fixed":
        assert limits is not None
        lo, hi, effort, vel = limits
        body.append('<axis xyz="0 0 1"/>')
        body.append(f'<limit lower="{_f(lo)}" upper="{_f(hi)}" effort="{_f(effort)}" velocity="{_f(vel)}"/>')
        body.append('<dynamics damping="0.5" friction="0.0"/>')
    return f'  <joint name="{name}" type="{kind}">' + "".join(body) + "</joint>"


def _mdh_origin(i: int) -> tuple[np.ndarray, tuple[float, float, float]]:
    """Origin of arm joint ``i`` (0-based): RotX(alpha) TransX(a) TransZ(d) RotZ(offset)."""
    ca, sa = np.cos(MDH_ALPHA[i]), np.sin(MDH_ALPHA[i])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
    co, so = np.cos(MDH_OFFSET[i]), np.sin(MDH_OFFSET[i])
    rz = np.array([[co, -so, 0.0], [so, co, 0.0], [0.0, 0.0, 1.0]])
    xyz = np.array([MDH_A[i], 0.0, 0.0]) + rx @ np.array([0.0, 0.0, MDH_D[i]])
    return xyz, matrix_rpy(rx @ rz)


def robot_urdf(climb: float | None = None, lead_screw: float | None = None) -> str:
    """URDF text of the whole robot.

    Args:
        climb: If given, the ``climb`` joint is written as a ``fixed`` joint at this height (m) along the
            leg (the "climbing joint fixed at the region's height" export); otherwise prismatic.
        lead_screw: Same for the ``lead_screw`` joint (upper-gripper lift, m).

    Returns:
        The URDF document as a string.

    Raises:
        ValueError: If a fixed value lies outside the joint's travel.
    """
    for name, value, (lo, hi) in (
        ("climb", climb, CLIMB_RANGE),
        ("lead_screw", lead_screw, LEAD_SCREW_RANGE),
    ):
        if value is not None and not lo <= value <= hi:
            raise ValueError(f"{name}={value} outside its travel [{lo}, {hi}]")
    parts = ['<?xml version="1.0"?>', '<robot name="towerbench_climber">']
    parts += [_link_xml(link) for link in LINKS]
    if climb is None:
        parts.append(_joint_xml("climb", "prismatic", "mount", "platform", (0, 0, 0), limits=(*CLIMB_RANGE, 2000, 0.2)))
    else:
        parts.append(_joint_xml("climb", "fixed", "mount", "platform", (0, 0, climb)))
    if lead_screw is None:
        parts.append(
            _joint_xml(
                "lead_screw",
                "prismatic",
                "platform",
                "upper_gripper",
                (0, 0, UPPER_GRIPPER_Z),
                limits=(*LEAD_SCREW_RANGE, 500, 0.05),
            )
        )
    else:
        parts.append(
            _joint_xml("lead_screw", "fixed", "platform", "upper_gripper", (0, 0, UPPER_GRIPPER_Z + lead_screw))
        )
    parts.append(_joint_xml("arm_mount", "fixed", "platform", "base_link", ARM_MOUNT_XYZ))
    parents = ("base_link", *ARM_LINKS[:5])
    for i, jname in enumerate(JOINT_NAMES):
        xyz, rpy = _mdh_origin(i)
        lim = (JOINT_LOWER[i], JOINT_UPPER[i], EFFORT_LIMITS[i], VELOCITY_LIMITS[i])
        parts.append(_joint_xml(jname, "revolute", parents[i], ARM_LINKS[i], xyz, rpy, limits=lim))
    parts.append(_joint_xml("tool_joint", "fixed", "link6", "tool", (0, 0, TOOL_LENGTH)))
    parts.append("</robot>")
    return "\n".join(parts) + "\n"


def write_robot_urdf(path: str | Path, climb: float | None = None, lead_screw: float | None = None) -> Path:
    """Write :func:`robot_urdf` to ``path`` (parents created) and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(robot_urdf(climb=climb, lead_screw=lead_screw), encoding="utf-8")
    return path
