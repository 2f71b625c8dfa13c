"""A closed-loop run: its traces, advances, per-joint metrics and (snn) the network's spikes; the
settings it ran with; runs of one trajectory under several controllers."""

from dataclasses import dataclass, field

import numpy as np

from ..chip.settings import RunSettings
from .faults import NO_FAULTS, Faults
from .metrics import METRICS


@dataclass(frozen=True)
class LoopSettings(RunSettings):
    """RunSettings and what else a loop ran with: per memory on the chip its row (joint, source,
    points started), the faults injected, the robot link (`transport`, None: simulated joints),
    per joint the copies per AND unit (loop.JointTask.redundancy) and its comparator's SHUNT gain and
    kicks (loop.task.comparators)."""

    memories: tuple = ()
    faults: Faults = NO_FAULTS
    transport: str = None
    chip: str = "model"
    redundancy: tuple = ()
    comparators: tuple = ()
    turns: str = ""
    """How the joints took their turning points (Coupling.turns), "" without a signal to hold."""
    until_verdict: bool = False
    """The run stopped once every joint's `completed` was decided (a yield's run): its traces and
    the metrics other than `completed` cover the run up to there."""

    def to_dict(self) -> dict:
        """JSON-ready: seed, mismatch CV, time step (s), and only what is not the default."""
        out = {"seed": self.seed, "mismatch_cv": self.mismatch_cv, "dt_s": self.dt_s}
        if self.transport is not None:
            out["transport"] = self.transport
        if self.chip != "model":
            out["chip"] = self.chip
        if self.ideal_chip:
            out["ideal_chip"] = True
        if self.memories:
            out["memories"] = [dict(m) for m in self.memories]
        if self.faults.any:
            out["faults"] = self.faults.to_dict()
        if self.biases:
            out["biases"] = {f"{core}:{name}": list(pair) for (core, name), pair in dict(self.biases).items()}
        if self.turns:
            out["turns"] = self.turns
        if self.until_verdict:
            out["until_verdict"] = True
        if any(k != 1 for k in self.redundancy):
            out["redundancy"] = list(self.redundancy)
        if any(g is not None or k is not None for g, k in self.comparators):
            out["comparators"] = [{"comparator_shunt_gain": None if g is None else list(g),
                                   "kick_bits": None if k is None else list(k)} for g, k in self.comparators]
        return out


LATENCY_PARTS = ("position_in_ms", "events_out_ms", "chip_answer_ms", "reference_out_ms", "work_ms")
"""A tick's latency budget on a chip that answers on its own clock: reading the robot's position,
deciding and sending the chip's input events, receiving and reading the chip's answer, sending
the reference; `work_ms` is all of it (the tick's busy time)."""


@dataclass(frozen=True, eq=False)
class Latency:
    """Per tick of `tick_ms`, each part of LATENCY_PARTS (ms, shape (parts, ticks)); `answer_age_ms`
    per tick the age of the newest chip event read (its stamp to its reading, ms; NaN: none);
    `overruns` the ticks whose work ended after the next tick was due."""

    tick_ms: float
    parts_ms: np.ndarray
    answer_age_ms: np.ndarray
    overruns: int

    def to_dict(self) -> dict:
        """Median, 99th percentile and maximum of each part (ms), the ticks, the overruns."""
        def stats(v):
            v = v[np.isfinite(v)]
            return {"p50": float(np.median(v)), "p99": float(np.percentile(v, 99)), "max": float(v.max())} if v.size \
                else None
        out = {name: stats(self.parts_ms[k]) for k, name in enumerate(LATENCY_PARTS)}
        return {"tick_ms": self.tick_ms, "ticks": int(self.parts_ms.shape[1]), "overruns": self.overruns, **out,
                "answer_age_ms": stats(self.answer_age_ms)}

    def summary(self) -> str:
        work = self.to_dict()["work_ms"]
        if work is None:
            return "no ticks"
        margin = self.tick_ms / work["p99"] if work["p99"] > 0 else float("inf")
        return (f"ticks of {self.tick_ms:g} ms: work p99 {work['p99']:.2f} ms (max {work['max']:.2f}), "
                f"{margin:.0f}x margin, {self.overruns} overrun(s)")


def metrics_table(results) -> str:
    """One row per (controller, joint) of `results` (LoopResults) with the closed-loop metrics."""
    head = f"{'controller':10s} {'joint':5s} " + " ".join(f"{label:>13s}" for _, label in METRICS) + "  reached"
    rows = [head]
    for r in results:
        for m in r.metrics:
            cells = []
            for key, _ in METRICS:
                v = getattr(m, key)
                cells.append(f"{'-' if v is None else (f'{v:.3g}' if isinstance(v, float) else str(v)):>13s}")
            rows.append(f"{r.controller:10s} {m.joint:5s} " + " ".join(cells) + f"  {m.reached}"
                        + (f"  ({m.reason})" if not m.completed and m.reason else ""))
    return "\n".join(rows)


@dataclass(frozen=True, eq=False)
class LoopResult:
    """Traces sampled every 1 ms, shape (samples, joints); per joint its advances (times s,
    cells), status label and Metrics."""

    tasks: tuple
    controller: str
    t_s: np.ndarray
    angle_deg: np.ndarray
    command_cell: np.ndarray
    reference_cell: np.ndarray
    drive_V: np.ndarray  # PFM drive averaged over each sample
    advances: tuple
    status: tuple
    metrics: tuple
    spikes: object = None  # engine.SpikeRecord for snn
    chip: object = None
    settings: LoopSettings = field(default_factory=LoopSettings)
    latency: Latency | None = None  # on a chip with its own clock (a board)

    def to_dict(self) -> dict:
        """JSON-ready: the controller, the run's settings and one metrics row per joint, whatever their
        number; on a board the latency budget."""
        out = {"controller": self.controller, "settings": self.settings.to_dict(),
               "joints": [m.to_dict() for m in self.metrics]}
        return out | ({"latency": self.latency.to_dict()} if self.latency is not None else {})

    def summary(self) -> str:
        """The run's metrics table, a row per joint (and the latency budget on a board)."""
        return metrics_table([self]) + (f"\n{self.latency.summary()}" if self.latency is not None else "")


@dataclass(frozen=True, eq=False)
class Comparison:
    """Runs of the same tasks under several controllers."""

    runs: tuple

    def __post_init__(self):
        if not self.runs:
            raise ValueError("no results to compare: pass the runs of one trajectory, e.g. one per controller")
        other = [r.controller for r in self.runs if r.tasks != self.runs[0].tasks]
        if other:
            raise ValueError(f"the {', '.join(other)} run(s) followed other tasks than the {self.runs[0].controller} "
                             "run; side by side compares runs of the same tasks")

    def to_dict(self) -> dict:
        """Each controller's run (LoopResult.to_dict), by controller."""
        return {r.controller: r.to_dict() for r in self.runs}

    def summary(self) -> str:
        """The metrics table, a row per controller and joint."""
        return metrics_table(self.runs)
