"""The ED-Scorbot joint model under its SPID: where a step settles, how fast, limits, kinematics."""

import numpy as np
import pytest

from spikearm.robot import joints as J
from spikearm.robot import kinematics
from spikearm.robot import model as M

DT_S = 1e-4


def step_response(joint, target_deg, duration_s=1.5, start_deg=0.0):
    p = M.parameters([joint])
    s = M.initial_state(1, start_deg)
    n = int(duration_s / DT_S)
    refs = np.full((n, 1), np.round(target_deg * joint.dsr_per_deg))
    theta, volt, dsr = (np.zeros((n, 1)) for _ in range(3))
    M.advance(p, s, refs, n, DT_S, theta, volt, dsr)
    return np.rad2deg(theta[:, 0]), volt[:, 0], M.encoder_count(p, s, 0)


@pytest.mark.parametrize("name", ["J1", "J2", "J3", "J4"])
def test_step_settles_at_the_measured_steady_state_count(name):
    joint = J.JOINTS[name]
    dsr = np.round(10.0 * joint.dsr_per_deg)
    angle, _, count = step_response(joint, 10.0, 2.0)
    expected = J.ENCODER_CENTRE + dsr * joint.counts_per_dsr
    # within 0.5° of encoder counts of the measured counts-per-DSR steady state
    assert abs(count - expected) < 0.5 * joint.counts_per_deg
    assert abs(angle[-1] - dsr * joint.counts_per_dsr / joint.counts_per_deg) < 0.5


@pytest.mark.parametrize("name", ["J1", "J2", "J3", "J4"])
def test_peak_speed_is_realistic(name):
    joint = J.JOINTS[name]
    angle, _, _ = step_response(joint, 30.0, 1.0)
    speed = np.abs(np.gradient(angle, DT_S))
    # tens of degrees per second, within 25 % of the lab's measured peak speed
    assert 0.75 * joint.peak_speed_deg_s < speed.max() < 1.25 * joint.peak_speed_deg_s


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
