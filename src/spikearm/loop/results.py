"""A closed-loop run: its traces, advances, per-joint metrics and (snn) the network's spikes."""

from dataclasses import dataclass, field

import numpy as np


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
    settings: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready: the controller, the run's settings and one metrics row per joint, whatever their number."""
        return {"controller": self.controller, "settings": dict(self.settings),
                "joints": [m.to_dict() for m in self.metrics]}

    def plot(self, ax=None):
        """The run's figure (`plots.loop_figure`), drawn on `ax` or a new figure; returns the figure."""
        from .. import plots
        return plots.loop_figure(self, ax)
