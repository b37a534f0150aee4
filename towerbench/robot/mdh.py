"""Modified Denavit-Hartenberg (Craig) parameters and joint limits of the tower-climbing robot's 6-DOF arm.

Source: *Actuators* 2026, 15, 285, Table 1. Row ``i`` (``i = 1..6``) holds ``alpha_{i-1}, a_{i-1}, d_i`` and
the joint-angle offset, and the link transform is::

    T_{i-1,i} = RotX(alpha_{i-1}) @ TransX(a_{i-1}) @ RotZ(theta_i + offset_i) @ TransZ(d_i)

=====  ===========  =========  ========  ===============
  i    alpha_{i-1}  a_{i-1}    d_i       theta_i
=====  ===========  =========  ========  ===============
  1     0            0         0.2405 m   theta1
  2     90 deg       0         0          theta2 + 90 deg
  3     0            0.256 m   0          theta3 + 90 deg
  4     90 deg       0         0.210 m    theta4
  5    -90 deg       0         0          theta5
  6     90 deg       0         0.1725 m   theta6
=====  ===========  =========  ========  ===============

Axes 4, 5 and 6 intersect in one point (spherical wrist, the origin of frames 4 and 5) and axis 1 passes
through the shoulder (no shoulder offset), so the arm has a closed-form inverse with 8 branches.

Note:
    The forward kinematics printed in the paper's Appendix A (a 37.5 mm term, no 210 mm term) does not
    follow from Table 1. Table 1 is the reference here; everything in towerbench is derived from it.

At ``q = 0`` the arm is fully stretched straight up along ``z0`` (the elbow singularity ``theta3 = 0``)
with ``theta5 = 0`` (wrist singularity: axes 4 and 6 aligned). ``HOME_Q`` is a comfortable, non-singular
pose with the tool pointing along ``+x0`` (towards the tower leg).

A straight tool (e.g. a socket wrench) of length ``TOOL_LENGTH`` is mounted along ``+z6`` at the flange;
its tip (the TCP) is the end-effector point used for planning. All values are SI (metres, radians).
"""

from __future__ import annotations

import numpy as np

_DEG = np.pi / 180.0

#: ``alpha_{i-1}`` (rad), i = 1..6.
MDH_ALPHA = np.array([0.0, 90.0, 0.0, 90.0, -90.0, 90.0]) * _DEG
#: ``a_{i-1}`` (m).
MDH_A = np.array([0.0, 0.0, 0.256, 0.0, 0.0, 0.0])
#: ``d_i`` (m).
MDH_D = np.array([0.2405, 0.0, 0.0, 0.210, 0.0, 0.1725])
#: Constant joint-angle offsets (rad): the MDH angle is ``q_i + MDH_OFFSET[i]``.
MDH_OFFSET = np.array([0.0, 90.0, 90.0, 0.0, 0.0, 0.0]) * _DEG

#: Upper-arm length ``a2`` and forearm length ``d4`` (m), used by the analytic IK.
UPPER_ARM = float(MDH_A[2])
FOREARM = float(MDH_D[3])
#: Height of the shoulder (axes 1/2 intersection) above base_link (m).
SHOULDER_HEIGHT = float(MDH_D[0])
#: Wrist centre to flange distance along ``z6`` (m).
WRIST_TO_FLANGE = float(MDH_D[5])

#: Length of the straight tool along ``+z6`` (m); its tip is the TCP.
TOOL_LENGTH = 0.08

#: Revolute joint names, in planning order.
JOINT_NAMES: tuple[str, ...] = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")

#: Joint position limits (rad). j1 +-170, j2 +-120, j3 +-150, j4 +-180, j5 +-125, j6 +-360 deg, close to
#: small 5-6 kg payload industrial arms; j6 spans two turns so the socket can be rotated freely.
JOINT_LOWER = np.array([-170.0, -120.0, -150.0, -180.0, -125.0, -360.0]) * _DEG
JOINT_UPPER = -JOINT_LOWER
#: Joint velocity limits (rad/s).
VELOCITY_LIMITS = np.array([2.0, 2.0, 2.4, 3.0, 3.0, 3.0])
#: Joint acceleration limits (rad/s^2).
ACCEL_LIMITS = np.array([6.0, 6.0, 8.0, 10.0, 10.0, 12.0])
#: Joint effort limits (N m), written to the URDF for PyBullet position control.
EFFORT_LIMITS = np.array([150.0, 150.0, 80.0, 30.0, 30.0, 20.0])

#: Home configuration (rad): upper arm leaning back 10 deg above horizontal over the body, forearm vertical,
#: wrist bent 90 deg so the tool points along +x0 (towards the leg) with the TCP on the z0 axis, 0.495 m
#: above base_link (0.17 m from the leg heel). Non-singular: its Yoshikawa manipulability is ~24 % of
#: ``C_MAX`` (near the best over all poses with the tool along +x and the arm kept clear of the leg).
#: IK branch 7 (wrist centre behind axis 1, theta3 < 0, theta5 < 0).
HOME_Q = np.array([0.0, 80.0, -80.0, 0.0, -90.0, 0.0]) * _DEG
