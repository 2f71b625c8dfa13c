"""Faults injected into the closed loop: what each does to the run, reproducibly, and that the
arm is never driven into an end stop."""

import numpy as np
import pytest

from spikearm import loop
from spikearm.cli import main
from spikearm.loop.faults import Faults
from spikearm.robot.joints import JOINTS


def task(points=(0, 3, 1, 2), **kw):
    return loop.JointTask(JOINTS["J1"], points, range_deg=(-60.0, 60.0), **kw)


def run(faults, points=(0, 3, 1, 2), seed=0):
    return loop.run([task(points)], "snn", seed=0, mismatch_cv=0.0, faults=Faults.parse(faults, seed=seed))


def test_a_fault_run_is_reproducible_and_its_seed_matters():
    a, b, c = run("loss=0.05,spurious_hz=2"), run("loss=0.05,spurious_hz=2"), run("loss=0.05,spurious_hz=2", seed=1)
    assert np.array_equal(a.spikes.ids, b.spikes.ids) and np.array_equal(a.spikes.steps, b.spikes.steps)
    assert a.metrics == b.metrics
    assert not (len(a.spikes.ids) == len(c.spikes.ids) and np.array_equal(a.spikes.ids, c.spikes.ids))
    assert a.to_dict()["settings"]["faults"]["loss"] == 0.05 and "faults" not in run("").to_dict()["settings"]


def test_every_event_lost_leaves_the_chip_silent_and_the_run_stalls():
    r = run("loss=1.0")
    assert len(r.spikes.ids) == 0
    m = r.metrics[0]
    assert r.status == ("stalled",) and not m.completed and m.reached == [] and m.limit_violations == 0


def test_stray_events_alone_never_pass_the_input_relays():
    """Every burst lost, 20 stray events a second on each input: the relays of the reference and the
    fine thresholds (each needs a burst of coincident events) stay silent, so neither the WTA nor a
    comparator fires — only the robot's coarse relays of the AND units, which need the reference's
    — and the joint is never moved."""
    r = run("loss=1.0,spurious_hz=20")
    chip = r.chip
    fired = {name for name in ("outR", "inR", "refR", "fineR", "stop", "fine", "cmprobp", "linh", "cmpout", "signal")
             if np.isin(r.spikes.ids, chip.ids(name)).any()}
    assert fired == {"cmprobp", "linh"}
    assert np.max(np.abs(r.angle_deg[:, 0] - task().start_deg)) < task().fine_width_deg
    assert r.status == ("stalled",) and r.metrics[0].limit_violations == 0


def test_jitter_delays_the_advances_but_the_run_completes():
    plain, late = run("").metrics[0], run("jitter_ms=20").metrics[0]
    assert late.completed and late.reached == plain.reached
    assert late.segment_s != plain.segment_s


def test_a_stuck_encoder_stops_the_run_before_an_end_stop():
    r = run("encoder_stuck_s=5@1.0")
    m = r.metrics[0]
    assert r.status == ("encoder stuck",) and not m.completed and "encoder count frozen" in m.reason
    assert m.limit_violations == 0
    assert 1.5 - 0.002 <= r.t_s[-1] < 1.5 + 0.1  # frozen at 1.0 s, seen after 0.5 s of driving (1 ms samples)


def test_a_run_a_fault_stopped_says_so_and_offers_no_chip_fix(capsys):
    """The README's fault example: the stuck encoder ends the run; no tune or calibration helps."""
    main(["run", "--joint", "J1", "--trajectory", "0,3,1,2", "--range", "-60,60",
          "--faults", "loss=0.05,spurious_hz=2,encoder_stuck_s=1@2"])
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("J1 did not complete: encoder count frozen") and "(faults injected: --faults)" in last
    assert last.endswith("no chip setting changes that") and "tune" not in last and "calibrate" not in last


def test_a_short_feedback_gap_is_ridden_through_and_a_long_one_ends_the_run():
    short, long = run("feedback_gap_s=0.3@1.0"), run("feedback_gap_s=0.8@1.0")
    assert short.metrics[0].completed and short.metrics[0].reached == [0, 3, 1, 2]
    assert long.status == ("no feedback",) and "no feedback for 0.5 s" in long.metrics[0].reason
    assert long.metrics[0].limit_violations == 0


def test_every_reference_update_lost_keeps_the_joint_where_it_started():
    r = run("drop_ref=1.0")
    start = task().start_deg
    assert np.max(np.abs(r.angle_deg[:, 0] - start)) < task().fine_width_deg
    assert r.status == ("stalled",) and r.metrics[0].limit_violations == 0


def test_a_controller_without_a_chip_meets_the_faults_off_the_aer_link():
    lost = loop.run([task()], "direct", faults=Faults(loss=0.5, drop_ref=1.0))
    assert lost.settings.faults.loss == 0.0 and lost.settings.faults.drop_ref == 1.0
    assert np.max(np.abs(lost.angle_deg[:, 0] - task().start_deg)) < task().fine_width_deg  # never told to move
    assert lost.status == ("stalled",)
    for controller in ("lookahead", "direct", "stepped"):
        stuck = loop.run([task()], controller, faults=Faults(encoder_stuck_s=(5.0, 0.3)))
        assert stuck.status == ("encoder stuck",) and stuck.metrics[0].limit_violations == 0, controller
        assert stuck.t_s[-1] < 1.5, controller  # frozen at 0.3 s while driving: stopped, not run into a stop


def test_evaluate_injects_the_faults_into_every_controllers_runs():
    from spikearm.experiments.evaluate import evaluate

    e = evaluate(("J1",), trajectories=1, seeds=1, mismatch_cv=0.0, faults=Faults(encoder_stuck_s=(5.0, 0.3)))
    assert {c: [m.status for m in runs] for c, runs in e.runs.items()} == {
        c: ["encoder stuck"] for c in loop.CONTROLLERS}
    assert e.to_dict()["faults"]["encoder_stuck_s"] == (5.0, 0.3)
@pytest.mark.parametrize("text,message", [
    ("lost=0.1", "unknown fault 'lost'"),
    ("loss=1.5", "loss=1.5 is a probability"),
    ("encoder_stuck_s=1.0", "fault encoder_stuck_s=(1.0,) must be DURATION@START"),
    ("spurious_hz=x", "give a number"),
])
def test_a_bad_fault_is_one_line(one_line_error, text, message):
    assert message in one_line_error(["run", "--trajectory", "0,3", "--faults", text])


def answer_reader(coarse=4, coupling=loop.Coupling(confirm_stops=False), modes=(0, 0)):
    """The coupling's read of one joint's spikes: inner ring neurons 0..coarse-1 (winners), then
    the signal; a burst started at step 0; steps of 1 ms."""
    from spikearm.loop import coupling as C

    role = np.array([C.Role.WINNER] * coarse + [C.Role.SIGNAL], np.int64)
    none = np.zeros((1, 0), np.int64)
    wiring = C.Wiring(none, none, none, role, np.zeros(coarse + 1, np.int64), np.r_[np.arange(coarse), 0],
                      none, np.zeros(1, np.int64))
    traj = loop.task.Trajectory(np.array([[0, 3]]), np.array([modes], np.int64), np.array([2]))
    cs = coupling.steps(1e-3)
    flow = C.new_flow([0], 2, coarse, cs)
    flow.burst_at[0] = 0
    return (lambda neuron, step: C._read(neuron, step, wiring, traj, cs, flow)), flow, cs


def test_the_command_is_the_answer_to_a_burst_and_a_stray_spike_is_outvoted():
    read, flow, cs = answer_reader()
    for step in (1, 2, 3):
        read(2, step)  # the burst's winner, three spikes
    read(1, 4)  # a stray spike in the answer: fewer votes
    assert flow.command[0] == 2
    read(1, 5), read(1, 6)  # now as many votes: the latest leads
    assert flow.command[0] == 1
    read(3, cs.answer)  # after the answer (a stray event between bursts): not read
    read(4, cs.answer + 1)  # nor is a signal
    assert flow.command[0] == 1 and flow.n_adv[0] == 0
    read(4, 7)  # the signal in the answer advances
    assert flow.n_adv[0] == 1 and flow.k_point[0] == 1


def test_a_stop_point_needs_the_answers_of_two_bursts_within_the_window():
    """With `confirm_stops`, a point the joint stops at advances on a second burst's signal within
    `confirm_within_s` of the first answered burst; a moving point on its first."""
    coupling = loop.Coupling(confirm_after_s=0.15, confirm_within_s=1.0)
    read, flow, cs = answer_reader(coupling=coupling)
    signal = 4
    read(signal, 2), read(signal, 3)  # the first burst's answer: ask again
    assert flow.n_adv[0] == 0 and flow.confirm[0] == 0
    flow.burst_at[0] = 1500  # the next answered burst 1.5 s later: too late, a first answer again
    read(signal, 1502)
    assert flow.n_adv[0] == 0 and flow.confirm[0] == 1500
    flow.burst_at[0] = 1650  # the confirming burst, 0.15 s on
    read(signal, 1652)
    assert flow.n_adv[0] == 1 and flow.k_point[0] == 1 and flow.confirm[0] == -1
    read, flow, cs = answer_reader(coupling=coupling, modes=(1, 0))  # a point passed on the way up
    read(signal, 2)
    assert flow.n_adv[0] == 1


def test_a_confirmation_that_could_never_count_is_refused():
    with pytest.raises(ValueError, match="confirm_after_s = 2 s must be shorter than confirm_within_s = 1 s"):
        loop.Coupling(confirm_after_s=2.0)
    with pytest.raises(ValueError, match="confirm_stops = 1 must be True or False"):
        loop.Coupling(confirm_stops=1)
    with pytest.raises(ValueError, match="stop_at_turns = 'yes' must be True, False or None"):
        loop.Coupling(stop_at_turns="yes")
    with pytest.raises(ValueError, match="turn_still_s = 0 must be a finite time > 0"):
        loop.Coupling(stop_at_turns=True, turn_still_s=0)


def test_a_point_passed_without_its_signal_is_gone_back_to_as_one_to_stop_at():
    """J1 0 → 2 (up, a moving point) → 3, C = F = 4: while the joint is below or in cell 2 the
    bursts carry `reference` (up) for 2; once it is in cell 3 with no signal, `reference_stop`
    for 2 — it is commanded back there — until the point is reached."""
    from spikearm.loop import coupling as C

    t = task((0, 2, 3))
    tasks = [t]
    geo, traj = loop.task.geometry(tasks), loop.task.trajectory(tasks)
    ch_ref = np.array([[[100 + 10 * m + c for c in range(4)] for m in range(3)]])  # mode + 1, cell → channel
    none = np.zeros((1, 4), np.int64)
    wiring = C.Wiring(ch_ref, none, none, np.zeros(1, np.int64), np.zeros(1, np.int64), np.zeros(1, np.int64),
                      none, np.zeros(1, np.int64))
    cs = loop.Coupling().steps(1e-3)
    flow = C.new_flow([0], 3, 4, cs)
    flow.k_point[0] = 1  # point 0 reached: now 2, mode up
    step = 1000
    for fine_cell, channel in ((4 * 1 + 2, 100 + 20 + 2), (4 * 2 + 3, 100 + 20 + 2), (4 * 3 + 0, 100 + 10 + 2),
                               (4 * 2 + 3, 100 + 10 + 2)):
        step += cs.refresh
        C.observe(0, step, fine_cell, geo, wiring, traj, cs, flow)
        assert flow.ref_ch[0] == channel, (fine_cell, flow.ref_ch[0])
    C.on_signal(0, step + 1, traj, cs, flow)  # a first answer (a stop point now): ask again
    assert flow.k_point[0] == 1
    step += cs.confirm_after
    C.observe(0, step, 4 * 2 + 3, geo, wiring, traj, cs, flow)
    C.on_signal(0, step + 1, traj, cs, flow)
    assert flow.k_point[0] == 2 and flow.passed[0] == 0


def test_spurious_reference_events_between_bursts_do_not_move_the_command():
    """J1 1,0,1 (stops only) under 10 Hz of stray events per input: the joint is only ever commanded
    to the cells the bursts ask for, and completes in order."""
    r = loop.run([task((1, 0, 1))], "snn", seed=0, mismatch_cv=0.0, faults=Faults(spurious_hz=10.0, seed=3))
    m = r.metrics[0]
    assert m.completed and m.reached == [1, 0, 1] and m.premature_advances == 0
    assert set(np.unique(r.command_cell[:, 0])) <= {0, 1}
