"""Redundant AND units: k copies per unit wired all-to-all at 1/k strength, `signal` their vote."""

import json

import numpy as np
import pytest

from spikearm import loop, trajectory_file
from spikearm.cli import main
from spikearm.dynapse2.table import ChipLimitError
from spikearm.experiments.montecarlo import yield_curves
from spikearm.hardware import capacity
from spikearm.hardware.placement import Board, place
from spikearm.network.redundancy import redundant
from spikearm.network.topologies import COMPARATORS, RELAY_CORE, VOTED, joint_network
from spikearm.robot.joints import joint


def drive(network, population):
    """The CAM weight bits neuron 0 of `population` receives (entries × set bits of their masks,
    summed over the source's neurons), by (source population, dendrite)."""
    out = {}
    for c in network.connections:
        if c.target != population:
            continue
        n = int(np.sum(c.pairs[:, 1] == 0)) * c.repeat * bin(c.weight_mask).count("1")
        key = (c.source, c.dendrite)
        out[key] = out.get(key, 0) + n
    return out


@pytest.mark.parametrize("k", [2, 4])
def test_each_copy_gets_the_same_drive_as_the_single_unit_and_every_copy_of_the_unit_before(k):
    one, many = joint_network(4, 4, 1), joint_network(4, 4, 1, redundancy=k)
    sizes = {p.name: p.size for p in many.populations}
    for name in COMPARATORS:
        copies = f"{name}_and" if name in VOTED else name
        assert sizes[copies] == k * one.population(name).size
        assert drive(many, copies) == drive(one, name), name
    # a voted unit's copies feed one vote neuron per unit, from every copy, on the relay core
    for name in VOTED:
        assert sizes[name] == one.population(name).size and many.population(name).core == RELAY_CORE
        vote = [c for c in many.connections if c.target == name]
        assert len(vote) == 1 and vote[0].dendrite == "AMPA"
        assert sorted(map(tuple, vote[0].pairs)) == [(u * k + a, u) for u in range(sizes[name]) for a in range(k)]
    # what a vote drives, it drives as the single unit did: out_inA from cmpout, the host from signal
    assert drive(many, "out_inA")[("cmpout", "NMDA")] == drive(one, "out_inA")[("cmpout", "NMDA")]
    # inputs stay as they were: the host drives the same channels
    assert [p.name for p in many.inputs] == [p.name for p in one.inputs]


def test_copies_of_one_unit_connect_to_every_copy_of_the_next_and_not_across_units():
    net = redundant(joint_network(4, 4, 1), 2, ["cmprobp", "cmpout"])
    c = next(c for c in net.connections if c.source == "cmprobp" and c.target == "cmpout")
    assert sorted(map(tuple, c.pairs)) == [(2 * u + a, 2 * u + b) for u in range(4) for a in range(2) for b in range(2)]


def test_a_redundancy_whose_strength_does_not_divide_is_refused():
    with pytest.raises(ValueError, match="redundancy 3: use one of 1, 2, 4 copies per unit"):
        joint_network(4, 4, 1, redundancy=3)
    with pytest.raises(ValueError, match="only neurons"):
        redundant(joint_network(4, 4, 1), 2, ["reference"])
    with pytest.raises(ValueError, match="redundancy 0"):
        loop.JointTask(joint("J1"), (0, 1), redundancy=0)


def test_cli_refuses_a_redundancy_it_cannot_build(capsys):
    for argv in (["run", "--trajectory", "0,1"], ["capacity"], ["export", "--out", "x.json"]):
        with pytest.raises(SystemExit) as code:
            main([*argv, "--redundancy", "3"])
        assert code.value.code == 2 and "'3' is not one of '1', '2', '4'" in capsys.readouterr().err
    for argv, said in ((["--network", "loop", "--redundancy", "1,3"], "redundancy 3: use one of 1, 2, 4"),
                       (["--network", "wta", "--redundancy", "2"], "only the closed loop's network"),
                       (["--network", "loop", "--redundancy", "1,x"], "must be copies per AND unit, e.g. 4 or 1,4"),
                       (["--network", "loop", "--mismatch", "0.1,1.5"], "mismatch CV 1.5 is out of range"),
                       (["--network", "loop", "--mismatch", "0.1,0.2", "--bias", "2:DESC_IGAIN_P=0,20"],
                        "drop a --bias or a CV")):
        with pytest.raises(SystemExit) as code:
            main(["yield", "--instances", "1", *argv])
        err = capsys.readouterr().err
        assert code.value.code == 2 and err.count("\n") == 1 and said in err, err


@pytest.mark.parametrize("k", [2, 4])
def test_on_the_nominal_chip_the_redundant_loop_moves_as_the_single_one(k):
    """CV 0: every copy answers alike, so the joint is driven exactly as with one unit each."""
    task = loop.JointTask(joint("J1"), (0, 3, 1, 2), range_deg=(-60.0, 60.0))
    one = loop.run([task], "snn", seed=0, mismatch_cv=0.0)
    many = loop.run([loop.JointTask(joint("J1"), (0, 3, 1, 2), range_deg=(-60.0, 60.0), redundancy=k)], "snn",
                    seed=0, mismatch_cv=0.0)
    assert many.metrics[0].completed and one.metrics[0].completed
    assert np.allclose(many.advances[0][0], one.advances[0][0], atol=0.01)
    counts = many.spikes.counts(many.chip.n_neurons)
    copies = counts[many.chip.neuron_slices["signal_and"]]  # the output AND's copies
    assert len(copies) == k and copies.min() == copies.max() > 0  # every copy answers every point
    assert counts[many.chip.neuron_slices["signal"]].sum() > 0


def test_a_copy_fires_once_an_answer_so_one_copy_cannot_pass_a_vote():
    """CV 0.3, seed 54, J1 up through every cell, 4 copies per AND unit. At the authors' refractory
    period on the comparator core (SOIF_REFR_N (2, 250), 0.66 ms) copies fire bursts of spikes, and
    cell 2 is requested before the joint is there; at the robust preset's
    (parameters.REDUNDANT_REFRACTORY, ≈ 5.6 ms) no copy fires twice within 2 ms, and the run completes."""
    task = loop.JointTask(joint("J1"), (0, 1, 2, 3), range_deg=(-60.0, 60.0), redundancy=4)
    authors = (((2, "SOIF_REFR_N"), (2, 250)),)
    runs = {name: loop.run([task], "snn", seed=54, mismatch_cv=0.3, biases=b) for name, b in
            (("robust", ()), ("authors", authors))}

    def fastest_repeat_s(run):
        """The shortest interval between two spikes of one copy of a voted unit (s)."""
        gaps = []
        for name in ("cmpout_and", "signal_and"):
            for i in range(run.chip.neuron_slices[name].start, run.chip.neuron_slices[name].stop):
                t = run.spikes.of([i]).times_s
                gaps.extend(np.diff(t))
        return min(gaps)

    assert runs["robust"].metrics[0].completed and fastest_repeat_s(runs["robust"]) > 2e-3
    assert not runs["authors"].metrics[0].completed and fastest_repeat_s(runs["authors"]) < 1e-3
    assert "requested before the joint was there (cells 2)" in runs["authors"].metrics[0].reason


@pytest.mark.parametrize("k, small, large", [(1, (23, 53), (7, 16)), (2, (11, 31), (3, 9)), (4, (5, 18), (1, 5))])
def test_the_redundant_networks_fit_the_board_as_the_capacity_table_says(k, small, large):
    """docs/model.md's capacity table: joints of C = 4 × F = 4 and of C = 16 × F = 8 that fit one
    chip and a 4-chip board, with the monitor's tags."""
    for (coarse, fine), (one, four) in (((4, 4), small), ((16, 8), large)):
        assert [capacity.largest("joints", coarse, fine, 1, chips, redundancy=k) for chips in (1, 4)] == [one, four]
    with pytest.raises(ChipLimitError, match="neurons"):  # one more than fits is refused, naming the limit
        place(capacity.network(16, 8, large[0] + 1, redundancy=k), Board(1))


def test_untuned_chips_complete_the_loop_with_redundant_and_units_where_the_papers_network_fails():
    """J1's suite (up, down, 0-3-1-2: montecarlo.LOOP_SUITE), 40 untuned instances (seeds 0-39) at
    CV 0.2 and 0.3, through `spikearm yield` on two workers. Measured at CV 0.2: the paper's network
    (one neuron per unit, the authors' SHUNT gain) completes it on 17, the robust preset (4 copies per
    AND unit, coarse and output votes, parameters.REDUNDANT_SHUNT_GAIN[4], REDUNDANT_REFRACTORY) on
    40; at CV 0.3 the robust preset on 194 of seeds 0-199 (40 of these 40). Floors: ≥ 37 and ≤ 26 at
    CV 0.2, ≥ 35 at CV 0.3, each 3 standard deviations of a 40-instance count inside the measured rate."""
    curves = yield_curves("loop", (1, 4), (0.2, 0.3), 40, workers=2)
    (paper, _), (robust, robust_cv03) = ([int(y.ok.sum()) for y in curve] for curve in curves.yields)
    assert robust >= 37 and paper <= 26 and robust_cv03 >= 35, (paper, robust, robust_cv03)
    rows = curves.to_dict()["curves"]
    assert [(r["redundancy"], r["mismatch_cv"], r["instances"]) for r in rows] == [
        (1, 0.2, 40), (1, 0.3, 40), (4, 0.2, 40), (4, 0.3, 40)]


def test_the_commands_run_the_robust_preset_and_a_failed_paper_run_says_how_to_fix_it(tmp_path, capsys):
    """Seed 8, CV 0.2, J1 0-3-1-2: the paper's network requests cell 2 before the joint is there;
    the default (robust) network completes on the same chip instance."""
    argv = ["run", "--joint", "J1", "--trajectory", "0,3,1,2", "--range", "-60,60", "--seed", "8"]
    main([*argv, "--preset", "paper", "--json", str(tmp_path / "paper.json")])
    out = capsys.readouterr().out
    paper = json.loads((tmp_path / "paper.json").read_text())
    assert not paper["joints"][0]["completed"] and "redundancy" not in paper["settings"]
    fix = out.strip().splitlines()[-1]
    assert fix.startswith("J1 did not complete: 1 point(s) requested before the joint was there (cells 2)")
    assert ("spikearm calibrate-chip --joint J1 --range -60,60 --coarse 4 --fine 4 --offset 1 --seed 8 --mismatch 0.2"
            in fix and fix.endswith("or run with --preset robust (the default)"))
    main([*argv, "--json", str(tmp_path / "robust.json")])
    robust = json.loads((tmp_path / "robust.json").read_text())
    assert robust["joints"][0]["completed"] and robust["settings"]["redundancy"] == [4]
    assert "did not complete" not in capsys.readouterr().out


def test_a_trajectory_file_sets_the_redundancy_per_joint_or_takes_the_commands(tmp_path):
    path = tmp_path / "arm.toml"
    path.write_text('[defaults]\nredundancy = 2\n\n[[joint]]\nname = "J1"\npoints = [0, 1]\n\n'
                    '[[joint]]\nname = "J2"\nredundancy = 1\npoints = [1, 0]\n')
    assert [t.redundancy for t in trajectory_file.load(path, redundancy=4)] == [2, 1]
    path.write_text('[[joint]]\nname = "J1"\npoints = [0, 1]\n')
    assert [t.redundancy for t in trajectory_file.load(path, redundancy=4)] == [4]
    path.write_text('[[joint]]\nname = "J1"\nredundancy = 3\npoints = [0, 1]\n')
    with pytest.raises(ValueError, match="redundancy 3: use one of 1, 2, 4"):
        trajectory_file.load(path)


def test_a_run_from_a_memory_keeps_one_neuron_per_unit_unless_told(tmp_path):
    """parameters.MEMORY_PRESETS: the votes miss the memory-driven comparators' sparse answers (on
    the nominal chip 4 copies stall at the robust SHUNT gain), so memory runs keep the paper's units."""
    main(["memory", "learn", "--trajectory", "0,3,1,2", "--out", str(tmp_path / "m.json")])
    run = ["run", "--joint", "J1", "--memory", str(tmp_path / "m.json"), "--mismatch", "0", "--json"]
    main([*run, str(tmp_path / "default.json")])
    main([*run, str(tmp_path / "four.json"), "--redundancy", "4"])
    default, four = (json.loads((tmp_path / f"{name}.json").read_text()) for name in ("default", "four"))
    assert "redundancy" not in default["settings"] and default["joints"][0]["completed"]
    assert four["settings"]["redundancy"] == [4] and not four["joints"][0]["completed"]


def test_the_studies_run_the_preset_they_are_given(tmp_path):
    """`evaluate` and `robustness` build their own runs: robust by default, the paper's on request."""
    for preset, k in (("robust", 4), ("paper", 1)):
        main(["evaluate", "--trajectories", "1", "--seeds", "1", "--mismatch", "0", "--preset", preset,
              "--json", str(tmp_path / f"e_{preset}.json")])
        report = json.loads((tmp_path / f"e_{preset}.json").read_text())
        assert report["redundancy"] == k and report["controllers"]["snn"]["completion_rate"] == 1.0
    main(["robustness", "--trajectories", "1", "--seeds", "1", "--mismatch", "0", "--workers", "1",
          "--json", str(tmp_path / "r.json")])
    campaign = json.loads((tmp_path / "r.json").read_text())
    assert campaign["redundancy"] == 4 and campaign["completion_rate"] == 1.0
