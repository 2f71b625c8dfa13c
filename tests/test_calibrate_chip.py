"""Calibrating a chip from its answers to bursts (experiments.calibrate_chip, `spikearm calibrate-chip`):
the battery, the kicks it trims, and the paper's network completing on chips that fail untuned."""

import json
from dataclasses import replace

import numpy as np
import pytest

from spikearm import loop
from spikearm.chip.interface import ModelChip, Target, program
from spikearm.chip.settings import RunSettings
from spikearm.cli import main
from spikearm.dynapse2.table import table
from spikearm.experiments.calibrate_chip import GAP_S, battery, calibrate_chip, expected, measure, wrong
from spikearm.experiments.montecarlo import run_yield
from spikearm.experiments.tune import tuning_trajectories
from spikearm.network.topologies import kick_bits, with_kicks
from spikearm.robot.joints import joint

J1 = loop.JointTask(joint("J1"), (0, 3, 1, 2), 4, 4, 1, (-60.0, 60.0))
RUN = ["run", "--joint", "J1", "--trajectory", "0,3,1,2", "--range", "-60,60"]


def kick_of(chip_table, name):
    """Per neuron of `name`, the weight bits of its SHUNT synapses (entries × set bits of their masks)."""
    s = chip_table.neuron_slices[name]
    shunt = chip_table.dendrite == 3
    bits = chip_table.repeat * np.array([bin(int(m)).count("1") for m in chip_table.weight_mask])
    return [int(bits[shunt & (chip_table.post == n)].sum()) for n in range(s.start, s.stop)]


def test_kick_bits_move_weight_bits_between_masks_on_the_same_cam_slots():
    net = J1.network()
    assert kick_bits(net) == (16,) * 5  # ENTRIES spread over 16 one-bit entries
    before, after = table(net), table(with_kicks(net, (16, 12, 20, 40, 3)))
    assert np.array_equal(before.cam_entries(), after.cam_entries())
    assert kick_of(after, "cmpout") + kick_of(after, "signal") == [16, 12, 20, 40, 3]
    assert kick_of(before, "cmpout") + kick_of(before, "signal") == [16] * 5
    with pytest.raises(ValueError, match=r"must be 4 integers in 0\.\.64"):
        with_kicks(net, (16, 16, 16, 65, 16))
    with pytest.raises(ValueError, match="give 5 values"):
        with_kicks(net, (16, 16))


def test_nominal_kicks_are_the_same_chip_instance_and_other_kicks_change_the_run():
    """Seed 3, CV 0.2: the nominal kicks give the very same run; halving every coarse unit's kick
    lets a unit answer the robot alone, and the run requests points early."""
    same = loop.run([replace(J1, kick_bits=(16,) * 5)], "snn", 3, 0.2)
    plain = loop.run([J1], "snn", 3, 0.2)
    assert np.array_equal(same.spikes.ids, plain.spikes.ids) and np.array_equal(same.spikes.steps, plain.spikes.steps)
    weak = loop.run([replace(J1, kick_bits=(8, 8, 8, 8, 16))], "snn", 3, 0.2).metrics[0]
    assert plain.metrics[0].completed and not weak.completed and weak.premature_advances > 0


def test_the_battery_reads_the_and_truth_table_from_monitored_spikes():
    """Nominal chip at the authors' gain: exactly the probes with the robot in the reference's cell make
    that cell's unit answer, and `signal` answers exactly those at a fine threshold. At (0, 10) the
    kick is too weak: units answer the robot or the reference alone."""
    probes = battery(J1)
    assert len(probes) == 28 and len(set(probes)) == 28
    chip = program(J1.network(), RunSettings(0, 0.0))
    counts = measure(chip, J1, probes)
    assert np.array_equal(counts > 0, expected(J1, probes))
    assert expected(J1, probes)[:, -1].sum() == 8 and expected(J1, probes)[:, :-1].sum() == 16
    weak = replace(J1, comparator_shunt_gain=(0, 10))
    bad, tested = wrong(weak, probes, measure(program(weak.network(), RunSettings(0, 0.0)), weak, probes))
    assert bad[:-1].min() > 0 and tested[:-1].min() > 0


def test_a_chip_no_single_gain_fits_is_calibrated_by_its_kicks():
    """CV 0.3, seed 3: the units' windows do not overlap (cell 3's lies below cell 0's), so the
    core's gain alone leaves a unit wrong; the kicks make every tuning trajectory complete."""
    cal = calibrate_chip(J1, RunSettings(3, 0.3))
    assert cal.windows[3][1] < cal.windows[0][0] and cal.ok and cal.kick_bits[0] > 16 > cal.kick_bits[3]
    assert cal.bursts == 28 * 12 and cal.chip_time_s == pytest.approx(28 * 12 * GAP_S) and cal.chip_time_s < 60
    task = cal.calibrated(J1)
    for points in tuning_trajectories(4):
        run = replace(task, points=points, start_deg=None)
        assert loop.run([run], "snn", 3, 0.3).metrics[0].completed, points
    gain_only = [replace(task, points=p, start_deg=None, kick_bits=None) for p in tuning_trajectories(4)]
    assert not all(loop.run([run], "snn", 3, 0.3).metrics[0].completed for run in gain_only)


def test_calibrate_chip_then_run_completes_on_20_chips_where_the_paper_network_fails(tmp_path, capsys):
    """The acceptance: J1 0-3-1-2 at CV 0.2; every seed (from 0 up) on which the paper's network fails
    untuned, calibrated by the command line and run with its file, completes."""
    failing, seed = [], 0
    while len(failing) < 20:
        assert seed < 200, f"only {len(failing)} failing seeds below 200"
        main([*RUN, "--seed", str(seed), "--preset", "paper", "--json", str(tmp_path / "u.json")])
        if not json.loads((tmp_path / "u.json").read_text())["joints"][0]["completed"]:
            failing.append(seed)
        seed += 1
    capsys.readouterr()
    for s in failing:
        cal = tmp_path / f"cal{s}.json"
        main(["calibrate-chip", "--joint", "J1", "--seed", str(s), "--out", str(cal)])
        assert f"run with --calibrated {cal}" in capsys.readouterr().out
        main([*RUN, "--seed", str(s), "--calibrated", str(cal), "--json", str(tmp_path / "c.json")])
        out = json.loads((tmp_path / "c.json").read_text())
        assert out["joints"][0]["completed"], s
        assert out["settings"]["comparators"][0]["kick_bits"] == json.loads(cal.read_text())["kick_bits"]


def test_the_exported_calibration_answers_the_battery_as_the_simulated_one(tmp_path):
    """What is simulated is what is deployed: the calibrated network's configuration (its kicks in
    the CAM entries' masks), programmed on the model chip, answers every burst as the spec's chip."""
    cal = calibrate_chip(J1, RunSettings(3, 0.3))
    task = cal.calibrated(J1)
    main(["calibrate-chip", "--seed", "3", "--mismatch", "0.3", "--out", str(tmp_path / "cal.json")])
    main(["export", "--calibrated", str(tmp_path / "cal.json"), "--out", str(tmp_path / "config.json")])
    deployed = ModelChip(RunSettings(3, 0.3))
    deployed.apply(json.loads((tmp_path / "config.json").read_text()))
    probes = battery(task)
    simulated = measure(program(task.network(), RunSettings(3, 0.3)), task, probes)
    assert np.array_equal(measure(deployed, task, probes), simulated)
    assert not wrong(task, probes, simulated)[0].any()


def test_a_failed_paper_run_names_the_calibration_that_fixes_it(tmp_path, capsys):
    main([*RUN, "--seed", "8", "--preset", "paper"])
    fix = capsys.readouterr().out.strip().splitlines()[-1]
    assert fix.startswith("J1 did not complete: 1 point(s) requested before the joint was there (cells 2)")
    command = fix.split("Calibrate this chip: spikearm ")[1].split(", then")[0]
    assert command == ("calibrate-chip --joint J1 --range -60,60 --coarse 4 --fine 4 --offset 1 --seed 8 "
                       "--mismatch 0.2 --out cal.json") and fix.endswith("or run with --preset robust (the default)")
    out = tmp_path / "cal.json"
    main([*command.replace("cal.json", str(out)).split()])
    main([*RUN, "--seed", "8", "--calibrated", str(out)])
    assert "did not complete" not in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["--seed", "3"], "calibrates the chip of --chip model --seed 2 --mismatch 0.2, not this run's --chip model "
                      "--seed 3 --mismatch 0.2"),
    (["--seed", "2", "--coarse", "5", "--trajectory", "0,4"], "C = 4, F = 4, offset 1, fine threshold 1; this run's "
                                                              "J1 has C = 5"),
    (["--seed", "2", "--redundancy", "4"], "drop --memory, --comparator-shunt-gain and --redundancy"),
    (["--seed", "2", "--file", "docs/arm.toml"], "--calibrated runs one joint, not 4"),
])
def test_a_calibration_runs_only_on_its_own_chip_and_network(tmp_path, capsys, argv, message):
    cal = tmp_path / "cal.json"
    main(["calibrate-chip", "--seed", "2", "--out", str(cal)])
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        main([*RUN, *argv, "--calibrated", str(cal)])
    assert stop.value.code == 2 and message in capsys.readouterr().err


def test_a_missing_or_foreign_calibration_file_is_refused(tmp_path, capsys):
    (tmp_path / "other.json").write_text(json.dumps({"format": "spikearm-loop"}))
    for path, message in ((tmp_path / "none.json", "does not exist; write one with spikearm calibrate-chip"),
                          (tmp_path / "other.json", "is not a chip calibration")):
        with pytest.raises(SystemExit) as stop:
            main([*RUN, "--calibrated", str(path)])
        assert stop.value.code == 2 and message in capsys.readouterr().err


def test_calibrate_chip_on_the_virtual_board_reads_only_its_monitored_events():
    """The same battery through samna's calls (the virtual board, in real time) finds the model's
    answers on the same instance (a short scan: three gains)."""
    fines = (16, 22, 28)
    board = calibrate_chip(J1, RunSettings(2, 0.2), Target.parse("virtual"), fines)
    model = calibrate_chip(J1, RunSettings(2, 0.2), Target(), fines)
    assert board.chip == "virtual" and board.bad == model.bad and board.kick_bits == model.kick_bits and board.ok


def test_calibrated_chips_of_the_paper_network_complete_where_untuned_ones_do_not():
    """J1's loop suite at CV 0.3, 30 instances: calibrated, every one completed in the measurement
    (docs/robust.md: 1000 of 1000 on the 4-joint suite); untuned, 0.15 of the suite's. Floors: 25 of
    30 calibrated, at most 15 untuned."""
    calibrated = run_yield("loop", (), 30, 0.3, workers=2, calibrated=True)
    untuned = run_yield("loop", (), 30, 0.3, workers=2)
    assert int(calibrated.ok.sum()) >= 25 and int(untuned.ok.sum()) <= 15, (calibrated.ok.sum(), untuned.ok.sum())
    assert calibrated.to_dict()["calibrated"] and "each chip calibrated" in calibrated.summary()
