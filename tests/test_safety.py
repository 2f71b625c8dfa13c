"""Safety, for any trajectory, range, joint, chip instance and fault schedule (Hypothesis, seeded):
no reference outside the joint's DSR limits is sent, the run ends, no end stop is hit."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spikearm import loop
from spikearm.loop.faults import Faults
from spikearm.robot.joints import JOINTS

CASES = settings(max_examples=12, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def runs(draw):
    joint = JOINTS[draw(st.sampled_from(["J1", "J2", "J3", "J4"]))]
    lo_lim, hi_lim = joint.range_deg
    lo = draw(st.floats(lo_lim, hi_lim - 20.0))
    hi = draw(st.floats(lo + 20.0, hi_lim))
    points = draw(st.lists(st.integers(0, 3), min_size=1, max_size=5).filter(
        lambda p: all(a != b for a, b in zip(p, p[1:]))))
    window = st.none() | st.tuples(st.floats(0.1, 2.0), st.floats(0.0, 3.0))
    faults = Faults(loss=draw(st.floats(0.0, 0.3)), spurious_hz=draw(st.floats(0.0, 10.0)),
                    jitter_ms=draw(st.floats(0.0, 5.0)), encoder_noise_counts=draw(st.floats(0.0, 20.0)),
                    encoder_stuck_s=draw(window), feedback_gap_s=draw(window), drop_ref=draw(st.floats(0.0, 0.3)),
                    seed=draw(st.integers(0, 1000)))
    task = loop.JointTask(joint, tuple(points), range_deg=(lo, hi))
    return task, draw(st.integers(0, 3)), faults


@CASES
@given(runs())
def test_any_run_ends_inside_the_limits(case):
    task, seed, faults = case
    coupling = loop.Coupling(stall_s=2.0)
    max_s = coupling.max_s(len(task.points), task.coarse)
    r = loop.run([task], "snn", seed=seed, mismatch_cv=0.2, coupling=coupling, faults=faults, max_s=max_s)
    m = r.metrics[0]
    dsr = task.cell_centre_deg(r.command_cell[:, 0]) * task.joint.dsr_per_deg
    assert np.all((task.joint.dsr_min <= dsr) & (dsr <= task.joint.dsr_max))  # every reference sent
    assert m.limit_violations == 0  # no end stop hit, no command outside the range
    assert r.t_s[-1] <= max_s  # the run ended within its bound
    assert m.status in ("completed", "stalled", "timeout", "no feedback", "encoder stuck")
    assert m.completed or m.reason
