"""Export tower primitives as one fixed-base URDF (one link per member / plate / bolt)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from xml.sax.saxutils import quoteattr

from scipy.spatial.transform import Rotation

from towerbench.tower.primitives import Box, Primitive

BASE_LINK = "tower_base"

_COLOURS = {
    "leg": "0.62 0.64 0.66 1",
    "strut": "0.62 0.64 0.66 1",
    "brace": "0.62 0.64 0.66 1",
    "plate": "0.40 0.42 0.45 1",
    "bolt_head": "0.30 0.27 0.22 1",
    "bolt_shank": "0.30 0.27 0.22 1",
    "nut": "0.30 0.27 0.22 1",
}


def urdf_link_names(primitives: Sequence[Primitive]) -> list[str]:
    """Link names in URDF order (owner ids in order of first appearance).

    PyBullet link index ``j`` of the loaded body is ``urdf_link_names(prims)[j]`` (the base is -1); the
    name is the owning member / plate / bolt id.
    """
    seen: dict[str, None] = {}
    for p in primitives:
        seen.setdefault(p.member, None)
    return list(seen)


def _geometry(p: Primitive, cylinder_mesh: str | None = None) -> str:
    if isinstance(p, Box):
        x, y, z = (2.0 * h for h in p.half_extents)
        return f'<box size="{x:.6f} {y:.6f} {z:.6f}"/>'
    if cylinder_mesh is not None:
        return f'<mesh filename={quoteattr(cylinder_mesh)} scale="{p.radius:.6f} {p.radius:.6f} {p.length:.6f}"/>'
    return f'<cylinder radius="{p.radius:.6f}" length="{p.length:.6f}"/>'


def unit_cylinder_obj(segments: int = 256) -> str:
    """Wavefront OBJ of a closed cylinder of radius 1 and length 1 along z, centred at the origin.

    Scaled by ``(r, r, L)`` it stands in for a URDF ``<cylinder>`` where rendering must be exact: PyBullet's
    renderer tessellates ``<cylinder>`` coarsely (measured: 0.77 mm RMS depth error on M16–M20 bolts), a
    256-gon is within ``r (1 − cos(π/256))`` = 0.6 µm of an 8 mm radius. Faces wind counter-clockwise seen
    from outside.
    """
    lines = ["# unit cylinder, towerbench"]
    for z in (-0.5, 0.5):
        for k in range(segments):
            a = 2.0 * math.pi * k / segments
            lines.append(f"v {math.cos(a):.9f} {math.sin(a):.9f} {z}")
    lines += ["v 0 0 -0.5", "v 0 0 0.5"]
    bottom, top = 2 * segments + 1, 2 * segments + 2  # OBJ indices are 1-based
    for k in range(segments):
        b0, b1 = 1 + k, 1 + (k + 1) % segments
        t0, t1 = b0 + segments, b1 + segments
        lines += [f"f {b0} {b1} {t1}", f"f {b0} {t1} {t0}", f"f {bottom} {b1} {b0}", f"f {top} {t0} {t1}"]
    return "\n".join(lines) + "\n"


def _origin(p: Primitive) -> str:
    # URDF rpy = fixed-axis X, Y, Z rotations, i.e. scipy's extrinsic "xyz"
    r, pi, y = Rotation.from_quat(p.quat_xyzw).as_euler("xyz")
    cx, cy, cz = p.center
    return f'<origin xyz="{cx:.6f} {cy:.6f} {cz:.6f}" rpy="{r:.9f} {pi:.9f} {y:.9f}"/>'


def tower_urdf(primitives: Sequence[Primitive], name: str = "tower", cylinder_mesh: str | None = None) -> str:
    """URDF text: a geometry-less root link ``tower_base`` and one fixed-joint child link per owner id.

    Each link holds a collision and a visual element per primitive (box / cylinder, world-frame origin,
    since every joint is the identity). Link order is :func:`urdf_link_names`. With ``cylinder_mesh`` (the
    path of a :func:`unit_cylinder_obj` file) the cylinders' *visuals* are that mesh, scaled; collisions
    stay ``<cylinder>``.
    """
    groups: dict[str, list[Primitive]] = {}
    for p in primitives:
        groups.setdefault(p.member, []).append(p)
    lines = ['<?xml version="1.0"?>', f"<robot name={quoteattr(name)}>"]
    for kind, rgba in _COLOURS.items():
        lines.append(f'  <material name="{kind}"><color rgba="{rgba}"/></material>')
    inertial = '    <inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>'
    lines += [f'  <link name="{BASE_LINK}">', inertial, "  </link>"]
    for owner, prims in groups.items():
        lines.append(f"  <link name={quoteattr(owner)}>")
        lines.append(inertial)
        for p in prims:
            geo, org = _geometry(p), _origin(p)
            vis = _geometry(p, cylinder_mesh)
            lines.append(f'    <visual>{org}<geometry>{vis}</geometry><material name="{p.kind}"/></visual>')
            lines.append(f"    <collision>{org}<geometry>{geo}</geometry></collision>")
        lines.append("  </link>")
        lines.append(
            f'  <joint name={quoteattr(owner + "_joint")} type="fixed"><parent link="{BASE_LINK}"/>'
            f'<child link={quoteattr(owner)}/><origin xyz="0 0 0" rpy="0 0 0"/></joint>'
        )
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def write_tower_urdf(
    path: str | Path, primitives: Sequence[Primitive], name: str = "tower", cylinder_mesh: str | None = None
) -> list[str]:
    """Write :func:`tower_urdf` to ``path``; returns the link names (PyBullet link index order)."""
    Path(path).write_text(tower_urdf(primitives, name, cylinder_mesh))
    return urdf_link_names(primitives)


def primitives_from_urdf(path: str | Path) -> list[Primitive]:
    """Read back the collision primitives of a tower URDF written by :func:`tower_urdf`.

    Used when a world loads a given tower URDF (an export, a registered as-built twin), so that every
    checker sees the geometry PyBullet loaded. Kinds come from the visual materials.
    """
    import xml.etree.ElementTree as ET

    from towerbench.tower.primitives import Cylinder

    root = ET.parse(str(path)).getroot()
    out: list[Primitive] = []
    for link in root.iter("link"):
        owner = link.get("name", "")
        kinds = [
            v.find("material").get("name", "leg") if v.find("material") is not None else "leg"
            for v in link.findall("visual")
        ]
        for k, col in enumerate(link.findall("collision")):
            org = col.find("origin")
            xyz = [float(v) for v in (org.get("xyz", "0 0 0") if org is not None else "0 0 0").split()]
            rpy = [float(v) for v in (org.get("rpy", "0 0 0") if org is not None else "0 0 0").split()]
            quat = tuple(float(v) for v in Rotation.from_euler("xyz", rpy).as_quat())
            kind = kinds[k] if k < len(kinds) else "leg"
            geo = col.find("geometry")
            box, cyl = geo.find("box"), geo.find("cylinder")
            name = f"{owner}/{k}"
            if box is not None:
                half = tuple(0.5 * float(v) for v in box.get("size", "0 0 0").split())
                out.append(Box(name, kind, owner, tuple(xyz), quat, half))
            elif cyl is not None:
                out.append(
                    Cylinder(name, kind, owner, tuple(xyz), quat, float(cyl.get("radius")), float(cyl.get("length")))
                )
            else:
                raise ValueError(f"{path}: link {owner!r} has a collision geometry that is not a box or cylinder")
    return out
