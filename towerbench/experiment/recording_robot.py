"""The robot in an MCAP recording: the arm's frames, its drawn links and the timing of a trial's playback.

Foxglove's 3D panel runs no kinematics: every link is sent as a ``FrameTransform`` at the rows of the trial's
joint trajectory (at most :data:`PLAYBACK_HZ` per second), and ``/robot`` draws each link's collision shapes in
its own frame so they move with it. Times are real: a trial plays from its ``started_at``.
"""

from __future__ import annotations

import datetime as _dt
import logging
from collections.abc import Mapping
from typing import Any

import numpy as np

from towerbench.experiment.recording_messages import (
    BASE_FRAME,
    WORLD_FRAME,
    pose,
    rgba,
    rotation_to_quat_xyzw,
    scene_entity,
    vec3,
)

log = logging.getLogger(__name__)

#: Most robot samples (``/tf`` and ``/trial/joint_states``) per second of playback.
PLAYBACK_HZ = 60.0

#: Moving links of the arm and the MDH frame each rides on (``tool``: frame 6 moved to the tool tip).
_ARM_FRAMES = (("link1", 1), ("link2", 2), ("link3", 3), ("link4", 4), ("link5", 5), ("link6", 6))


def start_ns(started_at: Any) -> int | None:
    """Log time (ns since the Unix epoch) of an ISO 8601 ``started_at`` (naive = local time), else None."""
    if not isinstance(started_at, str):
        return None
    try:
        when = _dt.datetime.fromisoformat(started_at)
    except ValueError:
        log.warning("started_at %r is not ISO 8601; the trial follows the previous one", started_at)
        return None
    return round(when.timestamp() * 1e9)


def trial_trajectory(
    meta: Mapping[str, Any], metrics: Mapping[str, Any], problem: Any, path: Any
) -> tuple[np.ndarray, np.ndarray, str | None]:
    """``(joints, times, timing)`` to play back: the executable trajectory, else the waypoints, else the start."""
    from towerbench.metrics import TIMING_CONSTANT_SPEED, constant_speed_times

    joints = first_given(metrics.get("joint_trajectory"), meta.get("joint_trajectory"))
    times = first_given(
        meta.get("joint_trajectory_t"), metrics.get("joint_trajectory_t")
    )  # the record's: maybe TOPP-RA
    timing = meta.get("joint_trajectory_timing") or metrics.get("joint_trajectory_timing")
    if joints is None:
        times, timing = None, None
        joints = first_given(metrics.get("joint_path"))
        if joints is None and path is not None and len(path) and problem is not None:
            joints = np.asarray(problem.to_joints_batch(np.asarray(path, float)))
    if joints is None or not len(joints):
        start = getattr(problem, "start", None)  # a failed trial: show the arm at its start
        joints = []
        if start is not None and hasattr(problem, "to_joints_batch"):
            try:  # a by-product: a problem that cannot map its start (invalid, a plugin's toy) shows no arm
                with np.errstate(all="ignore"):
                    q0 = np.asarray(problem.to_joints_batch(np.atleast_2d(np.asarray(start, float))), float)
            except Exception as err:
                log.debug("no start configuration to show: %s: %s", type(err).__name__, err)
                q0 = np.zeros((0, 6))
            joints = q0 if q0.ndim == 2 and len(q0) and np.isfinite(q0).all() else []
    joints = np.atleast_2d(np.asarray(joints, float)) if len(joints) else np.zeros((0, 6))
    if times is None or len(times) != len(joints):
        times, timing = constant_speed_times(joints), (TIMING_CONSTANT_SPEED if len(joints) > 1 else timing)
    return joints, np.asarray(times, float), timing


def first_given(*values: Any) -> Any:
    """The first of ``values`` that is a non-empty sequence or array, else None."""
    return next((v for v in values if v is not None and len(v)), None)


def playback_indices(times: np.ndarray, hz: float = PLAYBACK_HZ) -> np.ndarray:
    """Rows of a timed trajectory to publish: the first row at or after every ``1/hz`` tick, and the last."""
    times = np.asarray(times, float)
    if len(times) == 0:
        return np.zeros(0, int)
    ticks = np.arange(0.0, float(times[-1]), 1.0 / hz)
    idx = np.searchsorted(times, ticks, side="left").clip(0, len(times) - 1)
    return np.unique(np.r_[0, idx, len(times) - 1])


def arm_frames(q: np.ndarray) -> list[tuple[str, str, np.ndarray]]:
    """``(parent, child, pose of child in parent)`` of the moving links at joint vector ``q``."""
    from towerbench.robot.kinematics import fk_frames
    from towerbench.robot.mdh import TOOL_LENGTH

    frames = fk_frames(np.asarray(q, float))
    out: list[tuple[str, str, np.ndarray]] = []
    parent, parent_pose = BASE_FRAME, np.eye(4)
    for name, i in _ARM_FRAMES:
        out.append((parent, name, np.linalg.inv(parent_pose) @ frames[i]))
        parent, parent_pose = name, frames[i]
    tool = np.eye(4)
    tool[2, 3] = TOOL_LENGTH  # the tool frame sits at the tool tip, on the flange's z axis
    out.append(("link6", "tool", tool))
    return out


def static_frames(world: Any, base_pose: np.ndarray) -> list[tuple[str, str, np.ndarray]]:
    """``(parent, child, pose)`` of the robot's fixed links: the URDF tree from ``world`` when it has the
    robot (``mount`` → ``platform`` → ``upper_gripper``/``base_link``), else ``world`` → ``base_link``."""
    from towerbench.robot.geometry import LINK_PARENT, PLATFORM_LINKS

    client = getattr(world, "client", None)
    links = getattr(world, "link_index", None)
    mount = getattr(world, "mount_pose", None)
    if client is None or links is None or mount is None:
        return [(WORLD_FRAME, BASE_FRAME, base_pose)]
    poses = {"mount": np.asarray(mount, float)}
    for name in PLATFORM_LINKS[1:]:
        state = client.getLinkState(world.robot_id, links[name], computeForwardKinematics=True)
        t = np.eye(4)
        t[:3, :3] = np.asarray(client.getMatrixFromQuaternion(state[5]), float).reshape(3, 3)
        t[:3, 3] = state[4]
        poses[name] = t
    poses[BASE_FRAME] = base_pose  # the planner's base frame, exactly (PyBullet's is float32)
    out = [(WORLD_FRAME, "mount", poses["mount"])]
    out += [(LINK_PARENT[n], n, np.linalg.inv(poses[LINK_PARENT[n]]) @ poses[n]) for n in PLATFORM_LINKS[1:]]
    return out


def robot_entities(ns: int) -> list[dict[str, Any]]:
    """One frame-locked ``SceneEntity`` per robot link with its collision primitives (link frame)."""
    from towerbench.robot import geometry as geo

    ents = []
    for link in geo.LINKS:
        cubes: list[dict[str, Any]] = []
        spheres: list[dict[str, Any]] = []
        cylinders: list[dict[str, Any]] = []
        color = rgba(link.rgba)
        for prim in link.primitives:
            if isinstance(prim, geo.Box):
                q = rotation_to_quat_xyzw(geo.rpy_matrix(prim.rpy))
                cubes.append(
                    {"pose": pose(prim.center, q), "size": vec3(2.0 * np.asarray(prim.half_extents)), "color": color}
                )
                continue
            p0, p1 = np.asarray(prim.p0, float), np.asarray(prim.p1, float)
            d = 2.0 * float(prim.radius)
            axis = p1 - p0
            length = float(np.linalg.norm(axis))
            q = rotation_to_quat_xyzw(geo.rotation_z_to(axis)) if length > 0 else np.array([0.0, 0, 0, 1])
            cylinders.append(
                {
                    "pose": pose(0.5 * (p0 + p1), q),
                    "size": {"x": d, "y": d, "z": length},
                    "bottom_scale": 1.0,
                    "top_scale": 1.0,
                    "color": color,
                }
            )
            if isinstance(prim, geo.Capsule):  # the capsule's round ends
                spheres += [{"pose": pose(p), "size": vec3((d, d, d)), "color": color} for p in (p0, p1)]
        if cubes or spheres or cylinders:
            ents.append(
                scene_entity(
                    f"robot/{link.name}",
                    ns,
                    frame_id=link.name,
                    frame_locked=True,
                    cubes=cubes,
                    spheres=spheres,
                    cylinders=cylinders,
                )
            )
    return ents
