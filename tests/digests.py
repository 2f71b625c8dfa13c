"""Digests of the spike trains and metrics of reference runs: the paper's three sweeps (nominal
and seed 3 at CV 0.2), the closed-loop runs of the paper's network (at the default coupling, and
0,3,1,2 reversing at speed) and four of the robust preset's. `python tests/digests.py --write`
records them (tests/data/behaviour_digests.json); test_digests.py checks that the code still
reproduces them bit for bit — a guard for changes that must not change behaviour (restructuring,
speed-ups)."""

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
FILE = HERE / "data" / "behaviour_digests.json"


def _hash(*arrays_or_objects) -> str:
    h = hashlib.sha256()
    for a in arrays_or_objects:
        if isinstance(a, np.ndarray):
            h.update(np.ascontiguousarray(a).tobytes())
        else:
            h.update(json.dumps(a, sort_keys=True).encode())
    return h.hexdigest()[:16]


def spikes_digest(record) -> str:
    return _hash(np.asarray(record.steps, np.int64), np.asarray(record.ids, np.int64))


def sweeps():
    from spikearm.chip.settings import RunSettings
    from spikearm.experiments.sweeps import (
        sweep_comparator,
        sweep_interpolator,
        sweep_wta,
    )

    out = {}
    for label, settings in (("nominal", RunSettings(seed=0, mismatch_cv=0.0)), ("seed3", RunSettings(seed=3))):
        for name, result in (("wta", sweep_wta(4, 1, settings=settings)),
                             ("comparator", sweep_comparator(4, settings=settings)),
                             ("interpolator", sweep_interpolator(4, 4, 1, settings=settings))):
            measured = [{k: v for k, v in c.items() if k not in ("expected", "as_expected")} for c in result.cases]
            out[f"sweep_{name}_{label}"] = {"spikes": spikes_digest(result.record), "cases": _hash(measured)}
    return out


def loop_metrics(result) -> list:
    return [m if isinstance(m, dict) else m.to_dict() for m in result.metrics]


def loops():
    from dataclasses import replace

    from spikearm import loop, trajectory_file
    from spikearm.network.parameters import PRESETS
    from spikearm.robot.joints import JOINTS

    out = {}
    for pts in ((0, 1, 2, 3), (0, 3, 1, 2)):
        task = loop.JointTask(JOINTS["J1"], pts, range_deg=(-60.0, 60.0))
        for controller in loop.CONTROLLERS:
            r = loop.run([task], controller, seed=0, mismatch_cv=0.0)
            d = {"metrics": _hash(loop_metrics(r)), "angle": _hash(np.asarray(r.angle_deg))}
            if r.spikes is not None:
                d["spikes"] = spikes_digest(r.spikes)
            out[f"loop_J1_{''.join(map(str, pts))}_{controller}"] = d
        robust = replace(task, redundancy=PRESETS["robust"])  # the commands' default network
        for seed, cv in ((0, 0.0), (3, 0.2)):
            r = loop.run([robust], "snn", seed=seed, mismatch_cv=cv)
            out[f"loop_J1_{''.join(map(str, pts))}_snn_robust_seed{seed}_cv{cv:g}"] = {
                "metrics": _hash(loop_metrics(r)), "angle": _hash(np.asarray(r.angle_deg)),
                "spikes": spikes_digest(r.spikes)}
    r = loop.run([task], "snn", seed=0, mismatch_cv=0.0, coupling=loop.Coupling(stop_at_turns=False))
    out["loop_J1_0312_snn_at_speed"] = {"metrics": _hash(loop_metrics(r)), "angle": _hash(np.asarray(r.angle_deg)),
                                        "spikes": spikes_digest(r.spikes)}
    r = loop.run(trajectory_file.load(HERE.parent / "docs" / "arm.toml"), "snn", seed=0, mismatch_cv=0.0)
    out["loop_arm_toml_snn"] = {"metrics": _hash(loop_metrics(r)), "angle": _hash(np.asarray(r.angle_deg)),
                                "spikes": spikes_digest(r.spikes)}
    return out


def remote():
    sys.path.insert(0, str(HERE))
    from spikearm import loop
    from spikearm.robot.joints import JOINTS
    from spikearm.scorbot.remote import run_remote

    from lockstep_robot import LockstepRobot

    task = loop.JointTask(JOINTS["J1"], (0, 1, 2, 3), range_deg=(-60.0, 60.0))
    r = run_remote(task, LockstepRobot(JOINTS["J1"]), seed=0, mismatch_cv=0.0, paced=False)
    return {"remote_lockstep_J1_0123": {"metrics": _hash(loop_metrics(r)), "angle": _hash(np.asarray(r.angle_deg)),
                                        "spikes": spikes_digest(r.spikes)}}


def all_digests() -> dict:
    return {**sweeps(), **loops(), **remote()}


if __name__ == "__main__":
    digests = all_digests()
    if "--write" in sys.argv:
        FILE.write_text(json.dumps(digests, indent=1, sort_keys=True) + "\n")
    print(json.dumps(digests, indent=1, sort_keys=True))
