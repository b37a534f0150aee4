"""Fast conservative collision checker: the arm as covering spheres, the tower as exact primitives.

:class:`FastChecker` answers the same question as :meth:`towerbench.world.World.in_collision` (arm links
vs. the tower within ``margin``, ``SELF_COLLISION_PAIRS`` within ``self_margin``) without PyBullet:

* the arm is replaced by the sphere cover of :mod:`.spheres`, which *contains* every link, so every
  distance computed here is a lower bound of the true one — the checker may report a collision that the
  exact geometry does not have (a "false collision"), never the reverse;
* the tower primitives (boxes, cylinders) are kept exact: sphere vs. primitive uses the exact signed
  distance of the box/cylinder at the sphere centre minus the radius;
* broadphase: a uniform grid over the arm's workspace (base frame) lists, per cell, every primitive whose
  signed distance from the cell centre is at most ``half_diagonal + R_max + margin``. Because an exact SDF
  is 1-Lipschitz, a primitive not listed for the cell of a sphere centre is farther than
  ``R_max + margin`` from it, so it cannot collide with that sphere: one cell lookup per sphere suffices;
* self-collision: arm–platform pairs use the same grid scheme over the static platform primitives (in the
  base frame) with ``self_margin``; arm–arm pairs test link bounding spheres, then the *exact*
  capsule–capsule (segment–segment) distance — the arm links are capsules, and the sphere cover would
  turn the designed ~1 cm fold clearances (link2–link4, link3–link5) into false collisions (4 % of a
  uniform sample with spheres, 0.5 % with exact capsules, at ``max_inflation`` 2 mm).

Everything runs in the numba kernels of :mod:`.compiled`, batched over configurations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from towerbench import robot as rb
from towerbench.collision import compiled as kern
from towerbench.collision.order import bisection_order
from towerbench.collision.spheres import DEFAULT_MAX_INFLATION, LINK_FRAME, ArmSpheres, arm_spheres
from towerbench.errors import ConfigError
from towerbench.robot import geometry as geo
from towerbench.robot.fk_compiled import MDH_ROWS
from towerbench.robot.sweep import ARM_CAPSULES
from towerbench.tower import primitives as tp
from towerbench.transforms import pose_matrix
from towerbench.types import BoolArray, FloatArray

#: Broadphase grid cell edge (m).
DEFAULT_CELL = 0.03
#: Upper-gripper lift (m) the world loads the robot with (``robot_urdf(lead_screw=0.0)``).
LEAD_SCREW = 0.0
_BOX, _CYL = 0, 1
#: Padding (m) of every cylinder's radius and half length. PyBullet's URDF loader turns a ``<cylinder>``
#: into a convex hull of its rim points with a 1 mm collision margin *added outward*
#: (``gUrdfDefaultCollisionMargin``), so the exact checker's cylinders reach up to ~1 mm beyond the
#: nominal one (measured: bolts 0.3 mm closer than the nominal SDF). The padded cylinder contains it.
CYLINDER_PAD = 0.001


class SceneLike(Protocol):
    """What the checker reads from a world: :class:`towerbench.world.World` and :class:`SceneData` fit."""

    primitives: list[tp.Primitive]
    base_pose: FloatArray
    margin: float
    self_margin: float


@dataclass(frozen=True)
class SceneData:
    """Plain, picklable scene description (for worker processes and the full-tower benchmark).

    Attributes:
        primitives: Tower primitives in the world frame.
        base_pose: 4×4 world pose of the arm base (MDH frame 0).
        margin: Arm–tower margin (m).
        self_margin: Self-collision margin (m).
    """

    primitives: list[tp.Primitive]
    base_pose: FloatArray
    margin: float = 0.005
    self_margin: float = 0.002


def scene_data(world: SceneLike) -> SceneData:
    """The :class:`SceneData` of a world (no PyBullet access)."""
    return SceneData(list(world.primitives), np.array(world.base_pose, float), world.margin, world.self_margin)


def region_scene(region: int | str, margin: float = 0.005, self_margin: float = 0.002) -> SceneData:
    """The scene of a benchmark region computed without PyBullet (same data a :class:`World` loads)."""
    from towerbench import tower as tw

    tower = tw.generate_tower(tw.default_tower_config())
    reg = tw.get_region(region, tower)
    pos, quat = tower.leg_frame(reg.leg, 0.0)
    base = pose_matrix(pos, quat) @ geo.base_pose(reg.climb)
    return SceneData(tw.region_primitives(tower, reg), base, margin, self_margin)


# ------------------------------------------------------------------------------------------ data building
def _pack_tower(prims: list[tp.Primitive], base_inv: FloatArray) -> tuple[np.ndarray, ...]:
    """Kinds, rotations, centres, parameters (half extents / radius, half length) in the base frame."""
    n = len(prims)
    kind = np.zeros(n, np.int64)
    rot = np.zeros((n, 3, 3))
    ctr = np.zeros((n, 3))
    par = np.zeros((n, 3))
    for j, p in enumerate(prims):
        rot[j] = base_inv[:3, :3] @ p.rotation()
        ctr[j] = base_inv[:3, :3] @ np.asarray(p.center, float) + base_inv[:3, 3]
        if isinstance(p, tp.Box):
            par[j] = p.half_extents
        elif isinstance(p, tp.Cylinder):
            kind[j] = _CYL
            par[j] = (p.radius + CYLINDER_PAD, 0.5 * p.length + CYLINDER_PAD, 0.0)
        else:
            raise ConfigError(f"unsupported tower primitive {type(p).__name__}")
    return kind, rot, ctr, par


def _pack_robot_static(lead_screw: float) -> tuple[tuple[np.ndarray, ...], list[str]]:
    """Platform, upper gripper and base_link primitives in the base frame (they never move)."""
    base_in_platform = geo.base_pose(0.0)  # climb moves platform and base together: irrelevant here
    to_base = {
        "platform": np.linalg.inv(base_in_platform),
        "upper_gripper": np.linalg.inv(base_in_platform) @ _translation(0.0, 0.0, geo.UPPER_GRIPPER_Z + lead_screw),
        "base_link": np.eye(4),
    }
    kinds, rots, ctrs, pars, owner = [], [], [], [], []
    for name in rb.PLATFORM_LINKS:
        for prim in rb.LINK_GEOMETRY[name].primitives:
            t = to_base[name]
            if isinstance(prim, geo.Box):
                kinds.append(_BOX)
                rots.append(t[:3, :3] @ geo.rpy_matrix(prim.rpy))
                ctrs.append(t[:3, :3] @ np.asarray(prim.center, float) + t[:3, 3])
                pars.append(np.asarray(prim.half_extents, float))
            elif isinstance(prim, geo.Cylinder):
                p0, p1 = np.asarray(prim.p0, float), np.asarray(prim.p1, float)
                kinds.append(_CYL)
                rots.append(t[:3, :3] @ geo.rotation_z_to(p1 - p0))
                ctrs.append(t[:3, :3] @ ((p0 + p1) / 2.0) + t[:3, 3])
                pars.append(np.array([prim.radius + CYLINDER_PAD, 0.5 * np.linalg.norm(p1 - p0) + CYLINDER_PAD, 0.0]))
            else:  # a static capsule would need its own SDF; the platform has none
                raise ConfigError(f"unsupported static primitive {type(prim).__name__} on {name}")
            owner.append(name)
    packed = (np.array(kinds, np.int64), np.array(rots), np.array(ctrs), np.array(pars))
    return packed, owner


def _translation(x: float, y: float, z: float) -> FloatArray:
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def _aabb(kind: np.ndarray, rot: np.ndarray, ctr: np.ndarray, par: np.ndarray) -> tuple[FloatArray, FloatArray]:
    """World-axis bounding boxes of boxes and z-axis cylinders."""
    ext = np.einsum("nij,nj->ni", np.abs(rot), par)
    cyl = kind == _CYL
    if cyl.any():
        z = rot[cyl, :, 2]
        ext[cyl] = par[cyl, 0:1] * np.sqrt(np.clip(1.0 - z**2, 0.0, None)) + par[cyl, 1:2] * np.abs(z)
    return ctr - ext, ctr + ext


def _bound_radius(kind: np.ndarray, par: np.ndarray) -> FloatArray:
    """Radius of each primitive's bounding sphere about its centre."""
    box = np.linalg.norm(par, axis=1)
    cyl = np.hypot(par[:, 0], par[:, 1])
    return np.where(kind == _CYL, cyl, box)


def _build_grid(
    packed: tuple[np.ndarray, ...], lo_corner: FloatArray, n_cells: np.ndarray, cell: float, rng: float
) -> tuple[np.ndarray, ...]:
    kind, rot, ctr, par = packed
    gmeta = np.array([*lo_corner, 1.0 / cell])
    gdims = np.asarray(n_cells, np.int64)
    amin, amax = _aabb(kind, rot, ctr, par)
    lo = np.clip(np.floor((amin - rng - lo_corner) / cell), 0, gdims).astype(np.int64)
    hi = np.clip(np.floor((amax + rng - lo_corner) / cell) + 1, 0, gdims).astype(np.int64)
    ncell = int(np.prod(gdims))
    counts = np.zeros(ncell, np.int64)
    dummy = np.zeros(0, np.int64)
    kern.grid_fill(kind, rot, ctr, par, lo, hi, gmeta, gdims, rng, False, counts, dummy)
    start = np.zeros(ncell + 1, np.int64)
    np.cumsum(counts, out=start[1:])
    items = np.zeros(int(start[-1]), np.int64)
    fill = start[:-1].copy()
    kern.grid_fill(kind, rot, ctr, par, lo, hi, gmeta, gdims, rng, True, fill, items)
    bits = np.packbits(counts > 0, bitorder="little")
    return gmeta, gdims, start, items, bits


# ------------------------------------------------------------------------------------------ the checker
class FastChecker:
    """Conservative sphere-cover collision checker built from a world's data (no PyBullet).

    Args:
        world: A :class:`towerbench.world.World` or :class:`SceneData`: primitives, base pose, margins.
        max_inflation: Largest amount a covering sphere exceeds its capsule (m); smaller = more spheres and
            fewer false collisions.
        cell: Broadphase grid cell edge (m).
        margin: Override of the world's arm–tower margin (m).
        self_margin: Override of the world's self-collision margin (m).
        lead_screw: Upper-gripper lift (m) the robot was loaded with.

    Attributes:
        n_checks: Configurations checked so far (edge checks count the configurations actually tested).
        spheres: The arm's :class:`ArmSpheres`.
    """

    def __init__(
        self,
        world: SceneLike,
        max_inflation: float = DEFAULT_MAX_INFLATION,
        cell: float = DEFAULT_CELL,
        margin: float | None = None,
        self_margin: float | None = None,
        lead_screw: float = LEAD_SCREW,
    ) -> None:
        if not cell > 0:
            raise ConfigError(f"cell must be positive, got {cell}")
        self.margin = float(world.margin if margin is None else margin)
        self.self_margin = float(world.self_margin if self_margin is None else self_margin)
        if not (self.margin >= 0 and self.self_margin >= 0):
            raise ConfigError("margins must be non-negative")
        self.base_pose = np.array(world.base_pose, float)
        self.spheres: ArmSpheres = arm_spheres(max_inflation)
        self.n_checks = 0
        sp = self.spheres
        mdh = MDH_ROWS
        n_links = len(sp.link_names)
        lstart = np.searchsorted(sp.link, np.arange(n_links + 1)).astype(np.int64)
        lbc = np.zeros((n_links, 3))
        lbr = np.zeros(n_links)
        lbf = np.zeros(n_links, np.int64)
        for k in range(n_links):
            c, r = sp.centers[lstart[k] : lstart[k + 1]], sp.radii[lstart[k] : lstart[k + 1]]
            lbc[k] = 0.5 * (c.min(axis=0) + c.max(axis=0))
            lbr[k] = float(np.max(np.linalg.norm(c - lbc[k], axis=1) + r)) + 1e-9
            lbf[k] = sp.frame[lstart[k]]
        caps = ARM_CAPSULES
        self._arm = (mdh, sp.centers, sp.radii, sp.frame, sp.link, lbc, lbr, lbf, lstart, *caps)
        r_max = float(sp.radii.max())
        half_diag = 0.5 * math.sqrt(3.0) * cell

        # workspace of the sphere centres: frame k's origin stays within reach[k] of the shoulder
        shoulder = np.array([0.0, 0.0, rb.MDH_D[0]])
        seg = np.hypot(rb.MDH_A, rb.MDH_D)
        reach = np.concatenate([[0.0, 0.0], np.cumsum(seg[1:])])  # index k: frame k (1..6)
        dist = reach[sp.frame] + np.linalg.norm(sp.centers, axis=1)
        half = float(dist.max()) + cell
        lo_corner = shoulder - half
        n_cells = np.full(3, math.ceil(2.0 * half / cell), np.int64)

        base_inv = np.linalg.inv(self.base_pose)
        tower = _pack_tower(list(world.primitives), base_inv)
        self.n_primitives = len(world.primitives)
        grid = _build_grid(tower, lo_corner, n_cells, cell, half_diag + r_max + self.margin)
        allow_t = np.ones((1, self.n_primitives), np.bool_)
        self._tower = (*tower, *grid, allow_t)
        self._tower_bound = _bound_radius(tower[0], tower[3])

        static, owner = _pack_robot_static(lead_screw)
        pairs = set(map(frozenset, rb.SELF_COLLISION_PAIRS))
        allow_s = np.array([[frozenset((ln, o)) in pairs for o in owner] for ln in sp.link_names], np.bool_)
        sgrid = _build_grid(static, lo_corner, n_cells, cell, half_diag + r_max + self.self_margin)
        self._static = (*static, *sgrid, allow_s)
        arm_pairs = [
            (sp.link_names.index(a), sp.link_names.index(b))
            for a, b in rb.SELF_COLLISION_PAIRS
            if a in LINK_FRAME and b in LINK_FRAME
        ]
        self._pairs = np.array(arm_pairs, np.int64).reshape(-1, 2)
        self.grid_cells = int(np.prod(n_cells))
        self.grid_entries = int(grid[2][-1])

    # -------------------------------------------------------------------- queries
    def _args(self) -> tuple[Any, ...]:
        return self._arm, self._tower, self._static, self._pairs, self.margin, self.self_margin

    def in_collision_batch(self, qs: FloatArray) -> BoolArray:
        """Whether each row of ``qs`` (n, 6) is in collision (conservative: never a false free)."""
        qs = np.ascontiguousarray(np.atleast_2d(qs), dtype=np.float64)
        if qs.shape[-1] != 6:
            raise ConfigError(f"configurations must have 6 joints, got shape {qs.shape}")
        self.n_checks += len(qs)
        return kern.collides_batch(qs, *self._args())

    def in_collision(self, q: FloatArray) -> bool:
        """Whether configuration ``q`` (6,) is in collision."""
        return bool(self.in_collision_batch(np.asarray(q, float).reshape(1, 6))[0])

    def edge_free(self, qs: FloatArray) -> bool:
        """Whether every configuration of an edge (rows of ``qs``) is free; stops at the first collision.

        Configurations are tested ends first, then by bisection (:func:`towerbench.collision.order.bisection_order`).
        """
        qs = np.ascontiguousarray(np.atleast_2d(qs), dtype=np.float64)
        free, n = kern.edge_check(qs, bisection_order(len(qs)), *self._args())
        self.n_checks += int(n)
        return bool(free)

    def min_distance_batch(self, qs: FloatArray, max_distance: float = 0.5) -> FloatArray:
        """Lower bound of the arm–tower distance (m) per row of ``qs``, capped at ``max_distance``.

        Where the arm is clear of the tower the value is a lower bound of the true distance (the spheres
        contain the arm); where the arm penetrates a primitive it is ``<= 0`` but not a bound of the
        penetration depth (a union's depth exceeds its parts'). Checks every tower primitive (with
        bounding-sphere pruning), so it is slower than a collision
        check; it ignores self-collision, like :meth:`towerbench.world.World.clearance`.
        """
        qs = np.ascontiguousarray(np.atleast_2d(qs), dtype=np.float64)
        return kern.min_distance_batch(qs, self._arm, self._tower, self._tower_bound, float(max_distance))

    def sphere_centers(self, q: FloatArray) -> FloatArray:
        """World-frame sphere centres at ``q`` from the compiled FK, shape ``(m, 3)``."""
        q = np.ascontiguousarray(np.asarray(q, float).reshape(6))
        rr, oo = np.empty((7, 3, 3)), np.empty((7, 3))
        pw = np.empty((len(self.spheres.radii), 3))
        kern.sphere_world_py(q, self._arm[0], self._arm[1], self._arm[3], rr, oo, pw)
        return pw @ self.base_pose[:3, :3].T + self.base_pose[:3, 3]

    def __repr__(self) -> str:
        return (
            f"FastChecker({len(self.spheres.radii)} spheres, {self.n_primitives} primitives, "
            f"margin={self.margin}, self_margin={self.self_margin})"
        )
