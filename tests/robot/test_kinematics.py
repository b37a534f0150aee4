"""Kinematics of the arm: FK and Jacobian against PyBullet and finite differences, IK round trips,
manipulability and its maximum."""

from __future__ import annotations

import numpy as np
import pybullet
import pytest
from pybullet_utils import bullet_client

from towerbench import robot as rb
from towerbench.robot import kinematics as kin
from towerbench.robot.geometry import LINK_GEOMETRY, base_pose, link_inertia

ARM_FRAMES = ("base_link", "link1", "link2", "link3", "link4", "link5", "link6")


def _random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform(rb.JOINT_LOWER, rb.JOINT_UPPER, size=(n, 6))


@pytest.fixture(scope="module")
def bullet(tmp_path_factory: pytest.TempPathFactory):
    """Robot URDF (climb fixed at 0) in a DIRECT client; yields (client, body, link index, joint index)."""
    path = rb.write_robot_urdf(tmp_path_factory.mktemp("urdf") / "robot.urdf", climb=0.0)
    client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    body = client.loadURDF(str(path), useFixedBase=True)
    n = client.getNumJoints(body)
    links = {client.getJointInfo(body, j)[12].decode(): j for j in range(n)}
    joints = {client.getJointInfo(body, j)[1].decode(): j for j in range(n)}
    yield client, body, links, joints
    client.disconnect()


def _set(client, body, joints, q: np.ndarray) -> None:
    for name, value in zip(rb.JOINT_NAMES, q, strict=True):
        client.resetJointState(body, joints[name], float(value))


def _bullet_pose(client, body, link: int) -> np.ndarray:
    state = client.getLinkState(body, link, computeForwardKinematics=True)
    pose = np.eye(4)
    pose[:3, :3] = np.reshape(client.getMatrixFromQuaternion(state[5]), (3, 3))
    pose[:3, 3] = state[4]
    return pose


# ---------------------------------------------------------------------------------------------- FK


def test_fk_shapes_and_batching() -> None:
    rng = np.random.default_rng(0)
    q = _random_q(rng, 24).reshape(2, 3, 4, 6)
    frames = rb.fk_frames(q)
    assert frames.shape == (2, 3, 4, 7, 4, 4)
    assert rb.fk(q).shape == (2, 3, 4, 4, 4)
    assert rb.jacobian(q).shape == (2, 3, 4, 6, 6)
    # batched result equals the one-at-a-time result
    single = np.array([rb.fk(x) for x in q.reshape(-1, 6)]).reshape(2, 3, 4, 4, 4)
    np.testing.assert_allclose(rb.fk(q), single, atol=1e-15)
    assert rb.fk(np.zeros((1000, 6))).shape == (1000, 4, 4)


def test_fk_zero_configuration_is_stretched_up() -> None:
    """At q = 0 the arm points straight up: TCP on z0 at d1 + a2 + d4 + d6 + tool."""
    tcp = rb.fk(np.zeros(6))
    height = rb.MDH_D[0] + rb.MDH_A[2] + rb.MDH_D[3] + rb.MDH_D[5] + rb.TOOL_LENGTH
    np.testing.assert_allclose(tcp[:3, 3], [0.0, 0.0, height], atol=1e-15)
    np.testing.assert_allclose(tcp[:3, 2], [0.0, 0.0, 1.0], atol=1e-15)
    # the flange is TOOL_LENGTH behind the TCP along z6
    np.testing.assert_allclose(rb.flange_pose(np.zeros(6))[2, 3], height - rb.TOOL_LENGTH, atol=1e-15)


def test_wrist_axes_intersect() -> None:
    rng = np.random.default_rng(1)
    frames = rb.fk_frames(_random_q(rng, 50))
    np.testing.assert_allclose(frames[:, 4, :3, 3], frames[:, 5, :3, 3], atol=1e-14)
    # frame 6 origin lies on axis z6 through the wrist centre, d6 away
    d = frames[:, 6, :3, 3] - frames[:, 5, :3, 3]
    np.testing.assert_allclose(d, rb.MDH_D[5] * frames[:, 6, :3, 2], atol=1e-14)


def test_fk_matches_pybullet(bullet) -> None:
    client, body, links, joints = bullet
    rng = np.random.default_rng(2)
    mount_base = base_pose(0.0)
    worst_p, worst_r = 0.0, 0.0
    for q in _random_q(rng, 200):
        _set(client, body, joints, q)
        frames = mount_base @ rb.fk_frames(q)
        expected = list(frames) + [mount_base @ rb.fk(q)]
        for name, want in zip((*ARM_FRAMES, "tool"), expected, strict=True):
            got = _bullet_pose(client, body, links[name])
            worst_p = max(worst_p, np.abs(got[:3, 3] - want[:3, 3]).max())
            worst_r = max(worst_r, np.linalg.norm(kin.rotation_log(got[:3, :3] @ want[:3, :3].T)))
    assert worst_p < 1e-6
    assert worst_r < 1e-6


# ---------------------------------------------------------------------------------------------- Jacobian


def test_jacobian_matches_pybullet(bullet) -> None:
    client, body, links, joints = bullet
    movable = [j for j in range(client.getNumJoints(body)) if client.getJointInfo(body, j)[2] != pybullet.JOINT_FIXED]
    arm_cols = [movable.index(joints[n]) for n in rb.JOINT_NAMES]
    # localPosition is in the link (URDF) frame here, not the inertial frame: the tool frame is the TCP.
    # The tool's centre of mass is off its frame origin, so a wrong convention would fail this test.
    assert np.linalg.norm(link_inertia(LINK_GEOMETRY["tool"])[1]) > 0.03
    rng = np.random.default_rng(3)
    for q in _random_q(rng, 30):
        _set(client, body, joints, q)
        full = np.zeros(len(movable))
        full[arm_cols] = q
        lin, ang = client.calculateJacobian(
            body, links["tool"], [0.0, 0.0, 0.0], full.tolist(), [0.0] * len(full), [0.0] * len(full)
        )
        jb = np.vstack([np.asarray(lin)[:, arm_cols], np.asarray(ang)[:, arm_cols]])
        np.testing.assert_allclose(rb.jacobian(q), jb, atol=1e-6)


def test_jacobian_matches_finite_differences() -> None:
    rng = np.random.default_rng(4)
    q = _random_q(rng, 40)
    h = 1e-6
    jac = rb.jacobian(q)
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        tp, tm = rb.fk(q + dq), rb.fk(q - dq)
        dp = (tp[:, :3, 3] - tm[:, :3, 3]) / (2 * h)
        dw = kin.rotation_log(tp[:, :3, :3] @ np.swapaxes(tm[:, :3, :3], -1, -2)) / (2 * h)
        np.testing.assert_allclose(jac[:, :3, i], dp, atol=1e-6)
        np.testing.assert_allclose(jac[:, 3:, i], dw, atol=1e-6)


# ---------------------------------------------------------------------------------------------- IK


def _angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(np.angle(np.exp(1j * (a - b))))


def test_ik_round_trip_all_branches() -> None:
    rng = np.random.default_rng(5)
    q = _random_q(rng, 500)
    pose = rb.fk(q)
    sols, valid = rb.ik(pose)
    assert sols.shape == (500, 8, 6) and valid.shape == (500, 8)
    assert valid.sum(axis=1).mean() > 4.0  # typically 4-8 of 8 branches are inside the limits
    # every valid branch reproduces the pose
    err = np.abs(rb.fk(sols) - pose[:, None])
    assert np.where(valid[..., None, None], err, 0.0).max() < 1e-9
    assert np.all(rb.within_limits(sols[valid]))
    # every valid solution is labelled with its own branch
    assert np.all(rb.branch_of(sols)[valid] == np.nonzero(valid)[1])
    # the original configuration's branch returns it (mod 2 pi)
    own = rb.branch_of(q)
    rows = np.arange(len(q))
    assert np.all(valid[rows, own])
    assert _angle_diff(sols[rows, own], q).max() < 1e-8


def test_ik_branch_and_closest() -> None:
    rng = np.random.default_rng(6)
    q = _random_q(rng, 100)
    pose = rb.fk(q)
    for b in range(8):
        qb, ok = rb.ik_branch(pose, b)
        sols, valid = rb.ik(pose)
        np.testing.assert_array_equal(ok, valid[:, b])
        np.testing.assert_allclose(qb[ok], sols[ok, b], atol=0)
    # closest to the original is the original itself, including j6 beyond +-pi (two turns allowed)
    q[:, 5] = rng.uniform(np.pi, 2 * np.pi - 0.1, size=len(q)) * rng.choice([-1.0, 1.0], size=len(q))
    qc, ok = rb.ik_closest(rb.fk(q), q)
    assert np.all(ok)
    np.testing.assert_allclose(qc, q, atol=1e-8)
    with pytest.raises(ValueError):
        rb.ik_branch(pose, 8)


def test_ik_unreachable_is_invalid() -> None:
    pose = np.eye(4)
    pose[:3, 3] = [2.0, 0.0, 0.5]  # far beyond the 0.72 m reach
    sols, valid = rb.ik(pose)
    assert not valid.any()
    assert np.isnan(sols).any(axis=-1).all()
    q, ok = rb.ik_closest(pose, rb.HOME_Q)
    assert not ok
    np.testing.assert_array_equal(q, rb.HOME_Q)


def test_ik_numeric_converges_from_perturbed_seed() -> None:
    rng = np.random.default_rng(7)
    q = rng.uniform(0.8 * rb.JOINT_LOWER, 0.8 * rb.JOINT_UPPER, size=(50, 6))
    q = q[np.abs(np.sin(q[:, 4])) > 0.2]  # keep away from the wrist singularity
    q = q[np.abs(np.sin(q[:, 2])) > 0.2]  # and from the elbow singularity
    pose = rb.fk(q)
    seed = q + rng.normal(scale=0.1, size=q.shape)
    qn, ok = rb.ik_numeric(pose, seed)
    assert ok.mean() > 0.95
    assert np.abs(rb.fk(qn[ok]) - pose[ok]).max() < 1e-8
    assert np.abs(qn[ok] - q[ok]).max() < 1e-6  # converged to the nearby solution, not another branch


# ------------------------------------------------------------------------------------ manipulability


def test_manipulability_definitions() -> None:
    rng = np.random.default_rng(8)
    q = _random_q(rng, 100)
    j = rb.jacobian(q)
    m = rb.manipulability(q)
    np.testing.assert_allclose(m, np.sqrt(np.linalg.det(j @ np.swapaxes(j, -1, -2))), rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(m, np.prod(np.linalg.svd(j, compute_uv=False), axis=-1), rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(rb.manipulability_paper(q), m**2, rtol=1e-12)
    assert np.all(m <= rb.C_MAX * (1 + 1e-9))


def test_manipulability_zero_at_singularities() -> None:
    rng = np.random.default_rng(9)
    q = rng.uniform(0.5 * rb.JOINT_LOWER, 0.5 * rb.JOINT_UPPER, size=(20, 6))
    wrist = q.copy()
    wrist[:, 4] = 0.0  # axes 4 and 6 aligned
    elbow = q.copy()
    elbow[:, 2] = 0.0  # arm stretched (the +90 deg offset makes theta3 = 0 the straight arm)
    assert rb.manipulability(wrist).max() < 1e-9
    assert rb.manipulability(elbow).max() < 1e-9
    assert rb.manipulability(np.zeros(6)) < 1e-9
    # shoulder singularity: wrist centre on axis 1 (theta3 = -90 deg, theta2 = atan(d4/a2))
    shoulder = np.array([0.3, np.arctan2(rb.MDH_D[3], rb.MDH_A[2]), -np.pi / 2, 0.4, 0.7, 0.1])
    assert abs(rb.fk_frames(shoulder)[4, 0, 3]) < 1e-12 and abs(rb.fk_frames(shoulder)[4, 1, 3]) < 1e-12
    assert rb.manipulability(shoulder) < 1e-9
    assert rb.manipulability(rb.HOME_Q) > 0.2 * rb.C_MAX


def test_c_max_constant_matches_optimisation() -> None:
    value = rb.compute_c_max()
    assert value == pytest.approx(rb.C_MAX, rel=1e-3)
    rng = np.random.default_rng(10)
    assert rb.manipulability(_random_q(rng, 20000)).max() <= rb.C_MAX * (1 + 1e-9)


def test_home_pose_points_tool_to_the_leg() -> None:
    tcp = rb.fk(rb.HOME_Q)
    assert tcp[0, 2] > 0.95  # tool axis along +x0
    assert rb.within_limits(rb.HOME_Q)
    assert rb.branch_of(rb.HOME_Q) == 7


def test_mdh_table_is_the_papers_table_1() -> None:
    deg = np.pi / 180
    np.testing.assert_allclose(rb.MDH_ALPHA, np.array([0, 90, 0, 90, -90, 90]) * deg, atol=0)
    np.testing.assert_allclose(rb.MDH_A, [0, 0, 0.256, 0, 0, 0], atol=0)
    np.testing.assert_allclose(rb.MDH_D, [0.2405, 0, 0, 0.210, 0, 0.1725], atol=0)
    np.testing.assert_allclose(rb.MDH_OFFSET, np.array([0, 90, 90, 0, 0, 0]) * deg, atol=0)
    assert rb.TOOL_LENGTH == 0.08


def test_fk_hand_computed_pose() -> None:
    """theta2 = -90 deg lays the straight arm horizontally along +x0; theta1 = 90 deg turns it to +y0."""
    reach = rb.MDH_A[2] + rb.MDH_D[3] + rb.MDH_D[5] + rb.TOOL_LENGTH
    tcp = rb.fk(np.array([0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(tcp[:3, 3], [reach, 0.0, rb.MDH_D[0]], atol=1e-15)
    np.testing.assert_allclose(tcp[:3, 2], [1.0, 0.0, 0.0], atol=1e-15)
    tcp = rb.fk(np.array([np.pi / 2, -np.pi / 2, 0.0, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(tcp[:3, 3], [0.0, reach, rb.MDH_D[0]], atol=1e-15)
    # elbow at -90 deg (theta3 = -pi/2) points the forearm straight down from the horizontal upper arm
    tcp = rb.fk(np.array([0.0, -np.pi / 2, -np.pi / 2, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(tcp[:3, 3], [rb.MDH_A[2], 0.0, rb.MDH_D[0] - (reach - rb.MDH_A[2])], atol=1e-15)
