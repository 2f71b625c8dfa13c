"""The arm's links as the ED-Scorbot's URDF gives them, for the loads one joint's pose puts on
another: the gravity torque on J2, J3 and J4 and the inertia about J1, at any pose of J1–J4.

Source: `Accuracy-Precision_Tests/urdf/ED_Scorbot.urdf` of RTC-research-group/ED-Scorbot (the
"real robot" model the lab's accuracy tests take joint angles to, `count2deg` and `FK_fcn`: the
joint variables are the joint model's angles). Its links' masses and centres of mass, its joint
origins with the zero offsets measured on the real arm (shoulder −22°, elbow +12°, J1 23.6°) and
its joint axes (shoulder +y, elbow and pitch −y). The body's own inertia about J1 does not change
with the pose. Units: kg, m, kg·m², rad; torques are at the joint side (N·m).
"""

import numpy as np

from .._jit import jit
from .joints import JOINTS

ARM_JOINTS = ("J1", "J2", "J3", "J4")
"""The joints whose angles make the arm's pose (the others turn the gripper in place)."""
G_M_S2 = 9.81

SHOULDER_XZ_M = (0.05, 0.1885)
"""The shoulder axis in the body's frame (radial from J1's axis, up), m."""
SHOULDER_OFFSET_RAD = -0.383972
"""The shoulder origin's pitch about +y (the arm's zero on the real robot)."""
ELBOW_OFFSET_RAD = 0.20944
"""The elbow origin's pitch about +y."""
JOINT_AXIS_SIGN = np.array([1.0, -1.0, -1.0])
"""J2 (shoulder), J3 (elbow), J4 (pitch): each axis along +y or −y."""
JOINT_ORIGIN_X_M = np.array([0.0, JOINTS["J2"].dh_a_m, JOINTS["J3"].dh_a_m])
"""Each of J2–J4 along the x axis of the link before it (0 for J2: the shoulder): the links'
lengths, the URDF's as the DH table's (0.30 m, 0.25 m)."""
JOINT_ORIGIN_Y_M = np.array([-0.096, 0.021, 0.058])
"""... and across the arm's plane (for the inertia about J1)."""

# One row a link: its joint (0 = J2's upper arm, 1 = J3's forearm, 2 = J4's flange and gripper),
# mass (kg), centre of mass in its joint's frame (x along the link, y across, z), inertia about
# its centre of mass (ixx, izz, ixz; kg·m²). The gripper base and its fingers are rigid with the
# flange (the roll axis is the flange's x axis): their centres are given in the flange's frame.
LINK_JOINT = np.array([0, 1, 2, 2, 2, 2])
LINK_MASS_KG = np.array([5.4535, 2.194, 0.24441, 1.59125921, 0.1, 0.1])
LINK_COM_M = np.array([
    [0.040893, -0.046847, -6.337e-05],  # upper arm
    [0.073997, 0.038242, 0.0],  # forearm
    [0.0069957, -0.02, 0.0],  # flange
    [0.054 + 0.0593649, -0.024, 0.0],  # gripper base (roll origin + its centre)
    [0.054 + 0.118 + 0.021935, -0.024 + 0.0026 + 0.017436, 0.010 + 0.0038599],  # left finger
    [0.054 + 0.118 + 0.021935, -0.024 - 0.0026 - 0.014436, -0.010 - 0.0061401],  # right finger
])
LINK_INERTIA_KG_M2 = np.array([
    [0.010363, 0.18016, 3.9183e-05],
    [0.0025816, 0.02443, 1.195e-11],
    [0.00014819, 0.00021086, 0.0],
    [0.00147991, 0.00291367, 0.0],
    [1.4677e-05, 2.4607e-05, 3.6153e-06],
    [1.4677e-05, 2.4607e-05, 3.6153e-06],
])
BODY_INERTIA_J1_KG_M2 = 0.10965 + 9.7868 * (0.072272 ** 2 + 0.0016694 ** 2)
"""The body (turned by J1, not by the others) about J1's axis."""


@jit
def _frames(pose_rad):
    """Joints J2–J4's origins (radial from J1's axis, up, across; m) and their links' pitch about +y
    (rad) at `pose_rad` (J1–J4, rad): three tuples (x, z, y, pitch)."""
    x, z, y = SHOULDER_XZ_M[0], SHOULDER_XZ_M[1], JOINT_ORIGIN_Y_M[0]
    phi = SHOULDER_OFFSET_RAD + JOINT_AXIS_SIGN[0] * pose_rad[1]
    shoulder = (x, z, y, phi)
    x, z = x + JOINT_ORIGIN_X_M[1] * np.cos(phi), z - JOINT_ORIGIN_X_M[1] * np.sin(phi)
    y += JOINT_ORIGIN_Y_M[1]
    phi += ELBOW_OFFSET_RAD + JOINT_AXIS_SIGN[1] * pose_rad[2]
    elbow = (x, z, y, phi)
    x, z = x + JOINT_ORIGIN_X_M[2] * np.cos(phi), z - JOINT_ORIGIN_X_M[2] * np.sin(phi)
    y += JOINT_ORIGIN_Y_M[2]
    phi += JOINT_AXIS_SIGN[2] * pose_rad[3]
    return shoulder, elbow, (x, z, y, phi)


@jit
def _link_xy(frames, i):
    """Link i's centre of mass at its frame: radial distance from J1's axis and across the plane (m),
    and its frame's pitch (rad)."""
    x, _, y, phi = frames[LINK_JOINT[i]]
    return x + LINK_COM_M[i, 0] * np.cos(phi) + LINK_COM_M[i, 2] * np.sin(phi), y + LINK_COM_M[i, 1], phi


@jit
def gravity_load_Nm(pose_rad, k):
    """The gravity torque joint J(k + 2) (k = 0, 1, 2: J2–J4) holds at `pose_rad` (J1–J4, rad):
    the torque against its positive direction, N·m at the joint side."""
    frames = _frames(pose_rad)
    x_k = frames[k][0]
    moment = 0.0
    for i in range(LINK_MASS_KG.shape[0]):
        if LINK_JOINT[i] >= k:
            moment += LINK_MASS_KG[i] * (_link_xy(frames, i)[0] - x_k)
    return -JOINT_AXIS_SIGN[k] * G_M_S2 * moment


@jit
def inertia_about_j1_kg_m2(pose_rad):
    """The body and the arm about J1's axis at `pose_rad` (J1–J4, rad), kg·m²."""
    frames = _frames(pose_rad)
    total = BODY_INERTIA_J1_KG_M2
    for i in range(LINK_MASS_KG.shape[0]):
        x, y, phi = _link_xy(frames, i)
        c, s = np.cos(phi), np.sin(phi)
        ixx, izz, ixz = LINK_INERTIA_KG_M2[i, 0], LINK_INERTIA_KG_M2[i, 1], LINK_INERTIA_KG_M2[i, 2]
        total += LINK_MASS_KG[i] * (x * x + y * y) + ixx * s * s + izz * c * c - 2.0 * ixz * s * c
    return total


def arm_slot(joint) -> int:
    """Which of ARM_JOINTS `joint` (a Joint) is, −1 for one that turns the gripper in place."""
    return ARM_JOINTS.index(joint.name) if joint.name in ARM_JOINTS else -1


HOME = np.zeros(4)
GRAVITY_AT_HOME_NM = np.array([gravity_load_Nm(HOME, k) for k in range(3)])
INERTIA_AT_HOME_KG_M2 = inertia_about_j1_kg_m2(HOME)
