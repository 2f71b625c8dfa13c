"""The ED-Scorbot joint model under its SPID: where a step settles, how fast, limits, kinematics."""

import numpy as np
import pytest

from spikearm.robot import joints as J
from spikearm.robot import kinematics
from spikearm.robot import model as M

DT_S = 1e-4


def step_response(joint, target_deg, duration_s=1.5, start_deg=0.0, pose_deg=(0.0,) * 4):
    p = M.parameters([joint])
    s = M.initial_state([joint], start_deg, pose_deg)
    n = int(duration_s / DT_S)
    refs = np.full((n, 1), np.round(target_deg * joint.dsr_per_deg))
    theta, volt, dsr = (np.zeros((n, 1)) for _ in range(3))
    M.advance(p, s, refs, n, DT_S, theta, volt, dsr)
    return np.rad2deg(theta[:, 0]), volt[:, 0], M.encoder_count(p, s, 0)


@pytest.mark.parametrize("target_deg", [20.0, -20.0])
@pytest.mark.parametrize("name", ["J1", "J2", "J3", "J4"])
def test_a_commanded_angle_is_where_the_joint_settles(name, target_deg):
    """The authors' DSR per degree, sent to the joint as the lab sends it, lands the joint on the
    angle: within 1.5° after 3 s (the real arm is up to 2.8° from its target 1 s after a 10° step,
    J3 in the lab's recordings; tests/test_arm_replay.py checks the model against them)."""
    joint = J.JOINTS[name]
    angle, _, _ = step_response(joint, target_deg, 3.0)
    assert abs(angle[-1] - target_deg) < 1.5


@pytest.mark.parametrize("name", ["J2", "J3"])
def test_gravity_slows_the_lift_and_speeds_the_fall(name):
    """J2 and J3 carry the arm: the same 20° step is slower against gravity than with it, as in the
    lab's recordings (J3 over 0.25 s: up to 23 °/s lifting, 30 °/s lowering)."""
    joint = J.JOINTS[name]
    up, _, _ = step_response(joint, 20.0, 1.0)
    down, _, _ = step_response(joint, -20.0, 1.0)
    lift_first = np.sign(joint.gravity_Nm) > 0  # gravity torque along −angle: raising the angle lifts
    slow, fast = (up, -down) if lift_first else (-down, up)
    assert np.argmax(slow > 10.0) > 1.2 * np.argmax(fast > 10.0)


def test_gravity_on_j3_follows_the_forearm_not_its_own_angle():
    """The URDF's forearm (robot/arm.py): at home it leans forward and lifting it (J3 up) is the
    slower way (10° steps to 5°: 0.44 s against 0.29 s); with J2 at −40° and J3 at 60° it leans
    back past the vertical and lifting is the faster way (0.29 s against 0.47 s), where a gravity
    following J3's own angle alone would still make it the slower."""
    joint = J.JOINTS["J3"]

    def times_s(start_deg, pose_deg):
        up, _, _ = step_response(joint, start_deg + 10.0, 1.0, start_deg, pose_deg)
        down, _, _ = step_response(joint, start_deg - 10.0, 1.0, start_deg, pose_deg)
        return np.argmax(up - start_deg > 5.0) * DT_S, np.argmax(start_deg - down > 5.0) * DT_S

    home_up, home_down = times_s(0.0, (0.0, 0.0, 0.0, 0.0))
    back_up, back_down = times_s(60.0, (0.0, -40.0, 60.0, 0.0))
    assert home_up > 1.3 * home_down and back_up < 0.8 * back_down


def test_the_arm_raised_turns_faster_about_j1():
    """J1's load inertia follows the arm's reach (robot/arm.py): with J2 at −40° and J3 at 40° the
    arm is drawn in and a 20° step passes 10° sooner than at home (measured 0.398 s against 0.421 s)."""
    joint = J.JOINTS["J1"]
    home, _, _ = step_response(joint, 20.0, 1.0)
    raised, _, _ = step_response(joint, 20.0, 1.0, 0.0, (0.0, -40.0, 40.0, 0.0))
    assert np.argmax(raised > 10.0) < 0.97 * np.argmax(home > 10.0)


def test_drive_saturates_at_the_supply_and_the_end_stop_holds():
    joint = J.JOINTS["J1"]
    angle, volt, _ = step_response(joint, joint.dsr_max / joint.dsr_per_deg, 1.0, start_deg=joint.angle_max_deg - 1.0)
    assert np.max(np.abs(volt)) <= J.SUPPLY_V
    assert angle.max() <= joint.angle_max_deg


def test_unknown_joint_is_a_clear_error():
    with pytest.raises(ValueError, match="J7.*J1, J2"):
        J.joint("J7")


def test_kinematics_reach_and_shape():
    home = kinematics.link_points_m([0, 0, 0, 0])
    assert home.shape == (5, 3)
    # stretched arm: base offset a1 plus the three link lengths along x
    assert home[-1, 0] == pytest.approx(0.05 + 0.30 + 0.25 + 0.22)
    turned = kinematics.link_points_m([90, 0, 0, 0])
    assert turned[-1, 1] == pytest.approx(home[-1, 0])
    with pytest.raises(ValueError, match="DH chain has 4"):
        kinematics.link_points_m(np.zeros(5))
