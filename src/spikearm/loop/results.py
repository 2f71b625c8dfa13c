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
    points started), the faults injected, the robot link (`transport`, None: simulated joints)."""

    memories: tuple = ()
    faults: Faults = NO_FAULTS
    transport: str = None

    def to_dict(self) -> dict:
        """JSON-ready: seed, mismatch CV, time step (s), and only what is not the default."""
        out = {"seed": self.seed, "mismatch_cv": self.mismatch_cv, "dt_s": self.dt_s}
        if self.transport is not None:
            out["transport"] = self.transport
        if self.ideal_chip:
            out["ideal_chip"] = True
        if self.memories:
            out["memories"] = [dict(m) for m in self.memories]
        if self.faults.any:
            out["faults"] = self.faults.to_dict()
        if self.biases:
            out["biases"] = {f"{core}:{name}": list(pair) for (core, name), pair in dict(self.biases).items()}
        return out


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

    def to_dict(self) -> dict:
        """JSON-ready: the controller, the run's settings and one metrics row per joint, whatever their number."""
        return {"controller": self.controller, "settings": self.settings.to_dict(),
                "joints": [m.to_dict() for m in self.metrics]}

    def summary(self) -> str:
        """The run's metrics table, a row per joint."""
        return metrics_table([self])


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
