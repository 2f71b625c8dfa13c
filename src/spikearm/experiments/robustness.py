"""A robustness campaign: many random trajectories on many chip instances, per fault level, on a
Dask cluster; what completed in order, what broke a limit, what stopped (with its reason) and what
did not end by itself. An interrupted campaign keeps the runs finished so far and resumes."""

import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from .. import loop
from ..dynapse2 import mismatch
from ..loop.faults import Faults
from ..loop.metrics import RECORD_DT_S
from ..robot.joints import joint as joint_named
from . import cluster
from .intervals import wilson_ci95
from .trajectories import random_trajectory

STOPPED = ("stalled", "no feedback", "encoder stuck")
"""Statuses of a run that ended early and cleanly, with its reason."""


@dataclass(frozen=True)
class Campaign:
    """What every run of a campaign shares: the joint and its cells, the chip's mismatch, tuning."""

    joint: str = "J1"
    coarse: int = 4
    fine: int = 4
    offset: int = 1
    range_deg: tuple = (-60.0, 60.0)
    mismatch_cv: float = mismatch.DEFAULT_CV
    tuned: bool = False
    redundancy: int = 1  # copies per AND unit (loop.JointTask.redundancy)

    def task(self, points, shunt_gain=None) -> loop.JointTask:
        return loop.JointTask(joint_named(self.joint), points, self.coarse, self.fine, self.offset, self.range_deg,
                              comparator_shunt_gain=shunt_gain, redundancy=self.redundancy)


def tune_instance(campaign: Campaign, seed: int):
    """The comparator SHUNT gain `spikearm tune` finds for chip instance `seed`, or None."""
    from .tune import tune_comparator_shunt, tuning_trajectories

    (result,) = tune_comparator_shunt([campaign.task(tuning_trajectories(campaign.coarse)[0])], seed,
                                      campaign.mismatch_cv)
    return result.chosen


def one_run(campaign: Campaign, k: int, seed: int, faults: Faults, shunt_gain) -> dict:
    """Trajectory `k` on chip instance `seed` under `faults` (their draws seeded by k and seed)."""
    task = campaign.task(random_trajectory(k, campaign.coarse), shunt_gain)
    coupling = loop.Coupling()
    max_s = coupling.max_s(len(task.points), task.coarse)
    r = loop.run([task], "snn", seed, campaign.mismatch_cv, coupling, faults=replace(faults, seed=k * 1000 + seed),
                 max_s=max_s)
    m = r.metrics[0]
    return {"trajectory": k, "seed": seed, "points": list(task.points), "completed": m.completed,
            "status": m.status, "reason": m.reason, "limit_violations": m.limit_violations,
            "premature_advances": m.premature_advances, "ended_s": float(r.t_s[-1]), "max_s": max_s}


def level_outcomes(runs: list) -> dict:
    """The campaign's figures over `runs` (one_run's records). A stall without a reason is one its
    traces do not bear out (loop.metrics); a hang, a run that did not end by its own rule — still
    running, or stopped by its time cap (`max_s`, within the traces' last samples) rather than
    `settle_s` after it completed or stopped."""
    n, done = len(runs), sum(r["completed"] for r in runs)
    return {"runs": n, "completion_rate": done / n if n else 0.0, "ci95": list(wilson_ci95(done, n)),
            "limit_violations": sum(r["limit_violations"] for r in runs),
            "premature_advances": sum(r["premature_advances"] > 0 for r in runs),
            "stalls": sum(r["status"] in STOPPED for r in runs),
            "stalls_without_reason": sum(r["status"] in STOPPED and not r["reason"] for r in runs),
            "hangs": sum(r["status"] == "timeout" or r["ended_s"] > r["max_s"] - 2 * RECORD_DT_S for r in runs)}


class Checkpoint:
    """Finished runs kept one JSON line each (after a line naming the campaign), so a stopped
    campaign resumes where it was; a file of another campaign is refused."""

    def __init__(self, path, header: dict):
        self.path = Path(path) if path else None
        self.done = {}
        if not self.path:
            return
        text = self.path.read_text() if self.path.exists() else ""
        if not text.endswith("\n"):  # stopped while a line was written: drop that line
            text = text[:text.rfind("\n") + 1]
        if not text:
            text = json.dumps({"campaign": header}) + "\n"
        self.path.write_text(text)
        lines = text.splitlines()
        first = json.loads(lines[0]) if lines else {}
        if first.get("campaign") != header:
            raise ValueError(f"{self.path} holds the runs of another campaign; delete it, or write this one's "
                             f"results elsewhere")
        for line in lines[1:]:
            row = json.loads(line)
            self.done[tuple(row["key"])] = row["run"]

    def keep(self, key, run):
        self.done[tuple(key)] = run
        if self.path:
            with self.path.open("a") as f:
                f.write(json.dumps({"key": list(key), "run": run}) + "\n")
                f.flush()

    def remove(self):
        if self.path and self.path.exists():
            self.path.unlink()


def run_campaign(levels, trajectories=100, seeds=4, campaign=Campaign(), scheduler="local", workers=None,
                 progress=False, checkpoint=None) -> "CampaignReport":
    """Every trajectory on every chip instance (seeds 0 …) per fault level (Faults); the figures per
    level, and for the first at the top level. `checkpoint`: a file to keep finished runs in."""
    levels = list(levels)
    if not levels:
        raise ValueError("a campaign needs at least one fault level (Faults(); --faults '' for none)")
    for name, v in (("trajectories", trajectories), ("seeds", seeds)):
        if not isinstance(v, int) or v < 1:
            raise ValueError(f"{name} {v!r} must be an integer ≥ 1")
    mismatch.check_cv(campaign.mismatch_cv)
    cluster.check_scheduler(scheduler)
    campaign.task(random_trajectory(0, campaign.coarse))  # a bad joint, range or cell count is refused here
    header = json.loads(json.dumps({"campaign": asdict(campaign), "levels": [lv.to_dict() for lv in levels],
                                    "trajectories": trajectories, "seeds": seeds}))
    kept = Checkpoint(checkpoint, header)
    gains = {s: None for s in range(seeds)}
    if campaign.tuned and campaign.mismatch_cv > 0:
        todo = [s for s in range(seeds) if ("tune", s) not in kept.done]
        cluster.run_all(tune_instance, [(campaign, s) for s in todo], scheduler, workers, "tune", progress,
                        lambda i, g: kept.keep(("tune", todo[i]), g))
        gains = {s: kept.done[("tune", s)] for s in range(seeds)}
    keys = [(lv, k, s) for lv in range(len(levels)) for k in range(trajectories) for s in range(seeds)]
    todo = [key for key in keys if key not in kept.done]
    calls = [(campaign, k, s, levels[lv], gains[s]) for lv, k, s in todo]
    cluster.run_all(one_run, calls, scheduler, workers, "robustness", progress,
                    lambda i, run: kept.keep(todo[i], run))
    per_level = [{"faults": lv.to_dict(), **level_outcomes([kept.done[(i, k, s)] for k in range(trajectories)
                                                     for s in range(seeds)])} for i, lv in enumerate(levels)]
    failures = [r for r in (kept.done[key] for key in keys if key[0] == 0) if not r["completed"]][:20]
    return CampaignReport(campaign, trajectories, seeds, tuple(per_level), tuple(failures))


@dataclass(frozen=True)
class CampaignReport:
    """A campaign's figures per fault level (`summary`'s of its runs) and the first level's
    failed runs (at most 20, one_run's records)."""

    campaign: Campaign
    trajectories: int
    seeds: int
    levels: tuple
    failures: tuple

    def to_dict(self) -> dict:
        """JSON-ready: the campaign, the first level's figures at the top level (every level's
        under `levels` when there are several), the first level's failures."""
        c = self.campaign
        out = {"trajectories": self.trajectories, "seeds": self.seeds, "joint": c.joint, "mismatch_cv": c.mismatch_cv,
               "tuned": c.tuned, "redundancy": c.redundancy, **self.levels[0]}
        if len(self.levels) > 1:
            out["levels"] = list(self.levels)
        out["failures"] = list(self.failures)
        return out

    def summary(self) -> str:
        """A line per fault level: completion rate (95 % interval), limit violations, premature
        advances, stopped runs, hangs."""
        lines = []
        for level in self.levels:
            text = ",".join(f"{k}={v}" for k, v in level["faults"].items() if v not in (0, 0.0, None) and k != "seed")
            lines.append(f"{text or 'no faults':40s} completed {level['completion_rate']:.1%} "
                         f"(95 % {level['ci95'][0]:.1%}-{level['ci95'][1]:.1%}) of {level['runs']}; limit violations "
                         f"{level['limit_violations']}, premature {level['premature_advances']}, stopped "
                         f"{level['stalls']}, hangs {level['hangs']}")
        return "\n".join(lines)


SWEEPS = {"loss": ("loss", (0.0, 0.01, 0.02, 0.05, 0.1, 0.2)), "spurious": ("spurious_hz", (0.0, 1.0, 2.0, 5.0, 10.0))}
"""The standard fault sweeps: event loss 0–20 %, spurious events 0–10 Hz per input."""


def swept(base: Faults, sweep: str) -> list:
    """`base` at each value of the standard `sweep` (a key of SWEEPS)."""
    if sweep not in SWEEPS:
        raise ValueError(f"sweep {sweep!r}: use one of {', '.join(SWEEPS)}")
    name, values = SWEEPS[sweep]
    return [replace(base, **{name: v}) for v in values]
