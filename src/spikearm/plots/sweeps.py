"""Sweep rasters in the paper's style: one row per neuron (inputs at the bottom), the cases side by side."""

import numpy as np

from ..experiments.sweeps import SweepResult
from .base import OUTPUTS, case_width_in, colours, figure, header, output_spikes, raster, register

TITLES = {"wta": "Shifted WTA sweep", "comparator": "Coarse comparator sweep",
          "interpolator": "Full network (interpolator) sweep"}

CASE_LEAD_MS = 1.0
"""Each case of a raster starts this long before its onset, so onset spikes clear the case separator."""


def case_label(kind, case):
    if kind == "wta":
        return f"ref {case['input']}"
    if kind == "comparator":
        rob = "-" if case["robot"] is None else case["robot"]
        ref = "-" if case["reference"] is None else case["reference"]
        return f"rob {rob}\nref {ref}"
    return f"c{case['robot_coarse']} f{case['robot_fine']}\nref {case['reference']}"


def stack(sizes):
    """Populations of `sizes` stacked into rows in order: each one's first row, the row of its
    label (its middle), and the number of rows."""
    sizes = np.asarray(sizes, int)
    starts = np.cumsum(sizes) - sizes
    return starts, starts + (sizes - 1) / 2, int(sizes.sum())


def grid(ax, n_cases, window_ms, sizes, ticks, labels):
    """Lines between the cases and between the populations, and the populations' labels."""
    for k in range(1, n_cases):
        ax.axvline(k * window_ms, color="0.75", lw=0.6)
    for y in np.cumsum(sizes)[:-1]:
        ax.axhline(y - 0.5, color="0.9", lw=0.5)
    ax.set_yticks(ticks, labels, fontsize=7)


def case_axis(ax, n_cases, window_ms, onset):
    """The time axis: cases side by side, each `window_ms` from CASE_LEAD_MS before its `onset`."""
    ax.set_xlim(0, n_cases * window_ms)
    ax.set_xticks(np.arange(n_cases) * window_ms + window_ms / 2, [str(k) for k in range(n_cases)], fontsize=6)
    ax.set_xlabel(f"case, then time from {CASE_LEAD_MS:g} ms before {onset} (each case shows {window_ms:g} ms)")


def _window_ms(result):
    """How long a case's column shows: its latest spike after its burst, rounded up, ≥ 20 ms."""
    rec, case_s = result.record, result.settings.protocol.case_s
    case_spikes = [(s, rec.window(s, s + case_s).times_s) for s in result.case_starts_s]
    last = max([0.0] + [float(t.max() - s) * 1e3 for s, t in case_spikes if t.size])
    return max(20.0, np.ceil(last / 10) * 10 + 10)


def _rows(chip):
    """The raster's groups (name, "input" or "neuron", slice), their sizes, and the row of each input and neuron."""
    groups = [(name, "input", sl) for name, sl in chip.input_slices.items()]
    groups += [(name, "neuron", sl) for name, sl in chip.neuron_slices.items()]
    sizes = [sl.stop - sl.start for _, _, sl in groups]
    row_of = {"input": np.empty(chip.n_inputs, int), "neuron": np.empty(chip.n_neurons, int)}
    for (_, kind, sl), first in zip(groups, stack(sizes)[0]):
        row_of[kind][sl] = first + np.arange(sl.stop - sl.start)
    return groups, sizes, row_of


@register(SweepResult)
def sweep_raster(result, ax=None, window_ms=None):
    """Raster of a sweep: cases side by side, each shown over `window_ms` from CASE_LEAD_MS before
    its burst (the silent rest of the read-out is cut); titled "ideal chip" when simulated beyond
    the chip's limits. Drawn on `ax` (one axes), or a new figure; returns the figure."""
    rec, inputs = result.record, result.inputs
    groups, sizes, row_of = _rows(result.layout)
    _, ticks, row = stack(sizes)
    window_ms = _window_ms(result) if window_ms is None else window_ms
    n_cases = len(result.cases)
    fig, (ax,) = figure(ax, (1, 1), "a sweep raster", (case_width_in(n_cases, 130), 2.5 + 0.18 * row), 130)
    cmap = colours()
    for k, start in enumerate(result.case_starts_s):
        x0 = k * window_ms + CASE_LEAD_MS
        stop = start + (window_ms - CASE_LEAD_MS) / 1e3
        w = rec.window(start, stop)
        sent = (inputs.times_s >= start) & (inputs.times_s < stop)
        for g, (name, kind, sl) in enumerate(groups):
            if kind == "input":
                m = sent & (inputs.channels >= sl.start) & (inputs.channels < sl.stop)
                t, r = inputs.times_s[m], row_of["input"][inputs.channels[m]]
            else:
                m = (w.ids >= sl.start) & (w.ids < sl.stop)
                t, r = w.times_s[m], row_of["neuron"][w.ids[m]]
            raster(ax, x0 + (t - start) * 1e3, r, cmap(g % 20))
            if kind == "neuron" and name in OUTPUTS:
                output_spikes(ax, x0 + (t - start) * 1e3, r)
        ax.text(k * window_ms + window_ms / 2, row + 0.2, case_label(result.kind, result.cases[k]),
                ha="center", va="bottom", fontsize=6)
    grid(ax, n_cases, window_ms, sizes, ticks, [name for name, _, _ in groups])
    ax.set_ylim(-0.8, row + 1.6)
    case_axis(ax, n_cases, window_ms, "its burst")
    s = result.settings
    on = "" if result.chip == "model" else f"on {result.chip}, "  # a board's own mismatch is not the seed's
    ax.set_title(f"{TITLES[result.kind]} — {header(result.header)}  ({on}seed {s.seed}, mismatch CV {s.mismatch_cv:g})",
                 fontsize=9, pad=22)
    if s.ideal_chip:
        fig.suptitle("ideal chip: beyond the DYNAP-SE2's limits", color="tab:red")
    return fig
