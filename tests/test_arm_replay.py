"""The joint model against the real arm: the lab's single-joint recordings (RTC-research-group/ED-Scorbot,
Accuracy-Precision_Tests) replayed into the model, the model's angles against the encoder counters.

The recordings are read at run time from a copy of that repository (a checkout or a bare git
directory) named by $ED_SCORBOT_REPO, or the fetched mirror; without one these tests skip."""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from spikearm.cli import main
from spikearm.experiments import arm_replay as R
from spikearm.robot.joints import JOINTS

MIRROR = Path("/work/.mirror/RTC-research-group+ED-Scorbot/repo")
DATA = "Accuracy-Precision_Tests/utils/accuracy_and_precision_test_data"
REPEATS = 4
"""Each recording runs its 0 → ±40° → 0 motion this many times."""


def _source():
    root = Path(os.environ.get("ED_SCORBOT_REPO", MIRROR))
    if (root / DATA).is_dir():
        return ("checkout", root)
    if (root / "HEAD").is_file():
        return ("git", root)
    pytest.skip(f"no copy of RTC-research-group/ED-Scorbot at {root} (set ED_SCORBOT_REPO to one)")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """The lab's accuracy_and_precision_test_data folder: joint_1..4 (single-joint runs) and a
    folder per multi-joint trajectory, each with SR_*.csv and COUNT_*.csv."""
    kind, root = _source()
    if kind == "checkout":
        return root / DATA
    out = tmp_path_factory.mktemp("arm") / "data"
    files = subprocess.run(["git", "--git-dir", str(root), "ls-tree", "-r", "--name-only", "HEAD", DATA],
                           capture_output=True, text=True, check=True).stdout.split()
    for name in files:
        if name.endswith(".csv"):
            dest = out / Path(name).relative_to(DATA)
            dest.parent.mkdir(parents=True, exist_ok=True)
            dest.write_bytes(subprocess.run(["git", "--git-dir", str(root), "show", f"HEAD:{name}"],
                                            capture_output=True, check=True).stdout)
    return out


@pytest.fixture(scope="module")
def recordings(dataset):
    """{joint name: [(label, SR path, COUNT path)]} for joints J1–J4, every step size and rate."""
    out = {}
    for sr in sorted(dataset.glob("joint_*/SR_*.csv")):
        joint = "J" + sr.parent.name.split("_")[1]
        out.setdefault(joint, []).append((sr.stem[3:], sr, sr.with_name("COUNT_" + sr.name[3:])))
    return out


def repetition_spread_deg(recording, name) -> float:
    """How far the arm's repetitions of one motion differ from their mean (RMS, deg): the best a
    model without the arm's run-to-run variation can track it."""
    angle = recording.angle_deg(JOINTS[name], R.REPLAY_JOINTS.index(name))
    n = (len(angle) - 1) // REPEATS
    reps = np.stack([angle[k * n:(k + 1) * n] for k in range(REPEATS)])
    return float(np.sqrt(np.mean((reps - reps.mean(axis=0)) ** 2)))


@pytest.mark.parametrize("name", ["J1", "J2", "J3", "J4"])
def test_the_joint_model_tracks_the_real_arm(recordings, name):
    """Every recording of the joint (1–10° steps every 0.25–1 s): mean RMS error ≤ 1°, and on each
    recording within 1° plus twice the spread of the arm's own repetitions."""
    rows = []
    for label, sr, count in recordings[name]:
        rec = R.Recording.read(sr, count)
        e = R.replay(rec, [name]).errors()[name]
        rows.append((label, e["rms_error_deg"], repetition_spread_deg(rec, name)))
    print("\n" + "\n".join(f"{name} {lb}: model RMS {rms:.2f}°, arm's repetition spread {sp:.2f}°"
                           for lb, rms, sp in rows))
    assert len(rows) == 15
    assert np.mean([r[1] for r in rows]) <= R.GOAL_RMS_DEG
    for label, rms, spread in rows:
        assert rms <= R.GOAL_RMS_DEG + 2 * spread, (label, rms, spread)


def test_cli_writes_the_errors_and_the_figure(recordings, tmp_path):
    label, sr, count = recordings["J1"][0]
    out, png = tmp_path / "r.json", tmp_path / "r.png"
    main(["arm-replay", "--references", str(sr), "--counters", str(count), "--joints", "J1,J4",
          "--json", str(out), "--plot", str(png)])
    data = json.loads(out.read_text())
    assert set(data["joints"]) == {"J1", "J4"}
    assert 0 < data["joints"]["J1"]["rms_error_deg"] <= data["joints"]["J1"]["max_error_deg"]
    assert png.stat().st_size > 10_000


def test_bad_files_are_one_line(tmp_path, capsys):
    bad = tmp_path / "SR.csv"
    bad.write_text("m1,m2,m3,m4,m5,m6,timestamp\n1,2,3,4,5,6,0\n1,2,3,4,5,6,1\n")
    with pytest.raises(SystemExit):
        main(["arm-replay", "--references", str(bad), "--counters", str(bad)])
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is not a references (SR) file" in err


MULTI_JOINT_BOUND_DEG = {"J1": R.GOAL_RMS_DEG, "J2": 1.5, "J3": 2.4, "J4": R.GOAL_RMS_DEG}
"""Mean RMS error over the multi-joint recordings (validation, never fitted) the model keeps within:
the goal on J1 and J4 (measured 0.73°, 0.46°); J2 and J3 miss it (1.18°, 1.85°), bounded here."""


@pytest.fixture(scope="module")
def replayed(dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "d.json"
    main(["arm-replay", "--dataset", str(dataset), "--json", str(out), "--plot", str(out.with_suffix(".png"))])
    return json.loads(out.read_text()), out.with_suffix(".png")


def test_the_dataset_replay_reports_fitted_held_out_and_multi_joint_apart(replayed):
    """Every recording of the lab's dataset: 15 single-joint ones per joint (9 fitted, 6 held out),
    22 multi-joint ones replayed on J1–J4 together (4 squares, 3 lemniscates, at 0.1–1 s a point)."""
    data, png = replayed
    groups = [r["group"] for r in data["recordings"]]
    assert (groups.count("fitted"), groups.count("held out"), groups.count("multi-joint")) == (36, 24, 22)
    for name, means in data["mean_rms_error_deg"].items():
        assert means["fitted"] <= R.GOAL_RMS_DEG and means["held out"] <= R.GOAL_RMS_DEG, (name, means)
        assert means["multi-joint"] <= MULTI_JOINT_BOUND_DEG[name], (name, means)
    assert png.stat().st_size > 10_000


@pytest.mark.xfail(strict=True, reason="the goal of ≤ 1° on multi-joint motion is not met on J2 and J3 (1.18°, "
                                       "1.85°): the arm stops short of the model at large poses (docs/robot.md)")
def test_every_joint_meets_the_goal_on_multi_joint_motion(replayed):
    means = replayed[0]["mean_rms_error_deg"]
    assert all(m["multi-joint"] <= R.GOAL_RMS_DEG for m in means.values()), means


def test_a_folder_without_recordings_or_with_a_stray_name_is_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["arm-replay", "--dataset", str(tmp_path)])
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no SR_*.csv with its COUNT_*.csv" in err
    (tmp_path / "joint_1").mkdir()
    for name in ("SR_mine.csv", "COUNT_mine.csv"):
        (tmp_path / "joint_1" / name).write_text("m1,m2,m3,m4,elapsed_1,elapsed_2,exec_time\n0,0,0,0,0,0,0\n")
    with pytest.raises(SystemExit):
        main(["arm-replay", "--dataset", str(tmp_path)])
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "SR_mine.csv: a single-joint recording is named" in err, err
