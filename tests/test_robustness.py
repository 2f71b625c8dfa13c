"""A robustness campaign on a real Dask cluster: figures per fault level, and a stopped campaign
resumes from the runs it kept."""

import json

import pytest

from spikearm.experiments.robustness import Campaign, run_campaign
from spikearm.experiments.trajectories import random_trajectory
from spikearm.loop.faults import Faults

NOMINAL = Campaign(mismatch_cv=0.0)


def test_random_trajectories_turn_never_repeat_a_point_and_are_the_same_every_time():
    for k in range(50):
        p = random_trajectory(k, 4)
        assert 3 <= len(p) <= 6 and all(0 <= c < 4 for c in p) and all(a != b for a, b in zip(p, p[1:]))
        steps = [b > a for a, b in zip(p, p[1:])]
        assert len(set(steps)) == 2  # at least one turn
        assert random_trajectory(k, 4) == p


def test_levels_are_reported_each_and_every_run_ends_cleanly():
    report = run_campaign([Faults(), Faults(loss=1.0)], trajectories=2, seeds=1, campaign=NOMINAL, workers=1).to_dict()
    clean, deaf = report["levels"]
    assert report["completion_rate"] == clean["completion_rate"] == 1.0 and clean["runs"] == 2
    assert deaf["completion_rate"] == 0.0 and deaf["stalls"] == 2 and deaf["stalls_without_reason"] == 0
    for level in (clean, deaf):
        assert level["limit_violations"] == 0 and level["hangs"] == 0
    assert [f["status"] for f in report["failures"]] == []  # the first level's failures


def test_a_stopped_campaign_resumes_from_the_runs_it_kept(tmp_path):
    path = tmp_path / "r.json.runs.jsonl"
    first = run_campaign([Faults(loss=0.02)], trajectories=3, seeds=1, campaign=NOMINAL, workers=1, checkpoint=path)
    header, *runs = path.read_text().splitlines()
    assert len(runs) == 3
    path.write_text("\n".join([header, runs[0], runs[2]]) + "\n" + runs[1][:20])  # stopped while writing a line
    again = run_campaign([Faults(loss=0.02)], trajectories=3, seeds=1, campaign=NOMINAL, workers=1, checkpoint=path)
    assert again == first
    lines = path.read_text().splitlines()
    assert len(lines) == 4 and all(json.loads(line) for line in lines)  # the broken line gave way to the run again
    with pytest.raises(ValueError, match="holds the runs of another campaign"):
        run_campaign([Faults(loss=0.05)], trajectories=3, seeds=1, campaign=NOMINAL, workers=1, checkpoint=path)


def test_the_cli_writes_the_report_and_drops_its_checkpoint(tmp_path):
    from spikearm.cli import main

    out = tmp_path / "r.json"
    main(["robustness", "--trajectories", "2", "--seeds", "1", "--mismatch", "0", "--faults", "loss=0.02",
          "--workers", "1", "--json", str(out)])
    report = json.loads(out.read_text())
    assert report["runs"] == 2 and report["faults"]["loss"] == 0.02 and "levels" not in report
    assert not (tmp_path / "r.json.runs.jsonl").exists()
