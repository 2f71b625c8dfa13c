"""The same networks on other platforms: a NIR graph read back by the `nir` package, and the PyNN
model run by NEST (a simulator spikearm did not write) giving the paper's sweeps' answers."""

import subprocess
import sys

import numpy as np
import pytest

from spikearm.chip.instance import from_spec
from spikearm.chip.interface import Target
from spikearm.chip.settings import RunSettings
from spikearm.dynapse2 import limits
from spikearm.experiments.sweeps import sweep_comparator, sweep_wta
from spikearm.network import topologies
from spikearm.platforms import nir_graph, pynn

nir = pytest.importorskip("nir", reason="NIR export needs the nir package (pip install nir)")
pytest.importorskip("pyNN.nest", reason="the PyNN tests need PyNN with NEST (pip install pyNN nest-simulator)")

NOMINAL = RunSettings(mismatch_cv=0.0)
DT_S = 5e-5
"""The NEST runs' time step: twice the model's default, to halve their time (the answers hold)."""


def test_nir_graph_holds_every_population_and_the_chips_synapses(tmp_path):
    """Written with nir.write and read back with nir.read: a LIF per neuron population of its size,
    an Input per input population, and the WTA's outR → inR weights exactly the chip's jumps at
    the shifted positions (i → i + 1), on AMPA's time constant."""
    net = topologies.shifted_wta(4, 1)
    nir_graph.write(tmp_path / "wta.nir", net)
    g = nir.read(str(tmp_path / "wta.nir"))
    lifs = {k: v for k, v in g.nodes.items() if isinstance(v, nir.LIF)}
    assert {k: v.tau.shape[0] for k, v in lifs.items()} == {"outR": 4, "inR": 4}
    assert [k for k, v in g.nodes.items() if isinstance(v, nir.Input)] == ["reference"]
    w = g.nodes["outR>inR.AMPA"].weight
    chip = from_spec(net, 0, 0.0)
    jump = chip.syn_jump_A[chip.syn_ptr[chip.ids("outR")[0]]]
    assert np.array_equal(np.argwhere(w > 0), [[0, 3], [1, 0], [2, 1], [3, 2]])  # (post, pre)
    assert np.allclose(w[w > 0], jump, rtol=1e-6, atol=0)
    assert np.all(g.nodes["inR>inR.SHUNT"].weight[~np.eye(4, dtype=bool)] < 0)  # every other inner: inhibition
    ampa = limits.DENDRITES.index("AMPA")
    assert np.allclose(g.nodes["inR.AMPA"].tau, chip.synapse_tau_s[ampa, chip.ids("inR")], rtol=1e-6, atol=0)
    assert ("outR>inR.AMPA", "inR.AMPA") in g.edges and ("inR.AMPA", "inR") in g.edges


def test_nir_export_of_the_closed_loop_delays_the_and_units_inhibition(tmp_path):
    """The loop's network as `spikearm export --format nir` writes it: its neuron populations, and
    the AND units' precise-delay GABA through Delay nodes."""
    from spikearm.cli import main

    main(["export", "--coarse", "4", "--fine", "4", "--offset", "1", "--joints", "1", "--preset", "paper",
          "--format", "nir", "--out", str(tmp_path / "net.nir")])
    g = nir.read(str(tmp_path / "net.nir"))
    lifs = {k for k, v in g.nodes.items() if isinstance(v, nir.LIF)}
    assert {"outR", "inR", "cmpout", "signal", "fine", "refR"} <= lifs
    delays = {k: v.delay for k, v in g.nodes.items() if isinstance(v, nir.Delay)}
    assert set(delays) == {"linh>cmpout.GABA.delay", "out_linh>signal.GABA.delay"}
    assert all(np.all(d > 0) for d in delays.values())


def verdicts(result) -> list:
    return [case["as_expected"] for case in result.cases]


def test_the_wta_on_nest_answers_as_the_chip_model():
    """Each burst's inner winner on NEST is the shifted position alone, as on the nominal chip
    model, with a spike count of the same order (62 on the model, 83 on NEST measured)."""
    target = Target.parse("pynn:nest")
    settings = RunSettings(mismatch_cv=0.0, dt_s=DT_S)
    on_nest, on_model = sweep_wta(4, 1, "wrap", settings, target=target), sweep_wta(4, 1, "wrap", settings)
    assert verdicts(on_nest) == verdicts(on_model) == [True] * 4
    for a, b in zip(on_nest.cases, on_model.cases):
        winner = (a["input"] + 1) % 4
        assert [k for k, c in enumerate(a["inner_counts"]) if c] == [winner]
        assert 0.5 < a["inner_counts"][winner] / b["inner_counts"][winner] < 2.0
    assert on_nest.chip == "pynn:nest"


def test_the_comparator_on_nest_gives_the_chip_models_verdicts():
    """All 24 robot/reference cases: the AND output fires for robot = reference only, on NEST as on
    the nominal chip model — without the NMDA gate the LIF form drops."""
    settings = RunSettings(mismatch_cv=0.0, dt_s=DT_S)
    on_nest = sweep_comparator(4, settings, target=Target.parse("pynn:nest"))
    assert verdicts(on_nest) == verdicts(sweep_comparator(4, settings)) == [True] * 24
    fired = [(c["robot"], c["reference"]) for c in on_nest.cases if any(c["output_counts"])]
    assert fired == [(k, k) for k in range(4)]


def test_the_authors_spinnaker_wta_shifts_every_input(capsys, tmp_path):
    """`sweep wta --chip pynn:nest --preset paper`: the authors' IF_curr_exp model shifts each input
    by the offset, its winner answering each of the burst's 10 spikes."""
    from spikearm.cli import main

    main(["sweep", "wta", "--positions", "4", "--offset", "1", "--chip", "pynn:nest", "--preset", "paper",
          "--json", str(tmp_path / "w.json")])
    out = capsys.readouterr().out
    assert "4 of 4 cases as the paper's network answers them" in out
    for i in range(4):
        counts = [0] * 4
        counts[(i + 1) % 4] = 10
        assert f"input {i}: inner winners [{(i + 1) % 4}] counts {counts}" in out


def test_the_exported_pynn_model_runs_on_its_own(tmp_path):
    """`export --format pynn` writes a JSON model and its runner; the runner, with only PyNN and NEST,
    answers a reference burst on the WTA's outer and inner rings."""
    net = topologies.shifted_wta(4, 1)
    runner = pynn.write(tmp_path / "wta.json", pynn.model(net, "paper"))
    times = ",".join(str(5 + 2 * k) for k in range(10))
    done = subprocess.run([sys.executable, str(runner), str(tmp_path / "wta.json"), "--input", f"reference:0:{times}",
                           "--duration-ms", "60"], capture_output=True, text=True, check=True, cwd=tmp_path)
    assert "outR: 10 spikes" in done.stdout and "inR: 10 spikes" in done.stdout, done.stdout


@pytest.mark.parametrize("argv, says", [
    (["sweep", "wta", "--chip", "pynn:brian"], "--chip 'pynn:brian': use model, virtual"),
    (["sweep", "wta", "--preset", "paper"], "--preset paper maps the network onto PyNN"),
    (["sweep", "wta", "--chip", "pynn:nest", "--preset", "paper", "--mismatch", "0.2"], "has no device mismatch"),
    (["calibrate-chip", "--joint", "J1", "--chip", "pynn:nest", "--out", "c.json"], "digital platform"),
    (["board", "check", "--chip", "pynn:nest"], "digital platform"),
    (["run", "--trajectory", "0,3,1,2", "--memory-chip", "pynn:nest"], "--memory-chip pynn:nest runs one --memory"),
    (["run", "--memory-chip", "pynn:brian"], "--memory-chip 'pynn:brian': use model"),
    (["run", "--trajectory", "0,3", "--memory-chip", "virtual"], "runs on the chip with its joint (model) or on a"),
])
def test_platform_mistakes_get_one_line(argv, says, capsys, tmp_path, monkeypatch):
    from spikearm.cli import main

    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as code:
        main(argv)
    err = capsys.readouterr().err
    assert code.value.code == 2 and err.count("\n") == 1 and says in err, err


def test_a_memory_on_nest_of_other_points_than_the_run_is_one_line(capsys, tmp_path):
    """`--memory` of 0, 3, 1, 2 with `--trajectory 0,3`: the memory would give other references."""
    from spikearm.cli import main

    _memory()[1].save(tmp_path / "mem.json")
    with pytest.raises(SystemExit) as code:
        main(["run", "--memory", str(tmp_path / "mem.json"), "--memory-chip", "pynn:nest", "--trajectory", "0,3",
              "--range", "-60,60"])
    err = capsys.readouterr().err
    assert code.value.code == 2 and err.count("\n") == 1 and "the memory holds points [0, 3, 1, 2]" in err, err


def test_a_backend_that_is_not_installed_says_how_to_get_it(capsys, tmp_path):
    """sPyNNaker is not installed here: one line naming it and how to install it, for a network or a
    memory (`run --memory-chip pynn:spinnaker`, exit 2)."""
    from spikearm.cli import main

    with pytest.raises(RuntimeError, match="pip install sPyNNaker"):
        pynn.runtime("spinnaker")
    _memory()[1].save(tmp_path / "mem.json")
    with pytest.raises(SystemExit) as code:
        main(["run", "--memory", str(tmp_path / "mem.json"), "--memory-chip", "pynn:spinnaker"])
    err = capsys.readouterr().err
    assert code.value.code == 2 and err.count("\n") == 1 and "pip install sPyNNaker" in err, err


def test_the_closed_loop_on_nest_reaches_every_point(tmp_path):
    """`spikearm run --chip pynn:nest`: the paper's J1 loop, its network on NEST and the simulated
    joint in lock step, reaches 0, 3, 1, 2 in order and completes (nominal: no mismatch on NEST)."""
    import json

    from spikearm.cli import main

    main(["run", "--joint", "J1", "--trajectory", "0,3,1,2", "--range", "-60,60", "--preset", "paper",
          "--chip", "pynn:nest", "--json", str(tmp_path / "r.json")])
    run = json.loads((tmp_path / "r.json").read_text())
    joint = run["joints"][0]
    assert joint["completed"] and joint["reached"] == [0, 3, 1, 2], joint
    assert run["settings"]["chip"] == "pynn:nest" and run["settings"]["mismatch_cv"] == 0.0


def _memory(points=(0, 3, 1, 2)):
    from spikearm.loop.task import JointTask, learn_memory
    from spikearm.robot import joints as J

    task = JointTask(J.joint("J1"), points, 4, 4, 1, (-60, 60))
    return task, learn_memory(task)


def test_the_memory_on_nest_steps_one_point_a_signal_and_answers_bursts_with_its_cell():
    """The memory's PyNN model on NEST alone, 16 points: a stray cue event starts nothing, the cue's
    burst starts point 0; each `signal` (two spikes, as the comparator's) starts exactly the next
    point; a robot burst on any fine cell, once a point has run 100 ms, gets one relay spike, from
    the relay of that point's mode and cell alone, 0.9–1.0 ms later."""
    from spikearm.network import memory as M
    from spikearm.platforms import pynn_memory

    points = (0, 3, 1, 2, 0, 3, 2, 1, 3, 0, 2, 3, 1, 0, 3, 2)
    task, mem = _memory(points)
    chip = pynn_memory.chip(mem)
    cue, signal, fine = (chip.layout.channels(n) for n in ("cue", "signal", "robot_fine"))
    chip.send([cue[0]], [2_000])  # one stray event
    chip.send(np.repeat(cue, M.CUE_SPIKES), np.full(M.CUE_SPIKES, 50_000))
    steps_us = 50_000 + 300_000 * np.arange(1, len(points))
    chip.send(np.repeat(signal, 2 * len(steps_us)), np.sort(np.concatenate([steps_us, steps_us + 800])))
    bursts_us = np.concatenate([[40_000], (np.array([150_000, 250_000])[None] + steps_us[:, None] - 300_000).ravel(),
                                [steps_us[-1] + 150_000]])
    for k, t in enumerate(bursts_us):
        chip.send(np.full(10, fine[k % len(fine)]), np.full(10, t))
    chip.wait_until(int(steps_us[-1] + 300_000))
    t_us, ids = chip.receive()
    chip.close()
    mem_ids = chip.layout.ids("mem")
    point = (ids[np.isin(ids, mem_ids)] - mem_ids[0]) // mem.neurons
    first_us = [t_us[np.isin(ids, mem_ids)][point == k].min() for k in range(len(points))]
    assert 50_000 < first_us[0] < 55_000 and not np.any(t_us < 50_000)
    assert np.all((first_us[1:] > steps_us) & (first_us[1:] < steps_us + 5_000)), first_us
    relay_of = {M.MODE_RELAYS[m]: [] for m in M.MODE_RELAYS}
    for name in relay_of:
        s = chip.layout.neuron_slices[name]
        relay_of[name] = [(t, i - s.start) for t, i in zip(t_us, ids) if s.start <= i < s.stop]
    answers = sorted((t, name, cell) for name, rows in relay_of.items() for t, cell in rows)
    assert len(answers) == len(bursts_us) - 1  # the burst at 40 ms, before the cue, gets none
    for (t, name, cell), b in zip(answers, bursts_us[1:]):
        k = int(np.searchsorted(np.concatenate([[50_000], steps_us]), b)) - 1
        assert 900 <= t - b <= 1_000 and (name, cell) == (M.MODE_RELAYS[task.modes()[k]], points[k]), (t, b, k)


def test_the_memory_on_nest_drives_the_dynapse2_models_loop_the_host_sending_only_the_cue(tmp_path, monkeypatch):
    """`spikearm run --memory mem.json --memory-chip pynn:nest`: J1 0, 3, 1, 2 completes, its points
    started on NEST one after the other; the host sent the bridge only the cue and the robot's
    bursts, and every reference burst the DYNAP-SE2 model took came across the bridge from a relay
    spike of the memory, in the packet after that spike's."""
    import json

    from spikearm.chip import bridge, interface
    from spikearm.cli import main

    host, joint, answers = [], [], []
    for cls, log in ((bridge.BridgedChip, host), (interface.ModelChip, joint)):  # spies: the real send runs
        def spy(self, channels, times_us, real=cls.send, log=log):
            log.append((self, np.asarray(channels, np.int64).copy(), np.asarray(times_us, np.int64).copy()))
            real(self, channels, times_us)
        monkeypatch.setattr(cls, "send", spy)

    def receive(self, real=bridge.BridgedChip.receive):
        answers.append(real(self))
        return answers[-1]
    monkeypatch.setattr(bridge.BridgedChip, "receive", receive)
    _, mem = _memory()
    mem.save(tmp_path / "mem.json")
    main(["run", "--memory", str(tmp_path / "mem.json"), "--memory-chip", "pynn:nest", "--json",
          str(tmp_path / "r.json")])
    run = json.loads((tmp_path / "r.json").read_text())
    joint_row = run["joints"][0]
    assert joint_row["completed"] and joint_row["reached"] == [0, 3, 1, 2], joint_row
    assert run["settings"]["memories"][0]["runs_on"] == "pynn:nest"
    assert run["settings"]["memories"][0]["points_started"] == [0, 1, 2, 3]
    chip = host[0][0]
    layout, model = chip.layout, chip.joint.layout
    allowed = {int(c) for n in ("robot_coarse", "robot_fine", "cue") for c in layout.channels(n)}
    sent = np.concatenate([c for _, c, _ in host])
    assert set(np.unique(sent).tolist()) <= allowed and np.sum(sent == layout.channels("cue")[0]) == 10
    references = np.concatenate([model.channels(n) for n in bridge.memory_network.RELAYS])
    got_us = np.concatenate([t[np.isin(c, references)] for _, c, t in joint])
    relays = np.concatenate([layout.ids(n) for n in bridge.memory_network.RELAYS])
    relay_us = np.concatenate([t[np.isin(i, relays)] for t, i in answers])
    assert relay_us.size >= 10 and got_us.size == 10 * relay_us.size  # a burst of 10 events a relay spike
    assert np.array_equal(np.unique(got_us), np.unique((relay_us // bridge.SLICE_US + 2) * bridge.SLICE_US))


def test_the_memorys_own_pynn_model_runs_on_its_own_and_export_refuses_its_lif_form(tmp_path, capsys):
    """`spikearm memory export`: the memory's PyNN model and its runner, which needs only PyNN and NEST:
    the cue's burst starts point 0 (its 8 neurons keep firing), a robot burst 60 ms later gets one
    spike of its relay (a stop point: reference_stop), nothing else answers. `export --memory
    --format pynn` says why the DYNAP-SE2 memory's LIF form would not step, and what to run."""
    from spikearm.cli import main

    _memory()[1].save(tmp_path / "mem.json")
    main(["memory", "export", "--memory", str(tmp_path / "mem.json"), "--out", str(tmp_path / "m.json")])
    cue, burst = ",".join(["1"] * 10), ",".join(["61"] * 10)
    done = subprocess.run([sys.executable, str(tmp_path / "m.py"), str(tmp_path / "m.json"), "--input", f"cue:0:{cue}",
                           "--input", f"robot_fine:2:{burst}", "--duration-ms", "100"], capture_output=True, text=True,
                          check=True, cwd=tmp_path)
    counts = dict(line.split(": ") for line in done.stdout.splitlines() if line.endswith(" spikes"))
    assert int(counts["mem"].split()[0]) >= 8 * 8, counts  # 8 neurons, ≥ 8 spikes each in 100 ms
    assert counts["reference_stop"] == "1 spikes" and counts["reference"] == counts["reference_down"] == "0 spikes"
    assert counts["signal_relay"] == "0 spikes"
    with pytest.raises(SystemExit) as code:
        main(["export", "--memory", str(tmp_path / "mem.json"), "--format", "pynn", "--out", str(tmp_path / "x.json")])
    err = capsys.readouterr().err
    assert code.value.code == 2 and "spikearm memory export" in err and err.count("\n") == 1, err
