"""Monte Carlo yield: the share of mismatched chip instances on which a network gets every case
of its sweep right, per bias setting, computed on a Dask cluster (a local one by default).

Each (bias point, instance) is one task with its own seed, so the numbers do not depend on how
many workers run them, or in which order.
"""

import itertools
from dataclasses import dataclass

import numpy as np

from .. import loop
from ..chip.settings import RunSettings
from ..dynapse2 import biases, limits, mismatch
from ..network.redundancy import check_redundancy
from ..robot.joints import joint
from ..words import count
from . import cluster
from .calibrate_chip import calibrate_chip
from .intervals import wilson_ci95
from .sweeps import sweep_comparator, sweep_interpolator, sweep_wta
from .trajectories import random_trajectory
from .tune import tuning_trajectories

NETWORKS = ("wta", "comparator", "interpolator", "loop", "suite")
"""The networks a yield is measured on: the paper's (C = F = 4, offset 1); `loop` is the closed
loop's network driving J1, whose cases are the trajectories of LOOP_SUITE; `suite` drives each of
SUITE_JOINTS through SUITE_KINDS."""
LOOP_SUITE = tuning_trajectories(4)
"""The closed loop's cases: J1 (C = F = 4, offset 1, −60° … 60°) up through every cell, down, and
0-3-1-2; each must complete every point in order (loop metrics' `completed`)."""
LOOPS = ("loop", "suite")
"""The networks whose cases are closed-loop runs."""
SUITE_JOINTS = ("J1", "J2", "J3", "J4")
SUITE_KINDS = ("ascending", "descending", "turning", "random")
"""The closed-loop suite of a chip instance: each joint (C = F = 4, offset 1, −60° … 60°) up, down,
0-3-1-2 and a random SUITE_RANDOM_POINTS-point path drawn from the instance's seed, one run each."""
SUITE_RANDOM_POINTS = 6
REDUNDANT_ONLY = "redundancy {}: only the closed loop's network (loop, suite) has redundant units; use --redundancy 1"
CALIBRATED_ONLY = "--calibrated calibrates the closed loop's chips: use --network loop or suite"


def sweep_of(network: str, settings: RunSettings):
    """The paper's sweep of `network` (one of NETWORKS) on the instance `settings` makes."""
    if network == "wta":
        return sweep_wta(4, 1, "wrap", settings)
    if network == "comparator":
        return sweep_comparator(4, settings)
    if network == "interpolator":
        return sweep_interpolator(4, 4, 1, None, settings)
    raise ValueError(f"network {network!r}: use one of {', '.join(NETWORKS)}")


def suite_runs(network: str, seed: int) -> list:
    """(joint name, points) of each run of `network`'s closed-loop cases (`loop` or `suite`) on instance `seed`."""
    if network == "loop":
        return [("J1", points) for points in LOOP_SUITE]
    up, down, turning = tuning_trajectories(4)
    kinds = {"ascending": up, "descending": down, "turning": turning}
    return [(name, kinds.get(kind) or random_trajectory(seed * len(SUITE_JOINTS) + k, 4, SUITE_RANDOM_POINTS))
            for k, name in enumerate(SUITE_JOINTS) for kind in SUITE_KINDS]


def loop_suite_completed(settings: RunSettings, network: str = "loop", redundancy: int = 1,
                         calibrated: bool = False, until_failure: bool = False) -> list:
    """Per run of `network`'s closed-loop cases (suite_runs): did it complete on the instance `settings`
    makes, its AND units of `redundancy` copies (`calibrated`: one, the chip calibrated first by
    calibrate_chip — once per network: every suite joint's is the same, whatever its range; a failed
    calibration fails the runs)? Each run stops at its verdict (loop.run's `until_verdict`);
    `until_failure`: the cases after the first failed one are not run."""
    if calibrated and (redundancy != 1 or settings.biases):
        raise ValueError("a calibrated chip is the paper's network (redundancy 1) at the biases its calibration "
                         "sets: drop --redundancy and --bias")
    done, calibrations = [], {}
    for name, points in suite_runs(network, settings.seed):
        task = loop.JointTask(joint(name), points, 4, 4, 1, (-60.0, 60.0), redundancy=redundancy)
        if calibrated:
            network = (task.coarse, task.fine, task.offset, task.fine_threshold)
            if network not in calibrations:
                calibrations[network] = calibrate_chip(task, settings)
            if not calibrations[network].ok:
                done.append(False)
                if until_failure:
                    break
                continue
            task = calibrations[network].calibrated(task)
        done.append(loop.run([task], "snn", settings.seed, settings.mismatch_cv, dt_s=settings.dt_s,
                             biases=settings.biases, until_verdict=True).metrics[0].completed)
        if until_failure and not done[-1]:
            break
    return done


def wrong_cases(network: str, settings: RunSettings, redundancy: int = 1, calibrated: bool = False) -> int:
    """How many cases of `network`'s sweep (not a closed loop: loop_suite_completed) the instance gets
    wrong; `redundancy` and `calibrated` are the closed loop's, refused here."""
    if redundancy != 1 or calibrated:
        raise ValueError(REDUNDANT_ONLY.format(redundancy) if redundancy != 1 else CALIBRATED_ONLY)
    return sum(not case["as_expected"] for case in sweep_of(network, settings).cases)


@dataclass(frozen=True)
class BiasAxis:
    """One bias swept: parameter `name` of `core` at coarse value `coarse`, over `fines`."""

    core: int
    name: str
    coarse: int
    fines: tuple

    @staticmethod
    def parse(text: str) -> "BiasAxis":
        """`CORE:NAME=COARSE,FINE_LO:FINE_HI:STEP` (the fine range inclusive), e.g. `2:DESC_IGAIN_P=0,10:40:5`."""
        fix = (f"bias {text!r} must be CORE:NAME=COARSE,FINE_LO:FINE_HI:STEP, e.g. 2:DESC_IGAIN_P=0,10:40:5 "
               f"(or CORE:NAME=COARSE,FINE for one value)")
        try:
            where, value = text.split("=")
            core, name = where.split(":")
            coarse, fine = value.split(",")
            parts = [int(v) for v in fine.split(":")]
            core, coarse = int(core), int(coarse)
        except ValueError:
            raise ValueError(fix) from None
        if len(parts) == 1:
            parts = [parts[0], parts[0], 1]
        if len(parts) != 3 or parts[2] < 1 or parts[1] < parts[0]:
            raise ValueError(fix)
        biases.check_name(name)
        if not 0 <= core < limits.CORES_PER_CHIP * limits.MAX_CHIPS:
            last = limits.CORES_PER_CHIP * limits.MAX_CHIPS - 1
            raise ValueError(f"bias {text!r}: core {core} does not exist (0..{last})")
        fines = tuple(range(parts[0], parts[1] + 1, parts[2]))
        for f in (fines[0], fines[-1]):
            biases.BiasPair(coarse, f)  # a range outside the generator's is refused here
        return BiasAxis(core, name, coarse, fines)

    @property
    def label(self) -> str:
        return f"core {self.core} {self.name} ({self.coarse}, fine)"


def bias_points(axes) -> list:
    """Every combination of the axes' values, as ((core, name), (coarse, fine)) tuples."""
    return [tuple(((a.core, a.name), (a.coarse, f)) for a, f in zip(axes, fines))
            for fines in itertools.product(*(a.fines for a in axes))]


def instance_ok(network: str, point: tuple, seed: int, cv: float, redundancy: int = 1,
                calibrated: bool = False) -> bool:
    """Does chip instance `seed` (mismatch `cv`) get every case of `network` (its AND units of
    `redundancy` copies; `calibrated` first) right at bias `point`? A closed-loop suite stops at its
    first failed run."""
    settings = RunSettings(seed=seed, mismatch_cv=cv, biases=point)
    if network in LOOPS:
        return all(loop_suite_completed(settings, network, redundancy, calibrated, until_failure=True))
    return wrong_cases(network, settings, redundancy, calibrated) == 0


@dataclass(frozen=True)
class YieldResult:
    """Yield per bias point (share of instances with every case right) and the best point."""

    network: str
    axes: tuple
    instances: int
    mismatch_cv: float
    ok: np.ndarray  # (points, instances) bool
    points: list
    redundancy: int = 1
    calibrated: bool = False

    def to_dict(self) -> dict:
        rows = []
        for point, ok in zip(self.points, self.ok):
            lo, hi = wilson_ci95(int(ok.sum()), len(ok))
            rows.append({"biases": {f"{core}:{name}": list(pair) for (core, name), pair in point},
                         "yield": float(ok.mean()), "ci95": [lo, hi], "instances": len(ok)})
        best = max(rows, key=lambda r: (r["yield"], r["ci95"][0])) if rows else None
        return {"network": self.network, "redundancy": self.redundancy, "calibrated": self.calibrated,
                "mismatch_cv": self.mismatch_cv, "points": rows, "best": best}

    def summary(self) -> str:
        """A line per bias point: its yield and 95 % interval."""
        lines = []
        for row in self.to_dict()["points"]:
            where = ", ".join(f"{k}={tuple(v)}" for k, v in row["biases"].items()) or "the network's own biases"
            copies = f" with {count(self.redundancy, 'copy', 'copies')} per AND unit" if self.redundancy > 1 else ""
            copies += ", each chip calibrated" if self.calibrated else ""
            lines.append(f"{self.network}{copies}, {where}: yield {row['yield']:.3f} (95 % {row['ci95'][0]:.3f}–"
                         f"{row['ci95'][1]:.3f}) over {count(row['instances'], 'instance')}")
        return "\n".join(lines)


def run_yield(network, axes=(), instances=100, mismatch_cv=mismatch.DEFAULT_CV, scheduler="local", workers=None,
              progress=False, redundancy=1, calibrated=False) -> YieldResult:
    """The yield of `network` (closed loop: its AND units of `redundancy` copies; `calibrated`: the
    paper's network, each instance calibrated first, calibrate_chip) over the grid of
    `axes` (BiasAxis; none: its own biases), on `instances` chip instances (seeds 0 …) at
    `mismatch_cv`, on Dask (experiments.cluster):
    `scheduler` "local" starts a local cluster of `workers` processes (default: one per core), or
    give a running scheduler's address."""
    if network not in NETWORKS:
        raise ValueError(f"network {network!r}: use one of {', '.join(NETWORKS)}")
    if not isinstance(instances, int) or instances < 1:
        raise ValueError(f"instances {instances!r} must be an integer ≥ 1")
    mismatch.check_cv(mismatch_cv)
    cluster.check_scheduler(scheduler)
    check_redundancy(redundancy)
    if redundancy != 1 and network not in LOOPS:
        raise ValueError(REDUNDANT_ONLY.format(redundancy))
    if calibrated and (network not in LOOPS or redundancy != 1 or axes):
        raise ValueError(CALIBRATED_ONLY if network not in LOOPS else
                         "--calibrated calibrates the paper's network (redundancy 1) and sets its biases itself: "
                         "drop --bias, or give --redundancy 1")
    if len(axes) > 2:
        raise ValueError(f"{len(axes)} biases swept: a yield map sweeps one or two; fix the others in the network")
    points = bias_points(axes)
    calls = [(network, point, seed, mismatch_cv, redundancy, calibrated) for point in points
             for seed in range(instances)]
    ok = cluster.run_all(instance_ok, calls, scheduler, workers, f"yield {network}", progress)
    return YieldResult(network, tuple(axes), instances, mismatch_cv, np.array(ok, bool).reshape(len(points), instances),
                       points, redundancy, calibrated)


@dataclass(frozen=True)
class YieldCurves:
    """The yield of one network, one curve per redundancy (and one of calibrated chips), against
    mismatch CV (at its own biases) or, at one CV, against one bias `axis`: `yields[k][i]` is the
    YieldResult of redundancy `redundancies[k]` (calibrated: `calibrated[k]`) at `mismatch_cvs[i]`
    (over the axis's points if there is one)."""

    network: str
    redundancies: tuple
    mismatch_cvs: tuple
    yields: tuple
    axis: BiasAxis | None = None
    calibrated: tuple = ()

    def to_dict(self) -> dict:
        calibrated = self.calibrated or (False,) * len(self.redundancies)
        rows = [{"redundancy": k, "calibrated": c, "mismatch_cv": cv, **point}
                for k, c, curve in zip(self.redundancies, calibrated, self.yields)
                for cv, y in zip(self.mismatch_cvs, curve) for point in y.to_dict()["points"]]
        return {"network": self.network, "axis": None if self.axis is None else self.axis.label, "curves": rows}

    def summary(self) -> str:
        """A line per (redundancy, CV, bias point): its yield and 95 % interval."""
        return "\n".join(f"redundancy {r['redundancy']}{', calibrated' if r['calibrated'] else ''}, "
                         f"CV {r['mismatch_cv']:g}"
                         + "".join(f", {name}={tuple(v)}" for name, v in r["biases"].items())
                         + f": yield {r['yield']:.3f} (95 % {r['ci95'][0]:.3f}–{r['ci95'][1]:.3f}) over "
                         f"{count(r['instances'], 'instance')}" for r in self.to_dict()["curves"])


def yield_curves(network, redundancies, mismatch_cvs, instances=100, scheduler="local", workers=None,
                 progress=False, axis=None, calibrated=False) -> YieldCurves:
    """`run_yield` of `network` for each redundancy, at each mismatch CV (its own biases) or, with a
    bias `axis` (BiasAxis), at the one CV over the axis; `calibrated`: and of the paper's network on
    chips each calibrated first (at their own CVs; not along a bias)."""
    if not redundancies or not mismatch_cvs:
        raise ValueError("a yield curve needs at least one redundancy and one mismatch CV")
    if axis is not None and len(mismatch_cvs) != 1:
        raise ValueError("a yield against a bias runs at one mismatch CV: give one --mismatch, or drop --bias")
    for cv in mismatch_cvs:
        mismatch.check_cv(cv)
    for k in redundancies:
        if check_redundancy(k) != 1 and network not in LOOPS:
            raise ValueError(REDUNDANT_ONLY.format(k))
    axes = () if axis is None else (axis,)
    variants = [(k, False) for k in redundancies] + ([(1, True)] if calibrated else [])
    yields = tuple(tuple(run_yield(network, axes, instances, cv, scheduler, workers, progress, k, c)
                         for cv in mismatch_cvs) for k, c in variants)
    return YieldCurves(network, tuple(k for k, _ in variants), tuple(mismatch_cvs), yields, axis,
                       tuple(c for _, c in variants))
