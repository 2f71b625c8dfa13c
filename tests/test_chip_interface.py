"""One host side for every chip (chip.interface): the model, and the virtual board behind samna's
calls — programmed through samna's object model, answering in wall-clock time with a board's
transport. The same sweep on both gives the same cases; a silent board is noticed."""

import json

import numpy as np
import pytest

from spikearm import cli
from spikearm.chip.instance import from_spec
from spikearm.chip.interface import SILENT_S, BoardSilent, SamnaChip, Target, program
from spikearm.chip.settings import RunSettings
from spikearm.chip.virtual import VirtualBoard, module
from spikearm.hardware import configuration, samna_board
from spikearm.network import topologies


def test_a_board_programmed_with_the_export_is_the_chip_instance_of_its_spec():
    """What samna's objects program (CAM, SRAM, latches, biases) — read back by the virtual board —
    is, neuron for neuron, the mismatched instance `from_spec` makes with the same seed and CV."""
    net = topologies.interpolator(4, 4, 1)
    board, config = VirtualBoard(seed=7, mismatch_cv=0.2), configuration.export_network(net)
    samna_board.apply(config, board, 0.0, samna=module([board]))
    board.close()
    made, spec = board._sim.chip, from_spec(net, 7, 0.2)
    assert (made.n_neurons, made.n_synapses) == (spec.n_neurons, spec.n_synapses)
    for name in ("leak_A", "gain_A", "threshold_A", "dc_A", "tau_mem_s", "refractory_s", "synapse_tau_s",
                 "ahp_tau_s", "ahp_jump_A", "pulse_s"):
        np.testing.assert_array_equal(getattr(made, name), getattr(spec, name), err_msg=name)
    # the board's input channels are its CAM keys (chip, core, tag): map each to the spec's channel
    spec_channel = {(d["x_hop"], k, d["tag"]): int(ch) for ch, inp in config["spikearm"]["inputs"].items()
                    for d in inp["destinations"] for k, on in enumerate(d["core"]) if on}
    to_spec = np.arange(made.n_neurons + made.n_inputs)
    for key, channel in board._programmed.channel_of.items():
        to_spec[made.n_neurons + channel] = spec.n_neurons + spec_channel[key]

    def synapses(chip, pre_of):
        pre = pre_of[np.repeat(np.arange(len(chip.syn_ptr) - 1), np.diff(chip.syn_ptr))]
        return sorted(zip(pre.tolist(), chip.syn_post.tolist(), chip.syn_dendrite.tolist(), chip.syn_jump_A.tolist(),
                          chip.syn_delay_s.tolist()))
    assert synapses(made, to_spec) == synapses(spec, np.arange(spec.n_neurons + spec.n_inputs))


def burst_answer(chip, channel, stamp_us):
    chip.send([channel] * 10, [stamp_us] * 10)
    chip.wait_until(max(stamp_us, chip.now_us()) + 200_000)
    return chip.receive()


def test_the_virtual_board_plays_an_input_at_its_timestamp_and_one_in_the_past_on_arrival():
    net = topologies.shifted_wta(4, 1, "wrap")
    chip = program(net, RunSettings(), Target.parse("virtual"))
    try:
        channel, out = int(chip.layout.channels("reference")[2]), chip.layout.ids("outR")[2]
        ahead = chip.now_us() + 50_000
        times, ids = burst_answer(chip, channel, ahead)
        assert set(ids[ids < chip.layout.ids("inR")[0]].tolist()) == {out}  # the outer cell of its input
        assert ahead < times.min() < ahead + 5_000  # answers from its stamp, not before
        sent_at = chip.board.time_us()  # the FPGA clock itself
        times, ids = burst_answer(chip, channel, 0)  # stamped long ago: played when it reaches the board
        assert ids.size and times.min() >= sent_at + chip.board.latency_us
    finally:
        chip.close()


def test_the_model_plays_an_input_stamped_at_the_end_of_a_wait_in_the_next_one():
    """An event stamped exactly where `wait_until` stops belongs to the next wait (a bridge's packets
    arrive on slice boundaries): the model plays it then, and its outer cell answers."""
    net = topologies.shifted_wta(4, 1, "wrap")
    chip = program(net, RunSettings(mismatch_cv=0.0))
    channel, out = int(chip.layout.channels("reference")[1]), chip.layout.ids("outR")[1]
    chip.send(np.full(10, channel), np.full(10, 9_000))  # 9 ms: 360 steps of 25 µs, 9000.000000000002 µs in floats
    chip.wait_until(9_000)
    chip.wait_until(60_000)
    times, ids = chip.receive()
    assert out in ids and times[ids == out].min() >= 9_000


def test_sweep_on_the_virtual_board_gives_the_same_cases_as_on_the_model(tmp_path):
    for kind in ("model", "virtual"):
        cli.main(["sweep", "interpolator", "--coarse", "4", "--fine", "4", "--offset", "1", "--seed", "3",
                  "--chip", kind, "--json", str(tmp_path / f"{kind}.json")])
    model, virtual = (json.loads((tmp_path / f"{k}.json").read_text()) for k in ("model", "virtual"))
    assert (model["chip"], virtual["chip"]) == ("model", "virtual")
    assert virtual["cases"] == model["cases"], [(m, v) for m, v in zip(model["cases"], virtual["cases"]) if m != v]
    assert sum(c["signal_count"] > 0 for c in model["cases"]) >= 2  # the reference advanced: a case that matters


def test_a_board_that_stops_answering_is_noticed():
    board = VirtualBoard()
    chip = SamnaChip(board, module([board]), "virtual", settle_s=0.0)
    chip.apply(configuration.export_network(topologies.shifted_wta(4, 1, "wrap")))
    chip.wait_until(chip.now_us() + 300_000)
    chip.receive()  # answers while plugged in
    board.stopped = True
    with pytest.raises(BoardSilent, match="stopped answering"):
        for _ in range(int(4 * SILENT_S / 0.05)):
            chip.receive()
            chip.wait_until(chip.now_us() + 50_000)
    chip.close()


@pytest.mark.parametrize("args,message", [
    (["--chip", "dynapse2"], "samna, SynSense's DYNAP-SE2 runtime, is not importable"),
    (["--chip", "dynapse2:x"], "use model, virtual, dynapse2, dynapse2:INDEX"),
    (["--chip", "virtual", "--ideal-chip"], "runs on --chip model only"),
])
def test_a_chip_that_cannot_be_had_is_one_line_and_exit_2(args, message, capsys, monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "samna", None)
    with pytest.raises(SystemExit) as exit_:
        cli.main(["sweep", "wta", *args])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and message in err and err.count("\n") == 1


def test_board_check_counts_each_populations_answer_on_the_virtual_board(capsys):
    cli.main(["board", "check", "--chip", "virtual"])
    out = capsys.readouterr().out
    assert "virtual: every input's burst answered" in out
    fine = next(line for line in out.splitlines() if line.startswith("robot_fine:"))
    assert "signal 2" in fine and "cmpout 2" in fine  # the whole chain: the AND output and its relays


def test_board_record_writes_the_papers_sweep_as_a_recording_calibrate_reads(tmp_path):
    from spikearm.experiments import recordings

    cli.main(["board", "record", "--chip", "virtual", "--out", str(tmp_path / "board.txt")])
    cases = recordings.read(recordings.of_network(tmp_path / "board.txt", "interpolator"))
    assert [(s["robot_coarse"], s["robot_fine"]) for s, _ in cases] == [(c, f) for c in range(4) for f in range(4)]
    assert all(any(pop == "inR" for pop, _, _ in spikes) for _, spikes in cases)  # every case has its winner
    assert sum(any(pop == "signal" for pop, _, _ in spikes) for _, spikes in cases) >= 2


@pytest.mark.parametrize("argv", [["board", "list"], ["board", "check", "--chip", "dynapse2"]])
def test_board_commands_without_samna_are_one_line_and_exit_2(argv, capsys, monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "samna", None)
    with pytest.raises(SystemExit) as exit_:
        cli.main(argv)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "samna, SynSense's DYNAP-SE2 runtime, is not importable" in err
    assert err.count("\n") == 1


def test_a_bitfile_without_a_real_board_is_refused(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["sweep", "wta", "--chip", "virtual", "--bitfile", "Dynapse2Stack.bit"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "--bitfile Dynapse2Stack.bit loads a real board's FPGA" in err


def test_calibrate_record_makes_a_board_recording_and_compares_it(tmp_path, capsys):
    from spikearm.experiments import recordings

    own = tmp_path / "wta.txt"
    cli.main(["calibrate", "--record", "--chip", "virtual", "--recording", str(own), "--network", "wta"])
    out = capsys.readouterr().out
    assert f"wrote {own}: 4 cases" in out and "--network wta" in out
    cases = recordings.read(recordings.of_network(own, "wta"))
    assert [s for s, _ in cases] == [{"reference": i} for i in range(4)]
    assert all({pop for pop, _, _ in spikes} == {"outR", "inR"} for _, spikes in cases)  # each burst: its cells
    assert "wta.txt (held out):" in out and "of 4 cases" in out  # then compared with the model


@pytest.mark.parametrize("argv,message", [
    (["calibrate", "--record", "--chip", "virtual"], "--record writes the board's recording to --recording FILE"),
    (["calibrate", "--record", "--recording", "x.txt"], "this needs a board: --chip virtual"),
    (["calibrate", "--chip", "virtual"], "add --record and --recording FILE"),
])
def test_calibrate_on_a_board_without_what_it_needs_is_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(argv)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and message in err and err.count("\n") == 1


def test_board_apply_programs_a_board_with_an_exported_file_and_refuses_a_bad_one(tmp_path, capsys):
    cli.main(["export", "--out", str(tmp_path / "cfg.json")])  # the robust preset: 109 neurons
    cli.main(["board", "apply", str(tmp_path / "cfg.json"), "--chip", "virtual"])
    assert f"applied {tmp_path / 'cfg.json'} to virtual: 109 neurons on 1 chip(s)" in capsys.readouterr().out
    config = json.loads((tmp_path / "cfg.json").read_text())
    config["chips"][0]["cores"][0]["neurons"][1]["synapses"][0]["tag"] = 4096
    (tmp_path / "bad.json").write_text(json.dumps(config))
    with pytest.raises(SystemExit) as exit_:
        cli.main(["board", "apply", str(tmp_path / "bad.json"), "--chip", "virtual"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "chips[0].cores[0].neurons[1].synapses[0].tag" in err and "4096" in err
