"""The comparator's SHUNT gain tuned per instance (experiments/tune.py): held-out joints and
trajectories complete with the tuned setting. Alone in its file, so the test runs on one worker
while the rest of the suite runs on the other (make test: pytest -n auto --dist loadfile)."""

from spikearm import loop
from spikearm.experiments.tune import FINE_VALUES, tune_comparator_shunt
from spikearm.robot.joints import JOINTS

RANGE = (-60.0, 60.0)
SCAN = FINE_VALUES[::2]
"""Every other fine value of the CLI's scan (seed 1's window is 14 values wide, docs/model.md):
half the runs keep the suite short."""
HELD_OUT = (("J2", (3, 0, 2, 1)), ("J3", (1, 3, 0, 2)), ("J4", (0, 2, 1, 3)), ("J2", (2, 0, 3)),
            ("J3", (0, 3, 1, 2)), ("J4", (0, 1, 2, 3)))
"""Other joints and trajectories than the tuning ones (J1: up, down, 0-3-1-2)."""


def task(name, points):
    return loop.JointTask(JOINTS[name], points, range_deg=RANGE)


def stops_allowed(points):
    """At the end and where the direction changes."""
    steps = [b - a for a, b in zip(points, points[1:])]
    return 1 + sum((x > 0) != (y > 0) for x, y in zip(steps, steps[1:]))


def test_a_tuned_instance_completes_other_joints_and_trajectories():
    """CV 0.2, seeds 1-8 (the loop tests' instances): tuned on J1 alone, every instance gets a
    setting; with it the held-out runs complete as the paper claims — every point in order, none
    early, stops only at direction changes and the end, within one fine cell of the last point,
    no limit touched — where the authors' setting
    fails about a third (measured 31 of 48 complete; docs/model.md)."""
    tuned_done = untuned_done = 0
    for seed in range(1, 9):
        (result,) = tune_comparator_shunt([task("J1", (0, 1, 2, 3))], seed, 0.2, SCAN)
        assert result.chosen is not None, result.to_dict()
        assert all(result.completed[result.fine_values.index(result.chosen[1])])
        for name, points in HELD_OUT:
            t = task(name, points)
            m = loop.run([result.tuned(t)], "snn", seed=seed, mismatch_cv=0.2).metrics[0]
            assert m.limit_violations == 0 and m.reached == list(points[:len(m.reached)]), (seed, m)
            if m.completed:
                assert m.premature_advances == 0 and m.final_error_deg < t.fine_width_deg, (seed, m)
                assert m.stops <= stops_allowed(points) and m.stops_beyond_turns == 0, (seed, m)
            tuned_done += m.completed
            untuned_done += loop.run([t], "snn", seed=seed, mismatch_cv=0.2).metrics[0].completed
    runs = 8 * len(HELD_OUT)
    print(f"\nheld-out runs that complete, CV 0.2, seeds 1-8: tuned {tuned_done}/{runs}, "
          f"authors' setting {untuned_done}/{runs}")
    assert tuned_done >= runs - 2 and tuned_done > untuned_done + 8
