"""`spikearm evaluate`: every controller on seeded random trajectories, snn on several chip instances."""

import json

import numpy as np
import pytest

from spikearm import loop
from spikearm.cli import main
from spikearm.experiments import evaluate as E
from spikearm.experiments.intervals import bootstrap_ci95
from spikearm.experiments.trajectories import MAX_POINTS, MIN_POINTS, random_trajectory


def test_random_trajectories_turn_and_never_repeat_a_point():
    for k in range(200):
        pts = random_trajectory(k, 4)
        steps = np.sign(np.diff(pts))
        assert MIN_POINTS <= len(pts) <= MAX_POINTS and np.all(steps != 0)
        assert np.any(steps[1:] != steps[:-1]), pts
    assert random_trajectory(3, 4) == random_trajectory(3, 4)


def test_mean_and_ci95_is_the_mean_and_its_bootstrap_interval():
    s = E.mean_and_ci95([1.0, 2.0, 3.0, None])
    assert s["mean"] == pytest.approx(2.0)
    assert s["ci95"] == pytest.approx(list(bootstrap_ci95([1.0, 2.0, 3.0])))
    assert E.mean_and_ci95([None]) == {"mean": None, "ci95": [None, None]}


@pytest.fixture(scope="module")
def evaluation():
    return E.evaluate(("J1",), trajectories=8, seeds=2, mismatch_cv=0.0)


def test_every_controller_runs_every_trajectory_snn_on_each_chip(evaluation):
    assert {c: len(r) for c, r in evaluation.runs.items()} == {"snn": 16, "lookahead": 8, "direct": 8, "stepped": 8}
    assert [m.trajectory for m in evaluation.runs["snn"][::2]] == [m.trajectory for m in evaluation.runs["direct"]]


SNN_COST_S = 0.75
"""On a nominal chip snn completes within this of `lookahead` (measured on these 8, turning points
taken from rest: 0.002–0.004 s on six, 0.13 and 0.49 s on two, where the joint stands at a turn
before the output AND answers the same burst again)."""


def test_on_a_nominal_chip_snn_is_its_exact_policy(evaluation):
    """No mismatch: the spiking interpolator does what `lookahead` computes — both complete every
    trajectory (measured 8 of 8, snn on both chip instances), with the same stops, none beyond a
    turn, and as fast."""
    snn, exact = evaluation.runs["snn"], evaluation.runs["lookahead"]
    assert all(m.completed for m in snn + exact), [(m.trajectory, m.reason) for m in snn + exact if not m.completed]
    for s, e in zip(snn[::2], exact):
        assert s.stops == e.stops and s.stops_beyond_turns == 0, (s, e)
        assert abs(s.completion_s - e.completion_s) < SNN_COST_S, (s, e)


def test_cli_writes_the_issue_json_and_the_figure(tmp_path, capsys):
    out, png = tmp_path / "e.json", tmp_path / "e.png"
    main(["evaluate", "--trajectories", "2", "--seeds", "1", "--mismatch", "0", "--json", str(out), "--plot", str(png)])
    lines = capsys.readouterr().out.rstrip().splitlines()
    assert lines[-2] == "mean [95 % bootstrap interval of the mean, within the values' range]"  # what brackets are
    claim = json.loads(out.read_text())["claim"]
    assert lines[-1].startswith("the paper's claim (snn stops only at turns and the end, ≤ 0.05 stops beyond them a "
                                "run, smoother than direct and stepped): ")
    assert claim["stops_beyond_turns_per_run"] == 0 and claim["limit"] == 0.05
    assert claim["holds"] == (claim["rms_jerk_over"]["direct"] < 1 and claim["rms_jerk_over"]["stepped"] < 1)
    assert ("holds —" if claim["holds"] else "does not hold —") in lines[-1]
    data = json.loads(out.read_text())
    assert data["trajectories"] == 2 and data["seeds"] == 1 and list(data["controllers"]) == list(loop.CONTROLLERS)
    for row in data["controllers"].values():
        assert row["completion_rate"] == 1.0 and row["runs"] == 2, row  # measured: every controller 2 of 2
        for key in E.SUMMARISED:
            assert set(row[key]) == {"mean", "ci95"} and len(row[key]["ci95"]) == 2
            assert row[key]["ci95"][0] <= row[key]["mean"] <= row[key]["ci95"][1], (key, row[key])
    snn, exact = data["controllers"]["snn"], data["controllers"]["lookahead"]
    # the same 2 trajectories: measured 0.49 s and 0.003 s slower
    assert abs(snn["completion_s"]["mean"] - exact["completion_s"]["mean"]) < SNN_COST_S
    assert snn["stops"]["mean"] == exact["stops"]["mean"] and snn["stops_beyond_turns"]["mean"] == 0
    assert png.stat().st_size > 10_000


def test_snn_is_far_smoother_than_direct(evaluation):
    """RMS jerk, trajectory by trajectory, snn / direct on these 8 (J1, nominal chip): 0.17–0.21,
    since snn reverses from rest at the turns by default and `direct` at speed (docs/robot.md)."""
    ratios = [s.rms_jerk_deg_s3 / d.rms_jerk_deg_s3
              for s, d in zip(evaluation.runs["snn"][::2], evaluation.runs["direct"])]
    assert evaluation.stop_at_turns is True
    assert np.mean(ratios) < 0.5 and np.max(ratios) < 0.6, ratios


def test_cli_stops_at_each_turn_by_default_and_reverses_at_speed_when_asked(tmp_path):
    argv = ["evaluate", "--trajectories", "1", "--seeds", "1", "--mismatch", "0", "--json"]
    main([*argv, str(tmp_path / "e.json")])
    main([*argv, str(tmp_path / "fast.json"), "--reverse-at-speed"])
    data, fast = (json.loads((tmp_path / f).read_text()) for f in ("e.json", "fast.json"))
    snn, direct = data["controllers"]["snn"], data["controllers"]["direct"]
    turns = int(np.sum(np.diff(np.sign(np.diff(random_trajectory(0, 4)))) != 0))
    assert data["stop_at_turns"] is True and snn["completion_rate"] == 1.0
    assert snn["stops"]["mean"] == turns + 1 and snn["stops_beyond_turns"]["mean"] == 0  # at each turn and the end
    assert direct["stops"]["mean"] == 1 and snn["rms_jerk_deg_s3"]["mean"] < 0.6 * direct["rms_jerk_deg_s3"]["mean"]
    at_speed = fast["controllers"]["snn"]
    assert fast["stop_at_turns"] is False and at_speed["stops"]["mean"] == 1  # only at the end
    assert at_speed["completion_s"]["mean"] < snn["completion_s"]["mean"]
