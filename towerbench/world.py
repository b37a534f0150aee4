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
import os
import tempfile
import weakref
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet
from pybullet_utils import bullet_client

from towerbench import robot as rb
from towerbench import tower as tw
from towerbench.errors import ConfigError
from towerbench.types import BoolArray, FloatArray


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence C-level stdout (PyBullet prints on connect and load) for the enclosed block."""
    try:
        fd = os.dup(1)
    except OSError:  # no usable stdout: nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            try:
                yield
            finally:
                os.dup2(fd, 1)
    finally:
        os.close(fd)


def pose_matrix(pos: FloatArray, quat_xyzw: FloatArray) -> FloatArray:
    """4×4 homogeneous matrix from a position and an ``xyzw`` quaternion."""
    x, y, z, w = (float(v) for v in quat_xyzw)
    rot = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    t = np.eye(4)
    t[:3, :3] = rot
    t[:3, 3] = np.asarray(pos, float)
    return t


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
        self.region = tw.get_region(region)
        self.margin = float(margin)
        self.self_margin = float(self_margin)
        self.tower = tw.generate_tower(tw.default_tower_config())
        self.primitives = tw.region_primitives(self.tower, self.region)
        self.climb = float(self.region.climb if climb is None else climb)
        pos, quat = self.tower.leg_frame(self.region.leg, 0.0)
        self.mount_pose = pose_matrix(pos, quat) if mount_pose is None else np.asarray(mount_pose, float)
        self._tmp = tempfile.TemporaryDirectory(prefix="towerbench-world-")
        tmp = Path(self._tmp.name)
        if tower_urdf is None:
            tower_urdf = tmp / "tower.urdf"
            tw.write_tower_urdf(tower_urdf, self.primitives)
        if robot_urdf is None:
            robot_urdf = tmp / "robot.urdf"
            Path(robot_urdf).write_text(rb.robot_urdf(climb=self.climb, lead_screw=0.0))
        self._client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self._finalizer = weakref.finalize(self, _disconnect, self._client, self._tmp)
        self._load(Path(tower_urdf), Path(robot_urdf))
        self.n_checks = 0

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
        links = {c.getJointInfo(self.robot_id, j)[12].decode(): j for j in range(c.getNumJoints(self.robot_id))}
        joints = {c.getJointInfo(self.robot_id, j)[1].decode(): j for j in range(c.getNumJoints(self.robot_id))}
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
            self.region.id, self.mount_pose, self.climb, self.base_pose, tower_path, robot_path,
            self.member_of_link,
        )
        self._q = None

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
        c = self._client
        for j, v in zip(self.joint_indices, q):
            c.resetJointState(self.robot_id, j, float(v))
        self._q = q

    def tool_pose(self, q: FloatArray) -> FloatArray:
        """World pose (4×4) of the tool tip at ``q``, from the kinematics module (no PyBullet)."""
        return self.base_pose @ rb.fk(np.asarray(q, float))

    def ee_position(self, q: FloatArray) -> FloatArray:
        """World position(s) of the tool tip for ``q`` of shape ``(6,)`` or ``(n, 6)``."""
        t = rb.fk(np.asarray(q, float))
        return t[..., :3, 3] @ self.base_pose[:3, :3].T + self.base_pose[:3, 3]

    # ------------------------------------------------------------------ collision
    def in_collision(self, q: FloatArray) -> bool:
        """Whether the arm at ``q`` is within the margins of the tower, the platform or itself."""
        self.set_joints(q)
        self.n_checks += 1
        c = self._client
        for a, b in self.self_pairs:
            if c.getClosestPoints(self.robot_id, self.robot_id, self.self_margin, linkIndexA=a, linkIndexB=b):
                return True
        pts = c.getClosestPoints(self.robot_id, self.tower_id, self.margin)
        arm = self._arm_set
        return any(p[3] in arm for p in pts)

    @property
    def _arm_set(self) -> frozenset[int]:
        s = getattr(self, "_arm_set_cache", None)
        if s is None:
            s = frozenset(self.arm_links)
            self._arm_set_cache = s
        return s

    def in_collision_batch(self, qs: FloatArray) -> BoolArray:
        """:meth:`in_collision` over the rows of ``qs``."""
        return np.array([self.in_collision(q) for q in np.atleast_2d(qs)], dtype=bool)

    def link_clearances(self, q: FloatArray, max_distance: float = 0.5) -> FloatArray:
        """Signed distance (m) from each arm link (``ARM_LINKS`` order) to the tower, capped at ``max_distance``."""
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
