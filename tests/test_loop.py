"""The closed loop: spiking interpolator ⇄ SPID ⇄ simulated ED-Scorbot joints, against the baselines."""

import json
import warnings

import numpy as np
import pytest

from spikearm import loop, trajectory_file
from spikearm.cli import main
from spikearm.loop import coupling
from spikearm.robot.joints import JOINTS, STOP_SPEED_DEG_S
from spikearm.scorbot.remote import run_remote

from lockstep_robot import LockstepRobot

RANGE = (-60.0, 60.0)


def task(name="J1", points=(0, 1, 2, 3), **kw):
    kw.setdefault("range_deg", RANGE)
    return loop.JointTask(JOINTS[name], points, **kw)


STOPS_ALLOWED = {(0, 1, 2, 3): 1, (0, 3, 1, 2): 3}
"""Where a trajectory may stop: at its end, and where its direction changes (at 3 and at 1)."""


def fine_cell_deg(t):
    return t.fine_width_deg


def outside_cell_deg(result, j=0) -> np.ndarray:
    """Per advance k of joint j, how far (deg) the measured angle at it lay outside the coarse cell of
    the trajectory's point k (< 0: inside, by that much): the order read off the joint, not off the
    list of points the host appends in order."""
    t = result.tasks[j]
    times, _ = result.advances[j]
    angle = result.angle_deg[np.clip(np.searchsorted(result.t_s, times), 0, len(result.t_s) - 1), j]
    lo = t.range_deg[0] + np.asarray(t.points[:len(times)]) * t.coarse_width_deg
    return np.maximum(lo - angle, angle - (lo + t.coarse_width_deg))


def assert_reached_in_order(result, j=0):
    """Every point of joint j reached, in order, by the joint: at its k-th advance the measured angle lies
    inside the coarse cell of point k. Nominal chip, measured on every run this file checks: snn ≥ 2.2°
    inside (J3; 30° cells), direct 7.5° (it advances within a fine cell of the centre)."""
    away = outside_cell_deg(result, j)
    assert len(away) == len(result.tasks[j].points) and np.all(away < 0), away


SPIKING_COST_S = 0.75
"""On a nominal chip the spiking interpolator completes within this of `lookahead`, its policy
computed exactly (measured: within 0.015 s on J1–J4 ascending and on J1, J4 turning; 0.51 s on
J2 and J3 turning, where the network answers a later burst in a turning point's cell)."""


@pytest.mark.parametrize("name", ["J1", "J2", "J3", "J4"])
def test_snn_follows_the_ascending_trajectory_as_its_exact_policy_does(name):
    t = task(name)
    run = loop.run([t], "snn", seed=0, mismatch_cv=0.0)
    snn, exact = run.metrics[0], loop.run([t], "lookahead").metrics[0]
    assert snn.completed and snn.premature_advances == 0, snn
    assert snn.reached == [0, 1, 2, 3]
    assert_reached_in_order(run)
    assert snn.final_error_deg < fine_cell_deg(t)
    assert snn.limit_violations == 0
    # moving on before arriving: one stop, at the end
    assert snn.stops == 1 and snn.stops_beyond_turns == 0
    assert abs(snn.completion_s - exact.completion_s) < SPIKING_COST_S


@pytest.mark.parametrize("name", ["J1", "J2", "J3", "J4"])
def test_snn_stops_only_where_the_direction_changes(name):
    t = task(name, (0, 3, 1, 2))
    snn = loop.run([t], "snn", seed=0, mismatch_cv=0.0)
    exact = loop.run([t], "lookahead").metrics[0]
    stepped = loop.run([t], "stepped").metrics[0]
    m = snn.metrics[0]
    assert m.premature_advances == 0, m
    assert m.completed and m.reached == [0, 3, 1, 2]
    assert_reached_in_order(snn)
    assert m.stops <= STOPS_ALLOWED[(0, 3, 1, 2)] and m.stops_beyond_turns == 0
    assert m.final_error_deg < fine_cell_deg(t)
    assert abs(m.completion_s - exact.completion_s) < SPIKING_COST_S
    # the commanded cell never leaves the range
    assert snn.command_cell.min() >= 0 and snn.command_cell.max() <= 3
    # ordered: it turns at the turning points; the open-loop host tool, issuing a point every 250 ms
    # whatever the joint does, misses them by a cell (measured 30° on J1-J4)
    assert m.max_overshoot_deg < fine_cell_deg(t) and stepped.max_overshoot_deg > 2 * fine_cell_deg(t)


@pytest.mark.parametrize("name", ["J1", "J3"])
def test_stop_at_turns_reverses_from_rest_at_a_fraction_of_the_jerk(name):
    """`stop_at_turns`: the joint stands still at each turning point before the next is sent, so
    it stops there (and only there) and reverses from rest. Measured on 0,3,1,2 (nominal chip):
    RMS jerk 0.20× (J1) and 0.36× (J3) of reversing at speed (J2 0.23×, J4 0.64×), 1.47× and 1.54×
    as long."""
    t = task(name, (0, 3, 1, 2))
    at_speed = loop.run([t], "snn", seed=0, mismatch_cv=0.0, coupling=loop.Coupling(stop_at_turns=False)).metrics[0]
    r = loop.run([t], "snn", seed=0, mismatch_cv=0.0)
    m = r.metrics[0]
    assert m.completed and m.reached == [0, 3, 1, 2] and m.premature_advances == 0
    assert_reached_in_order(r)
    assert m.stops == STOPS_ALLOWED[(0, 3, 1, 2)] and m.stops_beyond_turns == 0
    assert m.rms_jerk_deg_s3 < 0.6 * at_speed.rms_jerk_deg_s3
    assert m.completion_s > at_speed.completion_s
    # at each turning point's advance the joint stands (slower than 2 °/s over the 10 ms before)
    speed = np.abs(np.gradient(r.angle_deg[:, 0], r.t_s))
    for a in np.cumsum(m.segment_s)[1:3]:  # the advances at 3 and at 1
        k = np.searchsorted(r.t_s, a)
        assert speed[k - 10:k].max() < 2.0, (a, speed[k - 10:k])


def test_lookahead_commands_one_cell_ahead_and_asks_at_the_threshold():
    t = task("J1", (0, 1, 2, 3))
    r = loop.run([t], "lookahead")
    times, cells = r.advances[0]
    # once the coupling's next burst carries a new reference (≤ min_gap_s), the command follows it
    since = r.t_s - times[np.maximum(np.searchsorted(times, r.t_s, side="right") - 1, 0)]
    settled = since > loop.Coupling().min_gap_s + 2e-3
    moving = settled & (r.reference_cell[:, 0] >= 1) & (r.reference_cell[:, 0] <= 2)
    assert moving.sum() > 1000 and np.all(r.command_cell[moving, 0] == r.reference_cell[moving, 0] + 1)
    last = settled & (r.reference_cell[:, 0] == 3)
    assert last.sum() > 1000 and np.all(r.command_cell[last, 0] == 3)  # the last point: no shift
    # each point passed through requested once the joint is on a fine threshold (f* = 1 or
    # F-1-f* = 2) of its cell; the last, where it stops, anywhere in its cell (the stop relay's rule)
    at = np.searchsorted(r.t_s, times)
    fine = np.floor((r.angle_deg[at, 0] - RANGE[0]) / t.fine_width_deg) - np.asarray(cells) * t.fine
    assert list(cells) == [0, 1, 2, 3] and set(fine[1:-1].astype(int)) <= {1, 2}, fine
    assert 0 <= fine[-1] < t.fine, fine


def test_direct_does_not_stop_on_its_way():
    run = loop.run([task()], "direct")
    direct = run.metrics[0]
    assert direct.completed and direct.reached == [0, 1, 2, 3]
    assert_reached_in_order(run)
    assert direct.stops == 1  # only at the end: within a fine cell of a point is enough to move on


def test_a_stop_between_points_is_a_stop_beyond_turns():
    t = task("J1", (0, 3))
    t_s = np.arange(0, 4.0, 1e-3)
    lo, mid, hi = t.cell_centre_deg(0), -10.0, t.cell_centre_deg(3)
    angle = np.interp(t_s, [0.0, 1.0, 1.6, 2.6, 4.0], [lo, mid, mid, hi, hi])
    m = loop.metrics.measure(t, "direct", t_s, angle, np.zeros_like(t_s), (np.array([0.0, 2.6]), np.array([0, 3])),
                             loop.Status.COMPLETED, 0, loop.Coupling())
    assert m.stops == 2 and m.stops_beyond_turns == 1


def test_a_loop_that_stops_advancing_ends_cleanly_inside_the_range():
    # a stall time shorter than the joint takes to cross a 30° coarse cell: no progress in time
    t = task("J1", (0, 3), start_deg=-50.0)
    result = loop.run([t], "snn", seed=0, mismatch_cv=0.0, coupling=loop.Coupling(stall_s=0.3))
    m = result.metrics[0]
    assert not m.completed and m.status == "stalled" and m.reached == [0]
    said, after = m.reason.split(" s after its last advance")
    assert said.startswith("no signal and no progress for 0.3 s: held at its last reference, waiting for point 1 "
                           "(cell 3) ") and not after, m.reason
    assert float(said.rsplit(" ", 1)[1]) >= 0.3 - 2e-3  # the traces bear the stall out (measured 0.30 s)
    assert m.limit_violations == 0
    assert result.t_s[-1] < 3.0  # ended, did not run on


@pytest.mark.parametrize("controller", loop.CONTROLLERS)
def test_a_run_cut_short_by_its_time_says_it_timed_out(controller):
    """0.5 s for a 4-point run: still on its way to point 1 (stepped: issued at 0.25 s) when the time is up."""
    m = loop.run([task()], controller, seed=0, mismatch_cv=0.0, max_s=0.5).metrics[0]
    assert m.status == "timeout" and not m.completed and m.completion_s is None
    assert m.reason == "timed out: still running when the run stopped, waiting for point 1 (cell 1)", m.reason


def test_a_stall_its_traces_do_not_bear_out_has_no_reason():
    """`reason` says what the traces show: a stall 5 s without an advance is explained, one 1 s
    after the last advance (the stall rule firing early) is not, and a completed run has nothing to
    explain; the robustness campaign counts stopped runs without a reason."""
    t = task("J1", (0, 3))
    t_s = np.arange(0, 8.0, 1e-3)
    angle = np.full_like(t_s, t.cell_centre_deg(0))

    def reason(last_advance_s, status=loop.Status.STALLED):
        return loop.metrics.measure(t, "snn", t_s, angle, np.zeros_like(t_s), (np.array([last_advance_s]),
                                    np.array([0])), status, 0, loop.Coupling()).reason

    assert reason(0.5).startswith("no signal and no progress for 5 s: held at its last reference, waiting for "
                                  "point 1 (cell 3) 5.50 s after its last advance")
    assert reason(5.0) is None  # 8 s − 2 s settling − 5.0 s: 1 s without an advance, not 5
    assert reason(0.5, loop.Status.COMPLETED).startswith("did not settle on the last point")  # point 1 never reached
    done = loop.metrics.measure(t, "direct", t_s, np.where(t_s < 3, angle, t.cell_centre_deg(3)), np.zeros_like(t_s),
                                (np.array([0.0, 3.0]), np.array([0, 3])), loop.Status.COMPLETED, 0, loop.Coupling())
    assert done.completed and done.reason is None


def test_a_memory_run_completes_only_with_its_points_started_in_order():
    """0,2,1,2 from a memory whose point populations 1 and 3 are swapped (both cell 2): the host
    counts every signal, the joint visits 0, 2, 1, 2 and settles — but the memory's points started
    0, 3, 2, 1, so the run is not completed, and its reason says so. The true memory completes."""
    from dataclasses import replace

    from spikearm.loop.task import learn_memory

    t = task("J1", (0, 2, 1, 2))
    mem = learn_memory(t)
    perm = np.array([0, 3, 2, 1])

    def moved(n):
        return perm[n // mem.neurons] * mem.neurons + n % mem.neurons

    swapped = replace(mem, synapses={role: np.stack([moved(p[:, 0]), p[:, 1] if role == "relay" else moved(p[:, 1])], 1)
                                     for role, p in mem.synapses.items()})
    runs = {name: loop.run([t], "snn", 0, 0.0, memories=[m]) for name, m in (("true", mem), ("swapped", swapped))}
    for name, r in runs.items():
        m = r.metrics[0]
        assert m.status == "completed" and m.reached == [0, 2, 1, 2] and m.premature_advances == 0, (name, m)
        assert_reached_in_order(r)
        assert m.final_error_deg < fine_cell_deg(t)
    assert runs["true"].settings.memories[0]["points_started"] == [0, 1, 2, 3] and runs["true"].metrics[0].completed
    m = runs["swapped"].metrics[0]
    assert runs["swapped"].settings.memories[0]["points_started"] == [0, 3, 2, 1] and not m.completed
    assert m.reason == "the memory's points started in the order [0, 3, 2, 1], not one after the other", m.reason


def test_a_move_longer_than_the_stall_time_completes_while_it_makes_progress():
    # 15° cells crossed in ~0.6 s each, a 105° move of ~4 s: only progress keeps it going
    t = task("J1", (0, 7), coarse=8, start_deg=-52.5)
    coupling = loop.Coupling(stall_s=1.5)
    result = loop.run([t], "snn", seed=0, mismatch_cv=0.0, coupling=coupling)
    m = result.metrics[0]
    assert m.status == "completed" and m.reached == [0, 7] and m.limit_violations == 0
    assert_reached_in_order(result)
    assert m.segment_s[1] > 2 * coupling.stall_s
    assert result.t_s[-1] <= coupling.max_s(2, 8)


def test_a_joint_that_overshoots_a_turn_and_creeps_back_is_making_progress():
    """The README's ideal-chip example (J1 0-9-4, C = 24 × F = 4, ±90°, CV 0): the joint passes
    turning point 9 at speed (its signal waits for it to stand), overshoots into cell 10, stands
    there in its friction, and creeps back into cell 9, where it stands still only more than the
    stall time after it first got there. Coming back counts as progress: it reverses from rest in
    cell 9 and completes (it stalled while only a first approach counted)."""
    t = task("J1", (0, 9, 4), coarse=24, range_deg=(-90.0, 90.0))
    result = loop.run([t], "snn", seed=0, mismatch_cv=0.0, coupling=loop.Coupling(settle_s=8.0), ideal_chip=True)
    m, a = result.metrics[0], result.angle_deg[:, 0]
    cell = np.floor((a + 90.0) / 7.5)
    first_in_9 = np.argmax(cell == 9)
    overshoot = np.argmax(cell == 10)
    back_in_9 = overshoot + np.argmax(cell[overshoot:] == 9)
    assert first_in_9 < overshoot < back_in_9 and cell.max() == 10
    assert m.completed and m.reached == [0, 9, 4], m.reason
    turned_s = result.advances[0][0][1]  # when point 9 was taken
    assert turned_s > result.t_s[back_in_9] and turned_s - result.t_s[first_in_9] > loop.Coupling().stall_s


def test_four_joints_at_once_each_on_its_own_network():
    tasks = [task(n, pts) for n, pts in
             (("J1", (0, 1, 2, 3)), ("J2", (0, 1, 2, 3)), ("J3", (0, 3, 1, 2)), ("J4", (0, 3, 1, 2)))]
    result = loop.run(tasks, "snn", seed=0, mismatch_cv=0.0)
    # four bidirectional interpolators (one outer ring; input relays: 4 + 2 + stop)
    assert result.chip.n_neurons == 4 * 38
    for j, (t, m) in enumerate(zip(tasks, result.metrics)):
        assert m.completed and m.premature_advances == 0, m
        assert m.reached == list(t.points)
        assert_reached_in_order(result, j)
        assert m.final_error_deg < fine_cell_deg(t)


def test_stepped_baseline_issues_a_point_every_250_ms():
    result = loop.run([task()], "stepped")
    times, cells = result.advances[0]
    assert list(cells) == [0, 1, 2, 3]
    assert np.allclose(np.diff(times), 0.25, atol=1e-3)


@pytest.mark.parametrize("make,words", [
    (lambda: task(points=()), ["empty"]),
    (lambda: task(points=(0, 4)), ["point 4", "0..3"]),
    (lambda: task(points=(1, 1)), ["repeats a point"]),
    (lambda: task(range_deg=(-170.0, 0.0)), ["range [-170, 0]", "limits"]),
    (lambda: task(offset=-1), ["offset -1", "≥ 0"]),
    (lambda: task(coarse=4, offset=3), ["offset 3", "≤ 2"]),
    (lambda: loop.Coupling(burst_interval_s=1e-3, min_gap_s=0.005), ["does not fit", "min_gap_s"]),
    (lambda: loop.run([task()], "pid"), ["unknown controller 'pid'", "snn, lookahead, direct, stepped"]),
    (lambda: loop.run([task(), task()], "direct"), ["joint listed twice"]),
])
def test_bad_runs_are_refused_before_anything_runs(make, words):
    with pytest.raises(ValueError) as err:
        make()
    for w in words:
        assert w in str(err.value)


def test_trajectory_file_snaps_degrees_with_a_warning(tmp_path):
    f = tmp_path / "arm.toml"
    f.write_text('[defaults]\ncoarse = 4\n\n[[joint]]\nname = "J1"\nrange_deg = [-60, 60]\npoints = [0, 2]\n\n'
                 '[[joint]]\nname = "J2"\nrange_deg = [-40, 40]\npoints_deg = [-30.0, 12.0]\n')
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        tasks = trajectory_file.load(f)
    assert [t.points for t in tasks] == [(0, 2), (0, 2)]
    assert any("12° snapped to cell 2 (centre 10°)" in str(w.message) for w in caught)
    f.write_text('[[joint]]\nname = "J1"\npoints = [0, 2]\nspeed = 3\n')
    with pytest.raises(ValueError, match="unknown keys \\['speed'\\]"):
        trajectory_file.load(f)
    f.write_text('[[joint]]\nname = "J1"\npoints_deg = [170.0]\n')
    with pytest.raises(ValueError, match="170° is outside the range"):
        trajectory_file.load(f)


def test_cli_run_writes_the_documented_json(tmp_path, capsys):
    out = tmp_path / "run.json"
    main(["run", "--joint", "J1", "--trajectory", "0,1,2,3", "--range", "-60,60", "--controller", "direct",
          "--json", str(out)])
    data = json.loads(out.read_text())
    assert data["controller"] == "direct" and data["settings"]["seed"] == 0
    (data,) = data["joints"]
    for key in ("joint", "trajectory", "controller", "completed", "reached", "completion_s", "stops",
                "final_error_deg", "max_overshoot_deg", "rms_jerk_deg_s3", "limit_violations"):
        assert key in data
    assert data["reached"] == [0, 1, 2, 3] and data["completed"]


def test_sixteen_positions_on_the_chip_as_deployed_and_a_long_last_move_settles_given_time(tmp_path):
    """The issue's acceptance run (C 16, F 8, no ideal chip): every point reached in order. Its last
    move (135° at full drive) winds J1's saturating SPID integrator up and stiction holds the joint
    ≈ 5° past the centre while it unwinds: not settled 2 s after the point, settled within a fine
    cell given 8 s (`--settle-s 8`)."""
    args = ["run", "--joint", "J1", "--trajectory", "0,5,12,3,15", "--coarse", "16", "--fine", "8", "--offset", "2",
            "--range", "-90,90", "--mismatch", "0"]
    runs = {}
    for settle in ("2", "8"):
        main(args + ["--settle-s", settle, "--json", str(tmp_path / f"{settle}.json")])
        (runs[settle],) = json.loads((tmp_path / f"{settle}.json").read_text())["joints"]
    fine_width_deg = 180 / 16 / 8
    for run in runs.values():
        assert run["reached"] == [0, 5, 12, 3, 15] and run["status"] == "completed" and run["premature_advances"] == 0
        assert run["limit_violations"] == 0
    assert not runs["2"]["completed"] and runs["2"]["final_error_deg"] > 2 * fine_width_deg
    assert "--settle-s" in runs["2"]["reason"]
    assert runs["8"]["completed"] and runs["8"]["final_error_deg"] < fine_width_deg


def test_cli_bad_settle_time_is_one_line(capsys):
    with pytest.raises(SystemExit) as code:
        main(["run", "--trajectory", "0,1", "--settle-s", "-1"])
    assert code.value.code == 2 and "'--settle-s': -1.0 is not in the range x>0" in capsys.readouterr().err


def test_cli_bad_trajectory_is_one_line(capsys):
    with pytest.raises(SystemExit) as code:
        main(["run", "--trajectory", "0,x"])
    assert code.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "comma-separated coarse cell indices" in err


MISMATCH_SEEDS = range(1, 33)
UNSETTLED = "; did not settle on the last point within 2 s (give it longer: --settle-s)"
COMPLETED_OF_32 = {  # (joint, trajectory): (floor, measured on seeds 1–32, measured on seeds 1–200)
    ("J1", (0, 1, 2, 3)): (12, 17, 117), ("J1", (0, 3, 1, 2)): (10, 16, 103),
    ("J2", (0, 1, 2, 3)): (9, 16, 98), ("J2", (0, 3, 1, 2)): (8, 13, 88),
    ("J3", (0, 1, 2, 3)): (9, 15, 99), ("J3", (0, 3, 1, 2)): (10, 16, 101),
    ("J4", (0, 1, 2, 3)): (25, 31, 184), ("J4", (0, 3, 1, 2)): (10, 15, 102),
}
"""CV 0.2, the authors' SHUNT gain: how many of the 32 chip instances MISMATCH_SEEDS complete. The
floor is the 1st percentile of 32 instances drawn at the rate measured on 200 (seeds 1–200: 44 % to
59 %, J4 ascending 92 %): 5 to 7 runs (≈ 2 standard deviations) below the count measured on these
32, and 3 to 5 below the fewest of the six blocks of 32 among the 200."""


@pytest.mark.parametrize("points", list(STOPS_ALLOWED), ids=["ascending", "turning"])
@pytest.mark.parametrize("name", ["J1", "J2", "J3", "J4"])
def test_under_device_mismatch_each_run_completes_as_claimed_or_says_why_not(name, points):
    """CV 0.2, 32 chip instances: a run that completes does what the paper claims (every point in
    order, read off the joint; stopping only at turns and the end; within one fine cell of the last
    point). A run whose AND units miss (see the experiments' mismatch test) is not counted as
    completed and says why: which points were requested before the joint was there (every failure
    on seeds 1–200: 708 of 1600 runs, 1 to 3 points each), or that it stalled and held. "There" is
    the point's coarse cell ± a fine cell (loop.metrics): of the 892 runs that completed, 846 were
    inside the cell at every advance, the rest at most 7.46° outside. No run touches a limit.
    Tuning each instance (tests/test_tune.py) completes every held-out run on the seeds it checks."""
    t = task(name, points)
    floor, measured, _ = COMPLETED_OF_32[name, points]
    outcomes = []
    for seed in MISMATCH_SEEDS:
        r = loop.run([t], "snn", seed=seed, mismatch_cv=0.2)
        m = r.metrics[0]
        away = outside_cell_deg(r) > fine_cell_deg(t)  # requested before the joint was there
        assert m.limit_violations == 0, (seed, m)
        assert m.premature_advances == away.sum(), (seed, m, outside_cell_deg(r))
        if m.completed:
            assert m.reason is None and m.status == "completed" and len(m.reached) == len(points), (seed, m)
            assert m.final_error_deg < fine_cell_deg(t), (seed, m)  # measured ≤ 4.95° of 7.5°
            assert m.stops <= STOPS_ALLOWED[points] and m.stops_beyond_turns == 0, (seed, m)
            outcomes.append("completed")
            continue
        early = ", ".join(str(c) for c in np.asarray(points)[:len(away)][away])
        said = f"{away.sum()} point(s) requested before the joint was there (cells {early})"
        if m.status == "completed":  # every point signalled, some too soon (and 121 of 708 not settled either)
            assert away.any() and m.reason in (said, said + UNSETTLED), (seed, m)
            if m.reason.endswith(UNSETTLED):  # then at its end the joint does not stand within a fine cell of it
                speed = abs(np.gradient(r.angle_deg[-3:, 0], r.t_s[-3:])[-1])
                assert m.final_error_deg >= fine_cell_deg(t) or speed >= STOP_SPEED_DEG_S, (seed, m, speed)
            outcomes.append("early")
        else:
            k = len(m.reached)
            assert m.status == "stalled" and m.reason.startswith(
                f"no signal and no progress for 5 s: held at its last reference, waiting for point {k} "
                f"(cell {points[k]})"), (seed, m)
            assert (f"requested before the joint was there (cells {early})" in m.reason) == away.any(), (seed, m)
            outcomes.append("stalled")
    print(f"\nCV 0.2, {name} {points}, seeds 1-32: "
          + ", ".join(f"{k} {outcomes.count(k)}" for k in ("completed", "stalled", "early")))
    assert outcomes.count("completed") >= floor, (outcomes.count("completed"), "measured", measured)


def test_a_loop_beyond_the_chip_is_refused_unless_asked_and_then_says_so(one_line_error, tmp_path):
    """C = 32 needs 128 CAM entries on an inner-ring neuron (the chip has 64): `run` refuses it with
    the fix; with --ideal-chip it runs, its interpolator spikes and its JSON says ideal_chip."""
    args = ["run", "--joint", "J1", "--trajectory", "0,1", "--coarse", "32", "--fine", "2", "--range", "-90,90",
            "--mismatch", "0"]
    err = one_line_error(args)
    assert "needs 128 CAM entries" in err and "--ideal-chip" in err
    task = loop.JointTask(JOINTS["J1"], (0, 1), 32, 2, 1, (-90.0, 90.0))
    result = loop.run([task], "snn", 0, 0.0, max_s=0.3, ideal_chip=True)
    inner = result.chip.neuron_slices["inR"]
    assert result.settings.ideal_chip is True
    assert np.count_nonzero((result.spikes.ids >= inner.start) & (result.spikes.ids < inner.stop)) > 0
    out = tmp_path / "r.json"
    main(args + ["--ideal-chip", "--json", str(out)])
    assert json.loads(out.read_text())["settings"]["ideal_chip"] is True


def test_cli_stop_at_turns_on_a_robot_link_is_refused(one_line_error):
    err = one_line_error(["run", "--joint", "J1", "--trajectory", "0,3,1,2", "--robot", "udp://127.0.0.1",
                          "--stop-at-turns"])
    assert "a robot link repeats its last report" in err and "drop --stop-at-turns" in err


@pytest.mark.parametrize("argv, words", [
    (["--controller", "direct"], ["direct has no signal to hold", "drop --stop-at-turns"]),
    (["--faults", "encoder_noise_counts=1"], ["encoder noise (1 counts)", "drop --stop-at-turns"]),
])
def test_cli_stop_at_turns_where_it_cannot_hold_is_refused(one_line_error, argv, words):
    err = one_line_error(["run", "--joint", "J1", "--trajectory", "0,3,1,2", "--stop-at-turns", *argv])
    assert all(w in err for w in words), err


def test_stop_at_turns_waits_at_turns_only():
    """Not at the start (the joint rests there: the first point counts at once, as without the
    rule) and not at the last point (settling decides there)."""
    t = task("J1", (0, 3, 1, 2))
    plain = loop.run([t], "lookahead", coupling=loop.Coupling(confirm_stops=False, stop_at_turns=False)).metrics[0]
    held = loop.run([t], "lookahead", coupling=loop.Coupling(confirm_stops=False)).metrics[0]
    assert held.segment_s[0] == plain.segment_s[0] and held.completed
    assert held.stops == 3 and plain.stops == 1


def test_a_run_stopped_at_its_verdict_completes_exactly_when_the_whole_run_does():
    """J1's suite on chip instances 0-3 at the comparator's SHUNT gain (0, 16), where the loop stalls,
    and at (0, 24), where it completes (measured: 0 of 12 and 12 of 12 runs complete): each run cut
    at its verdict gets the whole run's `completed`, in fewer steps, and says it was cut."""
    verdicts = []
    for gain in (16, 24):
        for seed in range(4):
            for points in ((0, 1, 2, 3), (3, 2, 1, 0), (0, 3, 1, 2)):
                task = loop.JointTask(JOINTS["J1"], points, 4, 4, 1, (-60.0, 60.0))
                biases = (((2, "DESC_IGAIN_P"), (0, gain)),)
                whole = loop.run([task], "snn", seed, 0.2, biases=biases)
                cut = loop.run([task], "snn", seed, 0.2, biases=biases, until_verdict=True)
                assert cut.metrics[0].completed == whole.metrics[0].completed, (gain, seed, points)
                assert len(cut.t_s) < len(whole.t_s) - 400  # ≥ 0.4 s less simulated
                assert cut.settings.to_dict()["until_verdict"] and "until_verdict" not in whole.settings.to_dict()
                verdicts.append(whole.metrics[0].completed)
    assert verdicts == [False] * 12 + [True] * 12


@pytest.mark.parametrize("where", ["simulated", "remote"])
def test_a_spike_record_that_outgrows_its_start_keeps_every_spike(where, monkeypatch):
    """J1 0-3-1-2 (≈ 20 000 spikes): a run whose spike record starts with room for 64 spikes, and
    grows as the run goes, has every spike, and every angle, of the run started with the default room
    — on the simulated joint and over a robot link (a lock-step one)."""
    t = task(points=(0, 3, 1, 2))

    def one_run():
        if where == "remote":
            return run_remote(t, LockstepRobot(t.joint), seed=0, mismatch_cv=0.2, paced=False)
        return loop.run([t], "snn", 0, 0.2)

    whole = one_run()
    monkeypatch.setattr(coupling, "SPIKES_AT_START", 64)
    grown = one_run()
    assert whole.spikes.ids.size > 10_000 and whole.metrics[0].completed
    np.testing.assert_array_equal(grown.spikes.steps, whole.spikes.steps)
    np.testing.assert_array_equal(grown.spikes.ids, whole.spikes.ids)
    np.testing.assert_array_equal(grown.angle_deg, whole.angle_deg)
