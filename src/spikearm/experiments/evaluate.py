"""Every controller on many seeded random trajectories (each with a turning point) and, for `snn`,
on several chip instances: completion rate and the mean and 95 % interval of each metric."""

from dataclasses import dataclass, replace

import numpy as np

from .. import loop
from ..dynapse2 import mismatch
from ..loop.controllers import SIGNALLED
from ..loop.faults import NO_FAULTS
from ..loop.metrics import METRICS
from ..loop.run import turns_decided
from ..progress import bar
from ..robot import joints as J
from .intervals import bootstrap_ci95
from .trajectories import random_trajectory

SUMMARISED = tuple(key for key, _ in METRICS if key not in ("completed", "limit_violations"))
"""The metrics summarised per controller (completion_s over the completed runs only); `completed`
is the completion rate, limit violations are `spikearm robustness`'s count."""
RANGE_DEG = (-60.0, 60.0)
"""Each joint's range in the evaluation (inside every joint's limits)."""
CLAIM_STOPS_BEYOND_TURNS = 0.05
"""The paper's claim, as checked: `snn` "stops only at a change of direction or at the end of the
trajectory" — at most this many stops beyond turns and the end a run, on average — with a mean RMS
jerk below `direct`'s and `stepped`'s."""


def mean_and_ci95(values) -> dict:
    """Mean and 95 % bootstrap interval of the mean (intervals.bootstrap_ci95) of the values not None."""
    v = [x for x in values if x is not None]
    if not v:
        return {"mean": None, "ci95": [None, None]}
    return {"mean": float(np.mean(v)), "ci95": list(bootstrap_ci95(v))}


@dataclass(frozen=True)
class Evaluation:
    """Per controller, the Metrics of every run (snn: each trajectory on each chip instance; the
    others have no chip: each trajectory once)."""

    joints: tuple
    trajectories: int
    seeds: int
    runs: dict
    faults: dict = None
    """The faults injected (Faults.to_dict, without their seed), None for none."""
    stop_at_turns: bool = False
    """Coupling.stop_at_turns of the snn and lookahead runs (direct and stepped have no signal to hold)."""
    redundancy: int = 1
    """Copies per AND unit of the snn's network."""

    def controller_summary(self, controller) -> dict:
        runs = self.runs[controller]
        out = {"completion_rate": float(np.mean([m.completed for m in runs])), "runs": len(runs)}
        for key in SUMMARISED:
            out[key] = mean_and_ci95(getattr(m, key) for m in runs if m.completed or key != "completion_s")
        return out

    def to_dict(self) -> dict:
        controllers = {c: self.controller_summary(c) for c in self.runs}
        out = {"controllers": controllers, "claim": _claim(controllers),
               "trajectories": self.trajectories, "seeds": self.seeds, "joints": list(self.joints),
               "stop_at_turns": self.stop_at_turns, "redundancy": self.redundancy}
        if self.faults:
            out["faults"] = self.faults
        return out

    def summary(self) -> str:
        """A row per controller: completion rate and the mean [95 % interval] of each metric; what the
        brackets are, last."""
        rows = [f"{'controller':10s} {'done':>5s} " + " ".join(f"{k:>26s}" for k in SUMMARISED)]
        summary = self.to_dict()
        for c, row in summary["controllers"].items():
            cells = " ".join(f"{_interval(row[k]):>26s}" for k in SUMMARISED)
            rows.append(f"{c:10s} {row['completion_rate']:5.0%} {cells}")
        rows.append("mean [95 % bootstrap interval of the mean, within the values' range]")
        c = summary["claim"]
        ratio = ", ".join(f"{v:.2f} x {k}'s" for k, v in c["rms_jerk_over"].items() if v is not None) or "-"
        stops = "-" if c["stops_beyond_turns_per_run"] is None else f"{c['stops_beyond_turns_per_run']:.3g}"
        rows.append(f"the paper's claim (snn stops only at turns and the end, ≤ {c['limit']:g} stops beyond them a "
                    f"run, smoother than direct and stepped): {'holds' if c['holds'] else 'does not hold'} — "
                    f"{stops} stops beyond turns a run, RMS jerk {ratio}")
        return "\n".join(rows)


def _claim(controllers) -> dict:
    """The paper's smoothness claim (CLAIM_STOPS_BEYOND_TURNS) on the controllers' summaries: each
    part's value and whether it holds."""
    snn = controllers["snn"]
    stops, jerk = snn["stops_beyond_turns"]["mean"], snn["rms_jerk_deg_s3"]["mean"]
    than = {c: controllers[c]["rms_jerk_deg_s3"]["mean"] for c in ("direct", "stepped")}
    holds = stops is not None and stops <= CLAIM_STOPS_BEYOND_TURNS and all(
        jerk is not None and v is not None and jerk < v for v in than.values())
    return {"stops_beyond_turns_per_run": stops, "limit": CLAIM_STOPS_BEYOND_TURNS,
            "rms_jerk_over": {c: None if v is None or jerk is None else jerk / v for c, v in than.items()},
            "holds": bool(holds)}


def _interval(v) -> str:
    return "-" if v["mean"] is None else f"{v['mean']:.3g} [{v['ci95'][0]:.3g}, {v['ci95'][1]:.3g}]"


def evaluate(joints=("J1",), trajectories=20, seeds=4, cells=(4, 4, 1), tuned=False, first_seed=1,
             mismatch_cv=mismatch.DEFAULT_CV, progress=False, faults=NO_FAULTS, coupling=loop.Coupling(),
             redundancy=1) -> Evaluation:
    """`trajectories` random trajectories per joint (seeded by their index), its range split into
    `cells` = (C, F, offset), under every controller;
    snn on chip instances first_seed … first_seed + seeds − 1 (`tuned`: each instance's comparator
    SHUNT gain tuned first, experiments.tune); `faults` injected into every run, their draws seeded
    by the trajectory and the chip instance (0 for the controllers without a chip); every run on
    `coupling` (the tuning on its own); snn's AND units of `redundancy` copies."""
    mismatch.check_cv(mismatch_cv)
    if trajectories < 1 or seeds < 1:
        raise ValueError(f"trajectories {trajectories} and seeds {seeds} must be ≥ 1")
    coupling = turns_decided(coupling, "snn", faults)
    from .tune import tune_comparator_shunt

    names = tuple(J.joint(n).name for n in joints)
    runs = {c: [] for c in loop.CONTROLLERS}
    runs_bar = bar(total=len(names) * trajectories * (seeds + len(loop.CONTROLLERS) - 1), desc="evaluate", unit="run",
                    show=progress)
    for name in names:
        base = loop.JointTask(J.JOINTS[name], (0,), *cells, RANGE_DEG, redundancy=redundancy)
        chips = [(seed, tune_comparator_shunt([base], seed, mismatch_cv, progress=progress)[0] if tuned else None)
                 for seed in range(first_seed, first_seed + seeds)]
        for k in range(trajectories):
            task = replace(base, points=random_trajectory(k, base.coarse), start_deg=None)
            for controller in loop.CONTROLLERS:
                if controller != "snn":
                    drawn = replace(faults, seed=k * 1000)
                    own = coupling if controller in SIGNALLED else replace(coupling, stop_at_turns=False)
                    runs[controller].append(loop.run([task], controller, coupling=own, faults=drawn).metrics[0])
                    runs_bar.update()
                    continue
                for seed, tuning in chips:
                    t = task if tuning is None else tuning.tuned(task)
                    drawn = replace(faults, seed=k * 1000 + seed)
                    runs["snn"].append(loop.run([t], "snn", seed, mismatch_cv, coupling, faults=drawn).metrics[0])
                    runs_bar.update()
    runs_bar.close()
    injected = {k: v for k, v in faults.to_dict().items() if k != "seed"} if faults.any else None
    return Evaluation(names, trajectories, seeds, runs, injected, coupling.stop_at_turns, redundancy)
