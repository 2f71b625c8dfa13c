"""The trajectory memory on the chip: learning, recall (who fires after which signal), the closed
loop it drives with the host sending only the cue, chip limits, the CLI."""

import json
from dataclasses import replace

import numpy as np
import pytest

from spikearm import loop
from spikearm.chip.instance import from_spec
from spikearm.engine import Simulator
from spikearm.engine.inputs import burst
from spikearm.engine.simulator import SpikeRecord
from spikearm.experiments import memory as memory_experiments
from spikearm.experiments.tune import tune_comparator_shunt
from spikearm.hardware.placement import Board, place
from spikearm.loop import JointTask
from spikearm.loop.task import learn_memory
from spikearm.network import memory as memory_network
from spikearm.network.memory import Memory
from spikearm.robot.joints import joint


def _memory(points, coarse=4):
    return learn_memory(JointTask(joint("J1"), tuple(points), coarse, 4))


def test_one_shot_rule_chains_the_points_and_maps_each_to_its_relay():
    mem = _memory((0, 3, 1, 2))
    n = mem.neurons
    point = {role: np.asarray(p) // n for role, p in mem.synapses.items() if role != "relay"}
    assert {tuple(r) for r in point["next"]} == {(0, 1), (1, 2), (2, 3)}
    assert {tuple(r) for r in point["inhibit"]} == {(1, 0), (2, 1), (3, 2)}
    assert {tuple(r) for r in point["block"]} == {(0, 2), (1, 3)}
    assert np.all(point["hold"][:, 0] == point["hold"][:, 1])
    relay = np.asarray(mem.synapses["relay"])
    stop = memory_network.RELAYS.index("reference_stop") * 4  # 0,3,1,2 from the first point's cell: every point a stop
    assert {(p // n, c - stop) for p, c in relay} == {(0, 0), (1, 3), (2, 1), (3, 2)}


def test_each_signal_starts_exactly_the_next_point():
    mem = _memory(memory_experiments.path(8))
    r = memory_experiments.recall(mem, seed=0, mismatch_cv=0.0)
    assert r.started_after == tuple(range(8)) and r.hit


def test_signal_without_cue_starts_no_point():
    mem = _memory(memory_experiments.path(8))
    chip = from_spec(mem.network(), 0, 0.0)
    sim = Simulator(chip)
    inp = burst(chip.channels("signal")[0], 0.05, 2, 0.8e-3)
    for t in (0.35, 0.65):
        inp = inp + burst(chip.channels("signal")[0], t, 2, 0.8e-3)
    rec = sim.run(0.9, inp)
    assert np.isin(chip.ids("mem"), rec.ids).sum() == 0


@pytest.mark.parametrize("events, started", [(2, 0), (10, 10)])
def test_the_cue_burst_starts_point_zero_and_stray_cue_events_do_not(events, started):
    """Measured on 40 instances at CV 0.2: 1–2 coincident cue events start point 0 on none, 3 on 2,
    4 on 22, 5 on 38, 6–10 on all; the host's cue is a burst of 10."""
    mem = _memory(memory_experiments.path(4))
    net = memory_experiments.recall_network(mem)
    hits = 0
    for s in range(10):
        chip = from_spec(net, s, 0.2)
        rec = Simulator(chip).run(0.2, burst(chip.channels("cue")[0], 0.02, events, 0.0))
        hits += int(memory_experiments.started_after(rec, chip, mem, np.array([0.0]))[0] == 0)
    assert hits == started


def test_a_stray_onset_spike_is_no_start():
    """A point's start is its eighth spike within ONSET_S: a lone early spike (noise) before the
    signal does not date the point's start before that signal."""
    mem = _memory(memory_experiments.path(4))
    chip = from_spec(memory_experiments.recall_network(mem), 0, 0.0)
    first = chip.ids("mem")[8]  # point 1

    def spikes(ids, steps):
        return SpikeRecord(np.asarray(steps, np.int32), np.asarray(ids), 1e-3, 0.0, 1.0)

    rec = spikes(np.r_[first, first + np.arange(8)], np.r_[290, 300 + np.arange(8)])
    assert memory_experiments.started_after(rec, chip, mem, np.array([0.0, 0.295]))[1] == 1
    lone = spikes(np.full(5, first), 300 + np.arange(5))
    assert memory_experiments.started_after(lone, chip, mem, np.array([0.0]))[1] == -1


def test_recall_survives_mismatch_at_sixteen_points():
    mem = _memory(memory_experiments.path(16))
    net = memory_experiments.recall_network(mem)
    hits = [memory_experiments.recall(mem, s, 0.2, chip=from_spec(net, s, 0.2)).hit for s in range(10)]
    assert np.mean(hits) >= 0.9  # measured: 40 of 40 instances


def test_noise_on_the_cue_is_ridden_through():
    rates = memory_experiments.hit_rates((4,), instances=10, mismatch_cv=0.2, noise={"cue": 10.0})
    assert rates[4] >= 0.9  # measured: 100 of 100 instances (the cue that one event fired: 10 %)


def test_noise_on_the_signal_advances_the_memory_early():
    rates = memory_experiments.hit_rates((8,), instances=4, mismatch_cv=0.2, noise={"signal": 20.0})
    assert rates[8] <= 0.5  # every spurious signal is a step: measured 0 of 10


def test_four_joints_with_sixteen_point_memories_fit_a_four_chip_board():
    from spikearm.loop.task import network

    tasks = [JointTask(joint(name), memory_experiments.path(16)) for name in ("J1", "J2", "J3", "J4")]
    spec = memory_network.with_memories([t.network() for t in tasks], [learn_memory(t).network() for t in tasks])
    placement = place(spec, Board(4))
    assert int(placement.cam_used.max()) <= 64
    relays = len(memory_network.RELAYS) * 4  # the host inputs they replace were no neurons
    per_memory = 16 * memory_network.NEURONS_PER_POINT + 1 + relays
    assert placement.table.n_neurons == network(tasks).n_neurons + 4 * per_memory


def test_too_many_points_for_a_core_is_refused():
    k = memory_network.capacity() + 1
    with pytest.raises(ValueError, match=f"at most {memory_network.capacity()} points"):
        memory_network.hebbian_synapses(memory_experiments.path(k), [0] * k, 4)
    k = memory_network.capacity(design="ignition")  # 17: its start gates fill a core
    assert k == 17
    learn_memory(JointTask(joint("J1"), memory_experiments.path(k), 4, 4), design="ignition").network()
    with pytest.raises(ValueError, match="at most 17 points; use fewer points$"):
        learn_memory(JointTask(joint("J1"), memory_experiments.path(k + 1), 4, 4), design="ignition")


def test_closed_loop_memory_reaches_every_point_with_only_the_cue():
    task = JointTask(joint("J1"), (0, 3, 1, 2))
    mem = learn_memory(task)
    r = loop.run([task], "snn", seed=0, mismatch_cv=0.0, memories=[mem])
    m = r.metrics[0]
    assert m.reached == [0, 3, 1, 2] and m.completed and m.premature_advances == 0
    assert not any(name.startswith("reference") for name in r.chip.input_slices)  # no host reference input
    assert r.settings.memories[0]["points_started"] == [0, 1, 2, 3]
    assert abs(r.angle_deg[-1, 0] - task.cell_centre_deg(2)) < task.fine_width_deg
    # point 0's relay answers the host's first position burst, CUE_LEAD_S after the cue (measured
    # 20.8 ms); a burst sent with the cue finds point 0 not yet active, and the next comes 0.3 s later
    assert memory_network.CUE_LEAD_S <= m.segment_s[0] < memory_network.CUE_LEAD_S + 0.05


def test_demonstration_points_are_its_stops():
    task = JointTask(joint("J1"), (0, 1))
    t = np.arange(0, 6, 1e-3)
    centres = task.cell_centre_deg(np.array([0, 3, 1, 2]))
    angle = np.interp(t, [0, 0.5, 1.5, 2.0, 3.0, 3.5, 4.0, 6.0], np.repeat(centres, 2))
    assert memory_experiments.demonstrated_points(task, t, angle) == (0, 3, 1, 2)


def test_memory_file_round_trip(tmp_path):
    mem = _memory((0, 3, 1, 2))
    mem.save(tmp_path / "m.json")
    back = Memory.load(tmp_path / "m.json")
    assert back.points == mem.points and back.modes == mem.modes
    assert all(np.array_equal(back.synapses[r], mem.synapses[r]) for r in memory_network.ROLES)


@pytest.mark.parametrize("argv, names", [
    (["memory", "learn", "--trajectory", "0,9", "--out", "m.json"], "0..3"),
    (["memory", "learn", "--out", "m.json"], "--trajectory"),
    (["run", "--memory", "missing.json"], "does not exist"),
    (["memory", "noise", "--rates", "0,-1"], "≥ 0"),
    (["memory", "recall", "--mismatch", "0,1.5"], "[0, 1)"),
])
def test_cli_memory_errors_are_one_line(one_line_error, tmp_path, monkeypatch, argv, names):
    monkeypatch.chdir(tmp_path)
    assert names in one_line_error(argv)


def test_tune_s_memory_flag_is_named_apart_from_the_memory_files_run_and_export_take(capsys):
    """`--memory FILE` is a file everywhere it exists; tune's flag is --memory-driven, and click
    points there."""
    from spikearm.cli import main

    with pytest.raises(SystemExit) as code:
        main(["tune", "--memory", "m.json"])
    assert code.value.code == 2 and "Did you mean '--memory-driven'?" in capsys.readouterr().err


def test_cli_learn_from_a_run(tmp_path, capsys):
    from spikearm.cli import main

    run = tmp_path / "run.json"
    run.write_text(json.dumps({"joints": [{"joint": "J1", "reached": [0, 2, 1]}]}))
    main(["memory", "learn", "--from-run", str(run), "--out", str(tmp_path / "m.json")])
    assert Memory.load(tmp_path / "m.json").points == (0, 2, 1)


def test_the_exported_memory_replays_spike_for_spike(tmp_path):
    """A joint with its memory, exported as samna JSON and read back, fires as its description:
    the cue starts point 0 and a robot burst fires point 0's relay (`reference_stop` cell 0)."""
    from spikearm.chip.instance import from_configuration
    from spikearm.hardware import configuration

    task = JointTask(joint("J1"), (0, 3, 1, 2))
    net = memory_network.with_memories([task.network()], [learn_memory(task).network()])
    configuration.write(tmp_path / "cfg.json", configuration.export_network(net, Board(1)), "samna")
    records = []
    for chip in (from_spec(net, 3, 0.2), from_configuration(configuration.read(tmp_path / "cfg.json"), 3, 0.2)):
        inp = burst(chip.channels("cue")[0], 0.0, 10, 0.0) + burst(chip.channels("robot_fine")[1], 0.1, 10, 0.0) \
            + burst(chip.channels("robot_coarse")[0], 0.1, 10, 0.0)
        records.append((Simulator(chip).run(0.2, inp), chip))
    (a, chip), (b, _) = records
    assert np.array_equal(a.ids, b.ids) and np.array_equal(a.times_s, b.times_s)
    assert a.of(chip.ids("mem")[:memory_network.NEURONS_PER_POINT]).ids.size > 0
    assert a.window(0.1, 0.12).of(chip.ids("reference_stop")[0]).ids.size >= 5


def test_cli_recall_writes_its_hit_rates(tmp_path, capsys):
    from spikearm.cli import main

    main(["memory", "recall", "--lengths", "4", "--instances", "2", "--mismatch", "0.2",
          "--json", str(tmp_path / "h.json")])
    assert json.loads((tmp_path / "h.json").read_text())["hit_rate"] == {"0.2": {"4": 1.0}}


def test_learn_from_the_arms_counters(tmp_path):
    """A COUNT file (m1..m6, timestamp) of J1 resting in cell 0, then 3, then 1: those points."""
    j1 = joint("J1")
    task = JointTask(j1, (0, 1))
    t = np.arange(0, 4, 0.01)
    angle = np.interp(t, [0, 0.5, 1.0, 2.0, 2.5, 4.0], task.cell_centre_deg(np.array([0, 0, 3, 3, 1, 1])))
    from spikearm.robot import joints as J

    counts = np.round(J.ENCODER_CENTRE - angle * j1.counts_per_deg)
    rows = ["m1,m2,m3,m4,m5,m6,timestamp"] + [f"{c:.0f},32768,32768,32768,32768,32768,{s:.3f}"
                                               for c, s in zip(counts, t)]
    (tmp_path / "COUNT.csv").write_text("\n".join(rows) + "\n")
    demonstration = memory_experiments.angles_from_counts(tmp_path / "COUNT.csv", j1)
    assert memory_experiments.demonstrated_points(task, *demonstration) == (0, 3, 1)


def test_cli_run_with_a_memory(tmp_path, capsys):
    from spikearm.cli import main

    main(["memory", "learn", "--trajectory", "0,3,1,2", "--out", str(tmp_path / "m.json")])
    main(["run", "--joint", "J1", "--memory", str(tmp_path / "m.json"), "--mismatch", "0",
          "--json", str(tmp_path / "r.json")])
    run = json.loads((tmp_path / "r.json").read_text())
    assert run["joints"][0]["reached"] == [0, 3, 1, 2] and run["joints"][0]["completed"]
    assert run["settings"]["memories"][0]["host_sends"] == "cue only"


def test_tuned_for_the_memory_an_instance_completes_other_trajectories_from_its_memory():
    """Seed 1, CV 0.2: the memory path's SHUNT-gain window is narrower than the host's (measured:
    memory 22 of 16/22/28, host 22 and 28); tuned with the memory, the instance runs a trajectory
    it was not tuned on from its memory, every point in order."""
    task = JointTask(joint("J1"), (0, 1, 2, 3), range_deg=(-60.0, 60.0))
    (mem,) = tune_comparator_shunt([task], 1, 0.2, (16, 22, 28), with_memory=True)
    (host,) = tune_comparator_shunt([task], 1, 0.2, (16, 22, 28))
    assert mem.references == "memory" and mem.chosen == (0, 22)
    assert [all(c) for c in mem.completed] == [False, True, False] and all(host.completed[2])
    held = mem.tuned(replace(task, points=(3, 0, 2, 1)))
    m = loop.run([held], "snn", 1, 0.2, memories=[learn_memory(held)]).metrics[0]
    assert m.completed and m.reached == [3, 0, 2, 1]


def test_stop_at_turns_with_a_memory_is_refused():
    task = JointTask(joint("J1"), (0, 3, 1, 2))
    with pytest.raises(ValueError, match="a memory on the chip steps on the comparator's signal.*drop --stop-at-turns"):
        loop.run([task], "snn", mismatch_cv=0.0, memories=[learn_memory(task)],
                 coupling=loop.Coupling(stop_at_turns=True))


def test_an_ignition_point_starts_on_the_signal_not_on_one_noise_event_or_one_stray_signal_event():
    """The ignition design, CV 0.2, seed 0, 4 points: a noise event on a start gate of point 1 (a
    kick as the signal's), on a neuron of point 1 (as a start gate's spike) and one stray event on
    `signal`, all while point 0 holds, start nothing; the signal's two spikes then start point 1
    alone, within 20 ms."""
    mem = learn_memory(JointTask(joint("J1"), memory_experiments.path(4), 4, 4), design="ignition")
    chip = from_spec(memory_experiments.recall_network(mem), 0, 0.2)
    noise = chip.channels("noise")
    n_mem = chip.ids("mem").size
    inp = (burst(chip.channels("cue")[0], 0.02, memory_network.CUE_SPIKES, 0.0)
           + burst(noise[n_mem + 3], 0.15, 1, 0.0)  # start gate 3 of point 1
           + burst(noise[mem.neurons + 2], 0.2, 1, 0.0)  # neuron 2 of point 1
           + burst(chip.channels("signal")[0], 0.25, 1, 0.0)  # one stray signal event
           + burst(chip.channels("signal")[0], 0.32, 2, 0.8e-3))
    rec = Simulator(chip).run(0.5, inp)
    started = memory_experiments.started_after(rec, chip, mem, np.array([0.0, 0.1, 0.32]))
    assert list(started) == [0, 2, -1, -1], started  # point 0 from the cue, point 1 after the signal at 0.32 s
    ids = chip.ids("mem")
    first = rec.times_s[(rec.ids >= ids[mem.neurons]) & (rec.ids < ids[2 * mem.neurons])].min()
    assert 0.32 < first < 0.34


def test_the_ignition_memory_recalls_through_noise_the_gated_one_does_not():
    """16-point paths, CV 0.2, 1 Hz Poisson noise on every memory neuron and on `signal`, seeds 0–29:
    the ignition design recalls (measured 286 of 300 on seeds 0–299), the gated one does not (0 of 20)."""
    noise = {"memory": 1.0, "signal": 1.0}
    ignition = memory_experiments.hit_rates((16,), 30, 0.2, noise, design="ignition")[16]
    gated = memory_experiments.hit_rates((16,), 10, 0.2, noise)[16]
    assert ignition >= 25 / 30 and gated <= 2 / 10, (ignition, gated)


def test_the_ignition_memory_recalls_at_cv_0_3():
    """16 points, CV 0.3, no noise, seeds 0–29: measured 300 of 300 on seeds 0–299 (the gated design: 69 %)."""
    assert memory_experiments.hit_rates((16,), 30, 0.3, design="ignition")[16] >= 26 / 30


def test_an_ignition_memory_drives_the_closed_loop_and_keeps_its_design_in_its_file(tmp_path, monkeypatch):
    """J1 0, 3, 1, 2 at CV 0 from an ignition memory: completes, the memory's points reached in order (the
    first position IGNITION_CUE_LEAD_S after the cue: with the gated design's lead its first answer comes
    before point 1's gates are primed and it reaches 0, 0, 3, 1); on a board it takes a core more."""
    mem = learn_memory(JointTask(joint("J1"), (0, 3, 1, 2), 4, 4, 1, (-60, 60)), design="ignition")
    mem.save(tmp_path / "m.json")
    assert Memory.load(tmp_path / "m.json").design == "ignition"
    r = loop.run([loop.task.memory_task(mem)], "snn", 0, 0.0, memories=[mem])
    m = r.metrics[0]
    assert m.completed and list(r.advances[0][1]) == [0, 3, 1, 2], (m.reason, r.advances[0][1])
    assert r.settings.memories[0]["points_started"] == [0, 1, 2, 3]
    spec = memory_network.with_memories([loop.task.memory_task(mem).network()], [mem.network()])
    assert len(place(spec, Board(2)).usage()) == 5
    with pytest.raises(ValueError, match="out of cores"):
        place(spec, Board(1))
    monkeypatch.setattr(memory_network, "IGNITION_CUE_LEAD_S", memory_network.CUE_LEAD_S)  # too early for its gates
    r = loop.run([loop.task.memory_task(mem)], "snn", 0, 0.0, memories=[mem])
    assert list(r.advances[0][1]) == [0, 0, 3, 1] and not r.metrics[0].completed
    assert "the memory held cells [0, 0, 3, 1] at the advances" in r.metrics[0].reason


def test_an_ignition_memory_that_a_one_spike_comparator_leaves_at_point_0_says_what_to_do(tmp_path, capsys):
    """CV 0.2, seed 2: the untuned comparator answers every reach with one `signal` spike, which the
    ignition memory ignores by design; the run's summary names that and the gated design."""
    from spikearm.cli import main

    learn_memory(JointTask(joint("J1"), (0, 3, 1, 2), 4, 4, 1, (-60, 60)), design="ignition").save(tmp_path / "m.json")
    main(["run", "--memory", str(tmp_path / "m.json"), "--seed", "2", "--json", str(tmp_path / "r.json")])
    out = capsys.readouterr().out
    assert "started in the order [0]" in out and "learn the memory with --design gated" in out, out
    assert json.loads((tmp_path / "r.json").read_text())["settings"]["memories"][0]["design"] == "ignition"
