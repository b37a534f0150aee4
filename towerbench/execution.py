"""Simulated execution of a planned joint path on the digital twin (the paper's §4.2, in simulation).

1. **Time parameterisation.** The dense joint path is time-parameterised under the joint velocity and
   acceleration limits (``VELOCITY_LIMITS``, ``ACCEL_LIMITS``) with TOPP-RA (``toppra``: time-optimal
   along the path, a cubic spline through the path knots with zero end velocities).
2. **Execution.** In the world's own PyBullet client, a second copy of the robot is loaded from the world's
   URDF with ``URDF_USE_INERTIA_FROM_FILE`` and gravity on (the planning copy is parked far away for the
   duration and put back afterwards). Each arm joint runs PyBullet ``POSITION_CONTROL`` toward the
   trajectory's position and velocity with the URDF effort limit as the maximum force and the velocity
   limit as ``maxVelocity``; the simulation steps at 240 Hz.
3. **Monitoring**, after every step, on the *measured* joint state:

   * contact: ``getContactPoints`` between the arm links (link1–link6, tool) and the tower with a
     distance ``<= contact_tol`` (0 = touching): a real arm would hit the steel;
   * singularity: Yoshikawa manipulability below ``singular_fraction · C_MAX`` (default 0.05): near a
     singular configuration a real arm loses controllability (joint rates blow up for small task-space
     motions, which the paper's Test B executions suffered);
   * tracking: the largest joint error ``|q_ref − q|`` above ``tracking_tol`` (rad).

   The first violation ends the run and is the reason.

Two execution modes (:data:`EXECUTION_MODES`), both recorded by a run with ``execute=true``
(:func:`execution_modes`):

* ``dense`` — the dense joint path the motion check validated (``problem.path_joints``: in task space the IK
  samples along each straight tool segment), time-parameterised with TOPP-RA (:func:`execute_path`);
* ``waypoints`` — what a robot controller does with the planner's list of joint waypoints
  (:func:`execute_waypoints`): straight lines in joint space between consecutive waypoints' joint vectors,
  each a synchronised time-optimal trapezoidal move that starts and ends at rest within the velocity and
  acceleration limits (point-to-point, no blending; :func:`waypoint_trajectory`). In joint space this is the
  planned motion at another timing; in task space the joint-space chord between two IK solutions is *not*
  the checked straight tool line, so it can touch the tower or pass a singularity the plan did not.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from towerbench import robot as rb
from towerbench._quiet import quiet_stdout
from towerbench.errors import ConfigError, TowerbenchError
from towerbench.robot.mdh import EFFORT_LIMITS
from towerbench.types import FloatArray
from towerbench.world import World, _matrix_to_quat

log = logging.getLogger(__name__)

#: Simulation rate (Hz).
SIM_HZ = 240.0
#: Fraction of the acceleration limits handed to TOPP-RA (see :func:`time_parameterize`).
ACCEL_SAFETY = 0.75
#: Default singularity threshold as a fraction of ``C_MAX``.
SINGULAR_FRACTION = 0.05
#: The execution modes (see the module docstring).
EXECUTION_MODES = ("dense", "waypoints")
#: Largest arm-point travel (m) between the monitored samples of a joint-linear waypoint segment.
WAYPOINT_MAX_SWEEP = 0.0025


@dataclass(frozen=True)
class Trajectory:
    """A time-parameterised joint trajectory sampled at the simulation rate."""

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray

    @property
    def duration(self) -> float:
        """Duration (s)."""
        return float(self.t[-1])


@dataclass
class ExecutionResult:
    """Outcome of :func:`execute_path`.

    Attributes:
        success: The arm reached the goal without contact, singularity or tracking failure.
        reason: ``"ok"``, ``"contact"``, ``"singular"``, ``"tracking"`` or ``"goal_not_reached"``.
        max_tracking_error: Largest joint tracking error seen (rad).
        min_manipulability: Smallest manipulability of the measured configurations.
        duration: Duration of the time-parameterised trajectory (s).
        executed_time: Simulated time until the end or the failure (s).
        final_error: Largest joint error to the goal at the end (rad).
        path_s: Normalised arc length (0..1) of the planned path's points.
        path_manipulability: Manipulability along the planned path (the paper's Fig. 8b curve).
        contact: ``(arm link, tower member)`` of the first contact, if any.
        fail_time: Simulated time of the failure (s), if any.
    """

    success: bool
    reason: str
    max_tracking_error: float
    min_manipulability: float
    duration: float
    executed_time: float
    final_error: float
    path_s: FloatArray = field(repr=False)
    path_manipulability: FloatArray = field(repr=False)
    contact: tuple[str, str] | None = None
    fail_time: float | None = None


def path_arclength(joints: FloatArray) -> FloatArray:
    """Normalised cumulative joint-space arc length (0..1) of a joint path."""
    joints = np.atleast_2d(joints)
    seg = np.linalg.norm(np.diff(joints, axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(seg)]
    return s / s[-1] if s[-1] > 0 else np.linspace(0.0, 1.0, len(joints))


def manipulability_profile(joints: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(s, C(q))`` along a joint path (normalised arc length, Yoshikawa manipulability)."""
    joints = np.atleast_2d(np.asarray(joints, float))
    return path_arclength(joints), np.asarray(rb.manipulability(joints), float)


def time_parameterize(
    joints: FloatArray,
    vmax: FloatArray | None = None,
    amax: FloatArray | None = None,
    dt: float = 1.0 / SIM_HZ,
    max_knots: int = 400,
) -> Trajectory:
    """Time-optimal parameterisation of a joint path under velocity and acceleration limits (TOPP-RA).

    Args:
        joints: Dense joint path ``(n, 6)``.
        vmax: Joint velocity limits (rad/s); default ``VELOCITY_LIMITS``.
        amax: Joint acceleration limits (rad/s²); default ``ACCEL_LIMITS``.
        dt: Output sampling step (s).
        max_knots: The spline goes through at most this many path points (uniform in arc length, ends kept).
    """
    import toppra
    import toppra.algorithm
    import toppra.constraint

    joints = np.atleast_2d(np.asarray(joints, float))
    vmax = rb.VELOCITY_LIMITS if vmax is None else np.asarray(vmax, float)
    amax = rb.ACCEL_LIMITS if amax is None else np.asarray(amax, float)
    s = path_arclength(joints)
    keep = np.r_[0, np.flatnonzero(np.diff(s) > 1e-9) + 1]
    joints, s = joints[keep], s[keep]
    if len(joints) < 2:
        q = np.repeat(joints[:1], 2, axis=0)
        z = np.zeros_like(q)
        return Trajectory(np.array([0.0, dt]), q, z, z)
    if len(joints) > max_knots:
        idx = np.unique(np.searchsorted(s, np.linspace(0.0, 1.0, max_knots)).clip(0, len(s) - 1))
        joints, s = joints[idx], s[idx]
    path = toppra.SplineInterpolator(s, joints, bc_type="clamped")
    vel = toppra.constraint.JointVelocityConstraint(np.column_stack([-vmax, vmax]))
    # TOPP-RA imposes the acceleration limit at its gridpoints only; between them the sampled trajectory
    # overshoots by up to ~25 % (measured), so it is given ACCEL_SAFETY of the limit
    acc = toppra.constraint.JointAccelerationConstraint(np.column_stack([-amax, amax]) * ACCEL_SAFETY)
    algo = toppra.algorithm.TOPPRA([vel, acc], path, parametrizer="ParametrizeConstAccel")
    traj = algo.compute_trajectory(0.0, 0.0)
    if traj is None:
        raise ConfigError("time parameterisation failed (TOPP-RA found no feasible profile)")
    t = np.arange(0.0, traj.duration + dt, dt)
    t[-1] = min(t[-1], traj.duration)
    return Trajectory(t, traj(t), traj(t, 1), traj(t, 2))


def waypoint_trajectory(
    waypoints: FloatArray,
    vmax: FloatArray | None = None,
    amax: FloatArray | None = None,
    dt: float = 1.0 / SIM_HZ,
) -> Trajectory:
    """Point-to-point joint interpolation through ``waypoints``, as a controller runs a list of joint targets.

    Each segment is a straight line in joint space, ``q = q_i + s(t) (q_{i+1} − q_i)``, with a time-optimal
    trapezoidal (or triangular) profile of ``s`` from rest to rest: the slowest joint of the segment runs at
    its velocity and acceleration limit, the others are synchronised to it. Repeated waypoints are skipped.

    Args:
        waypoints: Joint vectors ``(n, 6)`` (rad).
        vmax: Joint velocity limits (rad/s); default ``VELOCITY_LIMITS``.
        amax: Joint acceleration limits (rad/s²); default ``ACCEL_LIMITS``.
        dt: Output sampling step (s).
    """
    wp = np.atleast_2d(np.asarray(waypoints, float))
    vmax = rb.VELOCITY_LIMITS if vmax is None else np.asarray(vmax, float)
    amax = rb.ACCEL_LIMITS if amax is None else np.asarray(amax, float)
    keep = np.r_[True, np.abs(np.diff(wp, axis=0)).max(axis=1) > 1e-12]
    wp = wp[keep]
    if len(wp) < 2:
        q = np.repeat(wp[:1], 2, axis=0)
        z = np.zeros_like(q)
        return Trajectory(np.array([0.0, dt]), q, z, z)
    delta = np.diff(wp, axis=0)
    span = np.abs(delta)
    with np.errstate(divide="ignore"):
        vs = np.min(np.where(span > 0, vmax / span, np.inf), axis=1)  # path-parameter velocity limit (1/s)
        acc = np.min(np.where(span > 0, amax / span, np.inf), axis=1)  # and acceleration limit (1/s²)
    tri = vs**2 / acc >= 1.0
    t_acc = np.where(tri, np.sqrt(1.0 / acc), vs / acc)
    v_peak = acc * t_acc
    seg_t = np.where(tri, 2.0 * t_acc, t_acc + 1.0 / vs)
    starts = np.r_[0.0, np.cumsum(seg_t)]
    t = np.arange(0.0, starts[-1] + dt, dt)
    t[-1] = min(t[-1], starts[-1])
    i = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(seg_t) - 1)
    tau = np.clip(t - starts[i], 0.0, seg_t[i])
    ta, tt, a, vp = t_acc[i], seg_t[i], acc[i], v_peak[i]
    rise, fall = tau < ta, tau > tt - ta
    cruise = 0.5 * a * ta**2 + vp * (tau - ta)
    s = np.where(rise, 0.5 * a * tau**2, np.where(fall, 1.0 - 0.5 * a * (tt - tau) ** 2, cruise))
    sd = np.where(rise, a * tau, np.where(fall, a * (tt - tau), vp))
    sdd = np.where(rise, a, np.where(fall, -a, 0.0))
    d = delta[i]
    return Trajectory(t, wp[i] + s[:, None] * d, sd[:, None] * d, sdd[:, None] * d)


def interpolate_waypoints(waypoints: FloatArray, max_sweep: float = WAYPOINT_MAX_SWEEP) -> FloatArray:
    """The joint-linear motion through ``waypoints``, subdivided so no arm point moves more than ``max_sweep``."""
    from towerbench.robot.sweep import joint_sweep_radii

    wp = np.atleast_2d(np.asarray(waypoints, float))
    radii = joint_sweep_radii()
    out = [wp[:1]]
    for a, b in zip(wp[:-1], wp[1:], strict=True):
        n = max(1, math.ceil(float(np.abs(b - a) @ radii) / max_sweep))
        out.append(a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a))
    return np.concatenate(out)


@dataclass(frozen=True)
class ExecutionParams:
    """Limits and gains of the simulated execution.

    Attributes:
        singular_fraction: Manipulability threshold as a fraction of ``C_MAX``.
        tracking_tol: Largest allowed joint tracking error (rad).
        contact_tol: Contact when an arm link is within this distance of the tower (m; 0 = touching).
        goal_tol: Largest joint error to the goal after settling (rad).
        settle_time: Time the final target is held after the trajectory (s).
        position_gain: PyBullet position gain.
        velocity_gain: PyBullet velocity gain.
        gravity: Gravity along world ``-z`` (m/s²).
    """

    singular_fraction: float = SINGULAR_FRACTION
    tracking_tol: float = 0.02
    contact_tol: float = 0.0
    goal_tol: float = 0.005
    settle_time: float = 0.5
    position_gain: float = 0.3
    velocity_gain: float = 1.0
    gravity: float = 9.81


def execute_path(
    world: World,
    joints: FloatArray,
    params: ExecutionParams | None = None,
    trajectory: Trajectory | None = None,
) -> ExecutionResult:
    """Time-parameterise and execute a joint path in ``world``'s PyBullet client, monitoring it.

    Args:
        world: The (registered) world; its client is used and restored afterwards.
        joints: Dense joint path ``(n, 6)`` (e.g. ``problem.path_joints(path)``).
        params: Execution settings.
        trajectory: A ready trajectory (skips the time parameterisation).
    """
    params = params or ExecutionParams()
    joints = np.atleast_2d(np.asarray(joints, float))
    s, manip = manipulability_profile(joints)
    traj = trajectory or time_parameterize(joints)
    threshold = params.singular_fraction * rb.C_MAX
    c = world.client
    pb = _pybullet()
    far = [1000.0, 1000.0, 1000.0]
    c.resetBasePositionAndOrientation(world.robot_id, far, [0.0, 0.0, 0.0, 1.0])
    with quiet_stdout():
        rid = c.loadURDF(
            str(world.spec.robot_urdf),
            basePosition=world.mount_pose[:3, 3].tolist(),
            baseOrientation=_matrix_to_quat(world.mount_pose[:3, :3]).tolist(),
            useFixedBase=True,
            flags=pb.URDF_USE_INERTIA_FROM_FILE,
        )
    try:
        return _run(world, rid, traj, s, manip, threshold, params)
    finally:
        c.removeBody(rid)
        c.setGravity(0.0, 0.0, 0.0)
        c.resetBasePositionAndOrientation(
            world.robot_id, world.mount_pose[:3, 3].tolist(), _matrix_to_quat(world.mount_pose[:3, :3]).tolist()
        )


def _pybullet():  # noqa: ANN202 - the module
    with quiet_stdout():
        import pybullet
    return pybullet


def _run(
    world: World,
    rid: int,
    traj: Trajectory,
    s: FloatArray,
    manip: FloatArray,
    threshold: float,
    params: ExecutionParams,
) -> ExecutionResult:
    c = world.client
    pb = _pybullet()
    infos = [c.getJointInfo(rid, j) for j in range(c.getNumJoints(rid))]
    joints = {info[1].decode(): j for j, info in enumerate(infos)}
    names = {j: info[12].decode() for j, info in enumerate(infos)}
    idx = [joints[n] for n in rb.JOINT_NAMES]
    arm = {joints_link for joints_link, n in names.items() if n in rb.ARM_LINKS}
    c.setGravity(0.0, 0.0, -params.gravity)
    c.setTimeStep(1.0 / SIM_HZ)
    for j, q in zip(idx, traj.q[0], strict=True):
        c.resetJointState(rid, j, float(q), 0.0)
    vmax = rb.VELOCITY_LIMITS
    n_ref = len(traj.t)
    n_total = n_ref + int(math.ceil(params.settle_time * SIM_HZ))
    max_err = 0.0
    min_m = math.inf
    reason, contact, fail_t = "ok", None, None
    q_meas = traj.q[0]
    k = 0
    for k in range(n_total):
        i = min(k, n_ref - 1)
        q_ref, qd_ref = traj.q[i], (traj.qd[i] if k < n_ref else np.zeros(6))
        for a, j in enumerate(idx):
            c.setJointMotorControl2(
                rid,
                j,
                pb.POSITION_CONTROL,
                targetPosition=float(q_ref[a]),
                targetVelocity=float(qd_ref[a]),
                force=float(EFFORT_LIMITS[a]),
                maxVelocity=float(vmax[a]),
                positionGain=params.position_gain,
                velocityGain=params.velocity_gain,
            )
        c.stepSimulation()
        q_meas = np.array([st[0] for st in c.getJointStates(rid, idx)])
        err = float(np.max(np.abs(q_meas - q_ref)))
        max_err = max(max_err, err)
        m = float(rb.manipulability(q_meas))
        min_m = min(min_m, m)
        hits = [p for p in c.getContactPoints(rid, world.tower_id) if p[3] in arm and p[8] <= params.contact_tol]
        if hits:
            reason = "contact"
            contact = (names[hits[0][3]], world.member_of_link.get(hits[0][4], "tower_base"))
        elif m < threshold:
            reason = "singular"
        elif err > params.tracking_tol:
            reason = "tracking"
        if reason != "ok":
            fail_t = (k + 1) / SIM_HZ
            break
    final_err = float(np.max(np.abs(q_meas - traj.q[-1])))
    if reason == "ok" and final_err > params.goal_tol:
        reason = "goal_not_reached"
    res = ExecutionResult(
        success=reason == "ok",
        reason=reason,
        max_tracking_error=max_err,
        min_manipulability=min_m,
        duration=traj.duration,
        executed_time=(k + 1) / SIM_HZ,
        final_error=final_err,
        path_s=s,
        path_manipulability=manip,
        contact=contact,
        fail_time=fail_t,
    )
    log.info(
        "execution: %s (max tracking %.4f rad, min manipulability %.4g, duration %.2f s)",
        res.reason,
        res.max_tracking_error,
        res.min_manipulability,
        res.duration,
    )
    return res


def execute_waypoints(world: World, waypoints: FloatArray, params: ExecutionParams | None = None) -> ExecutionResult:
    """Execute the joint-waypoint mode: :func:`waypoint_trajectory` through ``waypoints``, same monitors.

    The result's ``path_s``/``path_manipulability`` are those of the joint-linear motion
    (:func:`interpolate_waypoints`), the motion the controller actually commands.
    """
    wp = np.atleast_2d(np.asarray(waypoints, float))
    return execute_path(world, interpolate_waypoints(wp), params, trajectory=waypoint_trajectory(wp))


def execution_modes(
    world: World, problem: Any, path: FloatArray, params: ExecutionParams | None = None
) -> dict[str, Any]:
    """Execute a planned path in both modes; the trial-record fields (``execute=true``).

    Dense tracking gives ``executed``, ``execution_reason``, ``execution_min_manipulability``,
    ``execution_duration_s`` and the TOPP-RA timing of the dense rows (``joint_trajectory_t``,
    ``joint_trajectory_timing``); the joint-waypoint mode gives the same four with the suffix ``_waypoints``
    (``execution_duration_waypoints_s``). The waypoints are the planner's waypoints as joint vectors
    (``problem.to_joints_batch``: IK on the query's branch in task space). A mode whose trajectory cannot be
    made (e.g. TOPP-RA finds no profile) is a failed execution with reason ``parameterisation: …``.

    Args:
        world: The problem's world.
        problem: A :class:`~towerbench.problem.PlanningProblem` (``path_joints``, ``to_joints_batch``).
        path: Planning-space waypoints of a successful plan.
        params: Execution settings (both modes).
    """
    from towerbench.metrics import TIMING_TOPPRA, joint_trajectory

    path = np.atleast_2d(np.asarray(path, float))
    rec: dict[str, Any] = {}
    try:
        joints = joint_trajectory(problem, path)
        traj = time_parameterize(joints)
        ex = execute_path(world, joints, params, trajectory=traj)
    except TowerbenchError as err:
        rec.update(
            executed=False,
            execution_reason=f"parameterisation: {err}",
            execution_min_manipulability=None,
            execution_duration_s=None,
        )
    else:
        # each row's time: when the TOPP-RA trajectory reaches the row's normalised joint arc length
        times = np.interp(path_arclength(joints), path_arclength(traj.q), traj.t)
        rec.update(
            executed=bool(ex.success),
            execution_reason=ex.reason,
            execution_min_manipulability=float(ex.min_manipulability),
            execution_duration_s=float(ex.duration),
            joint_trajectory_t=np.maximum.accumulate(times).tolist(),
            joint_trajectory_timing=TIMING_TOPPRA,
        )
    wp = np.asarray(problem.to_joints_batch(path), float)
    if np.isnan(wp).any():
        rec.update(
            executed_waypoints=False,
            execution_reason_waypoints="parameterisation: a waypoint has no IK",
            execution_min_manipulability_waypoints=None,
            execution_duration_waypoints_s=None,
        )
        return rec
    exw = execute_waypoints(world, wp, params)
    rec.update(
        executed_waypoints=bool(exw.success),
        execution_reason_waypoints=exw.reason,
        execution_min_manipulability_waypoints=float(exw.min_manipulability),
        execution_duration_waypoints_s=float(exw.duration),
    )
    return rec
