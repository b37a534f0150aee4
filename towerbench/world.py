"""The tower world: one PyBullet client holding a tower region and the climbing robot.

:class:`World` owns exactly one ``BulletClient`` (DIRECT), loads the scene once, and answers
collision queries for arm configurations with ``getClosestPoints`` (valid right after
``resetJointState``, unlike contact points, which only update after a simulation step):

* arm links vs. the tower (within ``margin``),
* arm links vs. the climbing platform and non-adjacent arm links (self-collision, within ``self_margin``).

It is the only module that imports PyBullet for planning; planners see
:class:`towerbench.problem.PlanningProblem`, which wraps a world.
"""

from __future__ import annotations

import contextlib
import functools
import os
import tempfile
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from towerbench._quiet import quiet_stdout

with quiet_stdout():  # pybullet prints its build time on import
    import pybullet
    from pybullet_utils import bullet_client

from towerbench import robot as rb
from towerbench import tower as tw
from towerbench.errors import ConfigError
from towerbench.tower.urdf import write_tower_urdf
from towerbench.tower.variants import variant_tower
from towerbench.transforms import pose_matrix
from towerbench.types import BoolArray, FloatArray

if TYPE_CHECKING:
    from towerbench.collision import FastChecker


@dataclass(frozen=True)
class SceneSpec:
    """Everything needed to rebuild a world: the region, where the robot stands, the files.

    Attributes:
        region: Region id.
        mount_pose: 4×4 pose of the robot's root (``mount``) link in the world frame.
        climb: Value of the climbing joint (m along the leg), fixed in the robot URDF.
        base_pose: 4×4 pose of the arm's base (MDH frame 0) in the world frame.
        tower_urdf: Path of the tower URDF loaded.
        robot_urdf: Path of the robot URDF loaded.
        member_of_link: Tower link index → member id.
    """

    region: int
    mount_pose: FloatArray
    climb: float
    base_pose: FloatArray
    tower_urdf: Path
    robot_urdf: Path
    member_of_link: dict[int, str]


class World:
    """A tower region and the robot in one PyBullet DIRECT client.

    Args:
        region: Region id or name (see :func:`towerbench.tower.get_region`).
        margin: Safety margin (m): a configuration whose arm comes closer than this to the tower is in
            collision.
        self_margin: Margin (m) for arm self-collision and arm–platform checks.
        climb: Override of the climbing-joint value (m along the leg); default the region's.
        tower_urdf: Load this tower URDF instead of generating one (used to check exports).
        robot_urdf: Load this robot URDF instead of generating one.
        mount_pose: World pose of the robot root when loading given URDFs (default the region's).
    """

    def __init__(
        self,
        region: int | str = 2,
        margin: float = 0.005,
        self_margin: float = 0.002,
        climb: float | None = None,
        tower_urdf: str | os.PathLike[str] | None = None,
        robot_urdf: str | os.PathLike[str] | None = None,
        mount_pose: FloatArray | None = None,
    ) -> None:
        if not (margin >= 0 and np.isfinite(margin)):
            raise ConfigError(f"margin must be a finite non-negative distance in metres, got {margin}")
        self.tower, self.region, prims = _default_scene(str(region))
        self.margin = float(margin)
        self.self_margin = float(self_margin)
        self.primitives = list(prims)
        self.climb = float(self.region.climb if climb is None else climb)
        pos, quat = self.tower.leg_frame(self.region.leg, 0.0)
        self.mount_pose = pose_matrix(pos, quat) if mount_pose is None else np.asarray(mount_pose, float)
        self._tmp = tempfile.TemporaryDirectory(prefix="towerbench-world-")
        tmp = Path(self._tmp.name)
        if tower_urdf is None:
            tower_urdf = tmp / "tower.urdf"
            tw.write_tower_urdf(tower_urdf, self.primitives)
        else:  # a given tower (an export, a registered as-built twin): every checker uses its geometry
            self.primitives = tw.primitives_from_urdf(tower_urdf)
        if robot_urdf is None:
            robot_urdf = tmp / "robot.urdf"
            Path(robot_urdf).write_text(rb.robot_urdf(climb=self.climb, lead_screw=0.0))
        with quiet_stdout():
            self._client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self._finalizer = weakref.finalize(self, _disconnect, self._client, self._tmp)
        self._load(Path(tower_urdf), Path(robot_urdf))
        self.n_checks = 0
        self._fast: FastChecker | None = None

    # ------------------------------------------------------------------ loading
    def _load(self, tower_path: Path, robot_path: Path) -> None:
        c = self._client
        mpos = self.mount_pose[:3, 3]
        mquat = _matrix_to_quat(self.mount_pose[:3, :3])
        with quiet_stdout():
            self.tower_id = c.loadURDF(str(tower_path), useFixedBase=True)
            self.robot_id = c.loadURDF(
                str(robot_path), basePosition=mpos.tolist(), baseOrientation=mquat.tolist(), useFixedBase=True
            )
        infos = [c.getJointInfo(self.robot_id, j) for j in range(c.getNumJoints(self.robot_id))]
        links = {info[12].decode(): j for j, info in enumerate(infos)}
        joints = {info[1].decode(): j for j, info in enumerate(infos)}
        self.joint_indices = [joints[n] for n in rb.JOINT_NAMES]
        self.link_index = links
        self.arm_links = [links[n] for n in rb.ARM_LINKS]
        self.self_pairs = [(links[a], links[b]) for a, b in rb.SELF_COLLISION_PAIRS]
        self.member_of_link = {
            j: c.getJointInfo(self.tower_id, j)[12].decode() for j in range(c.getNumJoints(self.tower_id))
        }
        self.base_link = links["base_link"]
        state = c.getLinkState(self.robot_id, self.base_link, computeForwardKinematics=True)
        self.base_pose = pose_matrix(np.array(state[4]), np.array(state[5]))
        self.base_pose_inv = np.linalg.inv(self.base_pose)
        self.spec = SceneSpec(
            self.region.id,
            self.mount_pose,
            self.climb,
            self.base_pose,
            tower_path,
            robot_path,
            self.member_of_link,
        )
        self._q = None
        self._build_broadphase()

    def fast_checker(self) -> FastChecker:
        """The fast conservative checker over this world's data (built once, on first use)."""
        if self._fast is None:
            from towerbench.collision import FastChecker

            self._fast = FastChecker(self)
        return self._fast

    @property
    def client(self) -> bullet_client.BulletClient:
        """The world's own PyBullet client (for rendering and execution; planners never see it)."""
        return self._client

    def close(self) -> None:
        """Disconnect the PyBullet client and remove temporary files (idempotent)."""
        self._finalizer()

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ state
    def set_joints(self, q: FloatArray) -> None:
        """Put the arm at joint vector ``q`` (no simulation step)."""
        q = np.asarray(q, float)
        self._client.resetJointStatesMultiDof(self.robot_id, self.joint_indices, [[float(v)] for v in q])
        self._q = q

    def tool_pose(self, q: FloatArray) -> FloatArray:
        """World pose (4×4) of the tool tip at ``q``, from the kinematics module (no PyBullet)."""
        return self.base_pose @ rb.fk(np.asarray(q, float))

    def ee_position(self, q: FloatArray) -> FloatArray:
        """World position(s) of the tool tip for ``q`` of shape ``(6,)`` or ``(n, 6)``."""
        t = rb.fk(np.asarray(q, float))
        return t[..., :3, 3] @ self.base_pose[:3, :3].T + self.base_pose[:3, 3]

    # ------------------------------------------------------------------ collision
    def _build_broadphase(self) -> None:
        """Static AABBs (tower links, platform links) and the arm's capsules for the numpy broadphase.

        PyBullet's ``getClosestPoints`` between two multi-link bodies tests every link pair; a numpy
        AABB prefilter (arm capsules from the kinematics module, padded by 1 cm) keeps the exact
        narrow-phase calls to the pairs that can be within the margin. Pairs the prefilter drops are
        at least 1 cm farther apart than the margin, so answers are unchanged.
        """
        c = self._client
        n_tower = c.getNumJoints(self.tower_id)
        self._tower_links = np.arange(n_tower)
        aabbs = np.array([c.getAABB(self.tower_id, j) for j in self._tower_links]).reshape(-1, 2, 3)
        self._tower_lo = aabbs[:, 0]
        self._tower_hi = aabbs[:, 1]
        static = {}
        for name in rb.PLATFORM_LINKS:
            if rb.LINK_GEOMETRY[name].primitives:
                lo, hi = c.getAABB(self.robot_id, self.link_index[name])
                static[self.link_index[name]] = (np.array(lo), np.array(hi))
        # one index space for the self-pair test: arm links 0..6, then the static links
        static_ids = list(static)
        self._static_lo = np.array([static[k][0] for k in static_ids]).reshape(-1, 3)
        self._static_hi = np.array([static[k][1] for k in static_ids]).reshape(-1, 3)
        index = {link: k for k, link in enumerate(self.arm_links)}
        index.update({link: len(self.arm_links) + k for k, link in enumerate(static_ids)})
        self._pair_a = np.array([index[a] for a, _ in self.self_pairs], dtype=int)
        self._pair_b = np.array([index[b] for _, b in self.self_pairs], dtype=int)
        # capsules per arm link: (link slot, p0, p1, radius) in link frames
        slots, p0, p1, rad = [], [], [], []
        for k, name in enumerate(rb.ARM_LINKS):
            for prim in rb.LINK_GEOMETRY[name].primitives:
                if not isinstance(prim, rb.Capsule):
                    raise TypeError(f"broadphase expects capsules on arm link {name}, not {type(prim).__name__}")
                slots.append(k)
                p0.append(prim.p0)
                p1.append(prim.p1)
                rad.append(prim.radius)
        self._cap_slot = np.array(slots)
        self._cap_p0 = np.c_[np.array(p0), np.ones(len(p0))]
        self._cap_p1 = np.c_[np.array(p1), np.ones(len(p1))]
        self._cap_r = np.array(rad)
        self._pad = 0.01

    def arm_aabbs(self, qs: FloatArray) -> tuple[FloatArray, FloatArray]:
        """World AABBs ``(n, 7, 3)`` lo/hi of the arm links (``ARM_LINKS`` order), padded by 1 cm."""
        qs = np.atleast_2d(np.asarray(qs, float))
        frames = rb.fk_frames(qs)  # (n, 7, 4, 4): frames 0..6; link k (1..6) is frame k
        tool = rb.fk(qs)
        link_frames = np.concatenate([frames[:, 1:], tool[:, None]], axis=1)  # (n, 7, 4, 4)
        world = self.base_pose @ link_frames
        f = world[:, self._cap_slot]  # (n, ncap, 4, 4)
        a = np.einsum("nkij,kj->nki", f, self._cap_p0)[..., :3]
        b = np.einsum("nkij,kj->nki", f, self._cap_p1)[..., :3]
        r = (self._cap_r + self._pad)[None, :, None]
        lo_c = np.minimum(a, b) - r
        hi_c = np.maximum(a, b) + r
        nl = len(rb.ARM_LINKS)
        lo = np.full((len(qs), nl, 3), np.inf)
        hi = np.full((len(qs), nl, 3), -np.inf)
        for k in range(nl):
            m = self._cap_slot == k
            if m.any():
                lo[:, k] = lo_c[:, m].min(axis=1)
                hi[:, k] = hi_c[:, m].max(axis=1)
        return lo, hi

    def _candidate_masks(self, lo: FloatArray, hi: FloatArray) -> tuple[BoolArray, BoolArray]:
        """Overlap masks of padded AABBs for a batch: tower ``(n, 7, T)`` and self pairs ``(n, P)``."""
        m = self.margin
        tower = np.all(lo[:, :, None] <= self._tower_hi[None, None] + m, axis=3) & np.all(
            hi[:, :, None] >= self._tower_lo[None, None] - m, axis=3
        )
        n = len(lo)
        s_lo = np.broadcast_to(self._static_lo, (n,) + self._static_lo.shape)
        s_hi = np.broadcast_to(self._static_hi, (n,) + self._static_hi.shape)
        all_lo = np.concatenate([lo, s_lo], axis=1)
        all_hi = np.concatenate([hi, s_hi], axis=1)
        pa, pb = self._pair_a, self._pair_b
        sm = self.self_margin
        selfp = np.all(all_lo[:, pa] <= all_hi[:, pb] + sm, axis=2) & np.all(
            all_hi[:, pa] >= all_lo[:, pb] - sm, axis=2
        )
        return tower, selfp

    def in_collision(self, q: FloatArray) -> bool:
        """Whether the arm at ``q`` is within the margins of the tower, the platform or itself."""
        return bool(self.in_collision_batch(np.asarray(q, float)[None])[0])

    def in_collision_batch(self, qs: FloatArray) -> BoolArray:
        """:meth:`in_collision` over the rows of ``qs`` (numpy broadphase, exact PyBullet narrow phase)."""
        qs = np.atleast_2d(np.asarray(qs, float))
        self.n_checks += len(qs)
        lo, hi = self.arm_aabbs(qs)
        tower_m, self_m = self._candidate_masks(lo, hi)
        todo = np.flatnonzero(tower_m.any(axis=(1, 2)) | self_m.any(axis=1))
        out = np.zeros(len(qs), dtype=bool)
        c = self._client
        rid, tid = self.robot_id, self.tower_id
        for i in todo:
            self.set_joints(qs[i])
            hit = False
            for p in np.flatnonzero(self_m[i]):
                a, b = self.self_pairs[p]
                if c.getClosestPoints(rid, rid, self.self_margin, linkIndexA=a, linkIndexB=b):
                    hit = True
                    break
            if not hit:
                for k, j in zip(*np.nonzero(tower_m[i]), strict=True):
                    link = self.arm_links[k]
                    if c.getClosestPoints(rid, tid, self.margin, linkIndexA=link, linkIndexB=int(j)):
                        hit = True
                        break
            out[i] = hit
        return out

    def in_collision_reference(self, q: FloatArray) -> bool:
        """The same answer without the broadphase: every pair through PyBullet (slow; for tests)."""
        self.set_joints(q)
        c = self._client
        for a, b in self.self_pairs:
            if c.getClosestPoints(self.robot_id, self.robot_id, self.self_margin, linkIndexA=a, linkIndexB=b):
                return True
        pts = c.getClosestPoints(self.robot_id, self.tower_id, self.margin)
        arm = self._arm_set
        return any(p[3] in arm for p in pts)

    @property
    def _arm_set(self) -> frozenset[int]:
        return frozenset(self.arm_links)

    def link_clearances(self, q: FloatArray, max_distance: float = 0.5) -> FloatArray:
        """Signed distance (m) from each arm link (``ARM_LINKS`` order) to the tower, capped."""
        self.set_joints(q)
        c = self._client
        out = np.full(len(self.arm_links), max_distance)
        for k, link in enumerate(self.arm_links):
            pts = c.getClosestPoints(self.robot_id, self.tower_id, max_distance, linkIndexA=link)
            if pts:
                out[k] = min(max_distance, min(p[8] for p in pts))
        return out

    def clearance(self, q: FloatArray, max_distance: float = 0.5) -> float:
        """Smallest signed distance (m) from the arm to the tower (negative = penetration)."""
        return float(self.link_clearances(q, max_distance).min())

    def contacts(self, q: FloatArray) -> list[tuple[str, str, float]]:
        """(arm link, tower member, distance) for every pair closer than the margin at ``q``."""
        self.set_joints(q)
        names = {v: k for k, v in self.link_index.items()}
        pts = self._client.getClosestPoints(self.robot_id, self.tower_id, self.margin)
        return [
            (names[p[3]], self.member_of_link.get(p[4], "tower_base"), float(p[8]))
            for p in pts
            if p[3] in self._arm_set
        ]


@functools.lru_cache(maxsize=8)
def _default_scene(region: str) -> tuple[tw.Tower, tw.Region, tuple[object, ...]]:
    """The default tower, a region and its primitives: generated once per process (all immutable)."""
    tower = _default_tower()
    reg = tw.get_region(region, tower=tower)
    return tower, reg, tuple(tw.region_primitives(tower, reg))


@functools.lru_cache(maxsize=1)
def _default_tower() -> tw.Tower:
    return tw.generate_tower(tw.default_tower_config())


def _disconnect(client: bullet_client.BulletClient, tmp: tempfile.TemporaryDirectory[str]) -> None:
    with contextlib.suppress(Exception):
        client.disconnect()
    with contextlib.suppress(Exception):
        tmp.cleanup()


def _matrix_to_quat(rot: FloatArray) -> FloatArray:
    """xyzw quaternion of a rotation matrix (Shepperd's method)."""
    m = np.asarray(rot, float)
    tr = np.trace(m)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        w, x, y, z = 0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        w, x, y, z = (m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        w, x, y, z = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        w, x, y, z = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s
    q = np.array([x, y, z, w])
    return q / np.linalg.norm(q)


def variant_world(name: str, region: int, margin: float = 0.005) -> World:
    """A :class:`~towerbench.world.World` of ``region`` on variant ``name``'s tower.

    The region's primitives are computed on the variant tower and the robot is mounted on the variant's
    leg (its leg frame), so the arm meets the variant's steel where it meets the benchmark's.

    Raises:
        ConfigError, UnknownRegionError.
    """
    tower = variant_tower(name)
    reg = tw.get_region(region, tower=tower)
    pos, quat = tower.leg_frame(reg.leg, 0.0)
    with tempfile.TemporaryDirectory(prefix="towerbench-variant-") as tmp:
        urdf = Path(tmp) / "tower.urdf"
        write_tower_urdf(urdf, tw.region_primitives(tower, reg))
        return World(region, margin=margin, tower_urdf=urdf, mount_pose=pose_matrix(pos, quat))
