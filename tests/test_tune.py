"""Tuning a chip instance's comparator SHUNT gain in closed loop, and what it buys on other joints."""

import json
import re
from pathlib import Path

import pytest

from spikearm import loop, trajectory_file
from spikearm.cli import main
from spikearm.experiments.tune import tune_comparator_shunt, tuning_trajectories

from test_tune_held_out import SCAN, stops_allowed, task


def test_tuning_trajectories_cover_both_directions_and_a_turn():
    assert tuning_trajectories(4) == ((0, 1, 2, 3), (3, 2, 1, 0), (0, 3, 1, 2))
    assert tuning_trajectories(2) == ((0, 1), (1, 0), (0, 1, 0))
    assert [stops_allowed(p) for p in tuning_trajectories(4)] == [1, 1, 3]


def test_joints_run_together_are_tuned_together_each_on_its_own_chip():
    """Seed 1, CV 0.2, J1 and J2 in one composed network (each joint on its own chip): each gets its
    own scan (they differ), and with their settings both complete trajectories they were not tuned
    on. (That the setting buys completions the authors' misses is measured over instances in
    test_a_tuned_instance_completes_other_joints_and_trajectories.)"""
    tasks = [task(n, (0, 1, 2, 3)) for n in ("J1", "J2")]
    results = tune_comparator_shunt(tasks, 1, 0.2, SCAN)
    assert [r.task.joint.name for r in results] == ["J1", "J2"] and results[0].completed != results[1].completed
    assert results[1].chosen is not None
    held = [task("J1", (3, 0, 2, 1)), task("J2", (1, 3, 0, 2))]
    tuned = loop.run([r.tuned(t) for r, t in zip(results, held)], "snn", 1, 0.2).metrics
    assert all(m.completed and m.reached == list(t.points) for m, t in zip(tuned, held)), tuned


def test_tune_cli_writes_the_scan_and_run_takes_its_choice(tmp_path):
    """Instance 1 fails another joint's run with the authors' setting; the tuned setting completes it."""
    out = tmp_path / "tune.json"
    main(["tune", "--seed", "1", "--range", "-60,60", "--json", str(out)])
    scan = json.loads(out.read_text())
    assert scan["parameter"] == "DESC_IGAIN_P" and len(scan["scan"]) == 31
    coarse, fine = scan["chosen"]
    assert all(next(r for r in scan["scan"] if r["bias"] == [coarse, fine])["completed"])
    readme = (Path(__file__).parent.parent / "README.md").read_text()
    shown = re.search(r"--seed 1 --comparator-shunt-gain (\d+),(\d+)", readme)  # the README's line after this tune
    assert shown and [int(v) for v in shown.groups()] == [coarse, fine], (shown and shown.groups(), coarse, fine)
    t = task("J3", (1, 3, 0, 2))
    assert not loop.run([t], "snn", seed=1, mismatch_cv=0.2).metrics[0].completed
    run_json = tmp_path / "run.json"
    main(["run", "--joint", "J3", "--trajectory", "1,3,0,2", "--range", "-60,60", "--seed", "1",
          "--comparator-shunt-gain", f"{coarse},{fine}", "--json", str(run_json)])
    assert json.loads(run_json.read_text())["joints"][0]["completed"]


@pytest.mark.parametrize("value,message", [("0,x", "must be a bias pair COARSE,FINE"),
                                           ("0,300", "fine value 300 is out of range")])
def test_a_bad_shunt_gain_is_one_line(capsys, value, message):
    with pytest.raises(SystemExit) as code:
        main(["run", "--trajectory", "0,1", "--comparator-shunt-gain", value])
    assert code.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def test_a_trajectory_file_sets_each_joints_shunt_gain(tmp_path):
    path = tmp_path / "arm.toml"
    path.write_text('[[joint]]\nname = "J1"\npoints = [0, 1]\ncomparator_shunt_gain = [0, 18]\n'
                    '[[joint]]\nname = "J2"\npoints = [1, 0]\n')
    j1, j2 = trajectory_file.load(path)
    assert j1.comparator_shunt_gain == (0, 18) and j2.comparator_shunt_gain is None
    path.write_text('[[joint]]\nname = "J1"\npoints = [0, 1]\ncomparator_shunt_gain = [0]\n')
    with pytest.raises(ValueError, match="must be a bias pair"):
        trajectory_file.load(path)
