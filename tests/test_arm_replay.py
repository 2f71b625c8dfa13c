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
GOAL_MEAN_RMS_DEG = 1.0
"""The issue's goal: mean RMS error ≤ 1° per joint over its recordings."""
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
def recordings(tmp_path_factory):
    """{joint name: [(label, SR path, COUNT path)]} for joints J1–J4, every step size and rate."""
    kind, root = _source()
    if kind == "checkout":
        files = sorted(str(p.relative_to(root)) for p in (root / DATA).glob("joint_*/*.csv"))
    else:
        files = subprocess.run(["git", "--git-dir", str(root), "ls-tree", "-r", "--name-only", "HEAD", DATA],
                               capture_output=True, text=True, check=True).stdout.split()
    out, tmp = {}, tmp_path_factory.mktemp("arm")
    for name in files:
        parts = Path(name).parts
        if not parts[-2].startswith("joint_") or not parts[-1].startswith("SR_"):
            continue
        paths = []
        for f in (name, str(Path(name).with_name("COUNT_" + parts[-1][3:]))):
            if kind == "checkout":
                paths.append(root / f)
            else:
                dest = tmp / f.replace("/", "_")
                dest.write_bytes(subprocess.run(["git", "--git-dir", str(root), "show", f"HEAD:{f}"],
                                                capture_output=True, check=True).stdout)
                paths.append(dest)
        joint = "J" + parts[-2].split("_")[1]
        out.setdefault(joint, []).append((parts[-1][3:-4], *paths))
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
    assert np.mean([r[1] for r in rows]) <= GOAL_MEAN_RMS_DEG
    for label, rms, spread in rows:
        assert rms <= GOAL_MEAN_RMS_DEG + 2 * spread, (label, rms, spread)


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
