"""All figures. The only module that imports matplotlib (lazily, with the Agg backend)."""

import numpy as np

from .io import atomic_path

TITLES = {"wta": "Shifted WTA sweep", "comparator": "Coarse comparator sweep",
          "interpolator": "Full network (interpolator) sweep"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _case_label(kind, case):
    if kind == "wta":
        return f"ref {case['input']}"
    if kind == "comparator":
        rob = "-" if case["robot"] is None else case["robot"]
        ref = "-" if case["reference"] is None else case["reference"]
        return f"rob {rob}\nref {ref}"
    return f"c{case['robot_coarse']} f{case['robot_fine']}\nref {case['reference']}"


def sweep_raster(result, path, window_ms=None):
    """Raster of a sweep in the paper's style: one row per neuron (inputs at the bottom), cases
    side by side, each shown for its first `window_ms` (the silent rest of the read-out is cut)."""
    plt = _pyplot()
    chip, rec, inputs = result.chip, result.record, result.inputs
    # rows: input channels first, then neurons, grouped by population
    groups = [(name, "input", sl) for name, sl in chip.input_slices.items()]
    groups += [(name, "neuron", sl) for name, sl in chip.neuron_slices.items()]
    row_of_input = np.empty(chip.n_inputs, int)
    row_of_neuron = np.empty(chip.n_neurons, int)
    row, ticks, labels = 0, [], []
    for name, kind, sl in groups:
        size = sl.stop - sl.start
        (row_of_input if kind == "input" else row_of_neuron)[sl] = row + np.arange(size)
        ticks.append(row + (size - 1) / 2)
        labels.append(name)
        row += size
    if window_ms is None:
        last = max([0.0] + [float(rec.window(s, s + result.settings.protocol.case_s).times_s.max() - s) * 1e3
                            for s in result.case_starts_s if rec.window(s, s + 1).times_s.size])
        window_ms = max(20.0, np.ceil(last / 10) * 10 + 10)
    n_cases = len(result.cases)
    fig, ax = plt.subplots(figsize=(min(4 + 0.9 * n_cases, 26), 2.5 + 0.18 * row))
    cmap = plt.get_cmap("tab20")
    for k, start in enumerate(result.case_starts_s):
        x0 = k * window_ms
        w = rec.window(start, start + window_ms / 1e3)
        sent = (inputs.times_s >= start) & (inputs.times_s < start + window_ms / 1e3)
        for g, (name, kind, sl) in enumerate(groups):
            if kind == "input":
                m = sent & (inputs.channels >= sl.start) & (inputs.channels < sl.stop)
                t, r = inputs.times_s[m], row_of_input[inputs.channels[m]]
            else:
                m = (w.ids >= sl.start) & (w.ids < sl.stop)
                t, r = w.times_s[m], row_of_neuron[w.ids[m]]
            ax.scatter(x0 + (t - start) * 1e3, r, s=6, marker="|", color=cmap(g % 20), linewidths=0.8)
        if k:
            ax.axvline(x0, color="0.75", lw=0.6)
        ax.text(x0 + window_ms / 2, row + 0.2, _case_label(result.kind, result.cases[k]),
                ha="center", va="bottom", fontsize=6)
    for y in np.cumsum([sl.stop - sl.start for _, _, sl in groups])[:-1]:
        ax.axhline(y - 0.5, color="0.9", lw=0.5)
    ax.set_yticks(ticks, labels, fontsize=7)
    ax.set_ylim(-0.8, row + 1.6)
    ax.set_xlim(0, n_cases * window_ms)
    ax.set_xlabel(f"case, then time from the burst (each case shows its first {window_ms:g} ms)")
    s = result.settings
    ax.set_title(f"{TITLES[result.kind]} — {_header(result.header)}  (seed {s.seed}, mismatch CV {s.mismatch_cv:g})",
                 fontsize=9, pad=22)
    ax.set_xticks(np.arange(n_cases) * window_ms + window_ms / 2, [str(k) for k in range(n_cases)], fontsize=6)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=130, format="png")
    plt.close(fig)
    return path


def _header(header):
    return ", ".join(f"{k} {v}" for k, v in header.items())
