"""The real-chip recordings against the model: the chip's raster above the model's replay, and
how alike they are per recording (the calibration report)."""

import numpy as np

from ..experiments.calibrate import CalibrationReport
from ..experiments.recordings import ReplayComparison
from .base import OUTPUTS, case_width_in, colours, figure, output_spikes, raster, register
from .sweeps import CASE_LEAD_MS, case_axis, grid, stack


def _short(population):
    for long, short in (("reference", "ref"), ("robot_coarse", "rob c"), ("robot_fine", "rob f"), ("robot", "rob")):
        population = population.replace(long, short)
    return population


@register(ReplayComparison)
def recording_raster(comparison, ax=None):
    """The chip's recording above the model's replay of it: one row per neuron of the recording's
    populations, cases side by side, each from CASE_LEAD_MS before its first input spike. Drawn on
    `ax` (two axes: chip, model), or a new figure; returns the figure."""
    rec, s = comparison.recording, comparison.settings
    sizes = {p.name: p.size for p in rec.network.populations}
    rows = [(p, sizes[p]) for p in rec.real]
    title = (f"{comparison.label} — {'fitted' if rec.fitted else 'held out'}; model seed {s.seed}, "
             f"mismatch CV {s.mismatch_cv:g}{'; ideal chip (CAM beyond 64)' if rec.ideal_chip else ''}")
    chip_cases, model_cases = comparison.recorded, comparison.replayed
    sizes = [size for _, size in rows]
    starts, ticks, row = stack(sizes)
    row_of = {(name, i): first + i for (name, size), first in zip(rows, starts) for i in range(size)}
    last = max([0.0] + [t for cases in (chip_cases, model_cases) for _, spikes in cases for *_, t in spikes])
    window_ms = max(20.0, np.ceil(last / 10) * 10 + 5)
    n = len(chip_cases)
    fig, axes = figure(ax, (2, 1), "a recording raster", (case_width_in(n, 130, 0.8), 2 * (1.6 + 0.16 * row)), 130,
                       sharex=True)
    cmap = colours()
    colour = {name: cmap(g % 20) for g, (name, _) in enumerate(rows)}
    for ax, cases, who in zip(axes, (chip_cases, model_cases), ("chip (recorded)", "model (replayed)")):
        for k, (stimulus, spikes) in enumerate(cases):
            x0 = k * window_ms
            if spikes:
                pops, idx, t = zip(*spikes)
                raster(ax, x0 + CASE_LEAD_MS + np.array(t), [row_of[(p, i)] for p, i in zip(pops, idx)],
                       [colour[p] for p in pops])
                out = [k for k, p in enumerate(pops) if p in OUTPUTS]
                output_spikes(ax, x0 + CASE_LEAD_MS + np.array(t)[out], [row_of[(pops[k], idx[k])] for k in out])
            if who.startswith("chip"):
                label = "\n".join(f"{_short(p)} {i}" for p, i in stimulus.items())
                ax.text(x0 + window_ms / 2, row + 0.2, label, ha="center", va="bottom", fontsize=5)
        grid(ax, n, window_ms, sizes, ticks, [name for name, _ in rows])
        ax.set_ylim(-0.8, row + (2.6 if who.startswith("chip") else 0.5))
        ax.set_ylabel(who, fontsize=8)
    case_axis(axes[1], n, window_ms, "its first input spike")
    axes[0].set_title(title, fontsize=9)
    return fig


@register(CalibrationReport)
def calibration_figure(report, ax=None):
    """Per recording, the share of its cases in which the model's responding neurons are the
    chip's (fitted and held-out recordings told apart). Drawn on `ax` (one axes) or a new figure."""
    fig, (a,) = figure(ax, (1, 1), "the calibration figure", (max(5.0, 0.9 * len(report.comparisons) + 2), 4.0), 110)
    shares, fitted = [], []
    for c in report.comparisons:
        shares.append(1 - len(c.compared["mismatched_cases"]) / c.compared["cases"])
        fitted.append(c.recording.fitted)
    x = np.arange(len(shares))
    a.bar(x, shares, color=["tab:blue" if f else "tab:orange" for f in fitted], alpha=0.8)
    for k, share in enumerate(shares):
        a.text(k, share + 0.02, f"{share:.0%}", ha="center", va="bottom", fontsize=7)
    a.set_xticks(x, [c.label.replace("_", "\n", 1) for c in report.comparisons], fontsize=6)
    a.set_ylim(0, 1.12)
    a.set_ylabel("cases with the chip's responding neurons")
    a.set_title(f"table {report.label!r}: blue fitted, orange held out", fontsize=9, loc="left")
    return fig
