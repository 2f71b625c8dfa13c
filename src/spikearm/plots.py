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


CASE_LEAD_MS = 1.0
"""Each case of a raster starts this long before its onset, so onset spikes clear the case separator."""


def _stack(sizes):
    """Populations of `sizes` stacked into rows in order: each one's first row, the row of its
    label (its middle), and the number of rows."""
    sizes = np.asarray(sizes, int)
    starts = np.cumsum(sizes) - sizes
    return starts, starts + (sizes - 1) / 2, int(sizes.sum())


def _grid(ax, n_cases, window_ms, sizes, ticks, labels):
    """Lines between the cases and between the populations, and the populations' labels."""
    for k in range(1, n_cases):
        ax.axvline(k * window_ms, color="0.75", lw=0.6)
    for y in np.cumsum(sizes)[:-1]:
        ax.axhline(y - 0.5, color="0.9", lw=0.5)
    ax.set_yticks(ticks, labels, fontsize=7)


def _case_axis(ax, n_cases, window_ms, onset):
    """The time axis: cases side by side, each `window_ms` from CASE_LEAD_MS before its `onset`."""
    ax.set_xlim(0, n_cases * window_ms)
    ax.set_xticks(np.arange(n_cases) * window_ms + window_ms / 2, [str(k) for k in range(n_cases)], fontsize=6)
    ax.set_xlabel(f"case, then time from {CASE_LEAD_MS:g} ms before {onset} (each case shows {window_ms:g} ms)")


def sweep_raster(result, path, window_ms=None):
    """Raster of a sweep in the paper's style: one row per neuron (inputs at the bottom), cases
    side by side, each shown over `window_ms` from CASE_LEAD_MS before its burst (the silent rest
    of the read-out is cut)."""
    plt = _pyplot()
    chip, rec, inputs = result.chip, result.record, result.inputs
    # rows: input channels first, then neurons, grouped by population
    groups = [(name, "input", sl) for name, sl in chip.input_slices.items()]
    groups += [(name, "neuron", sl) for name, sl in chip.neuron_slices.items()]
    sizes = [sl.stop - sl.start for _, _, sl in groups]
    starts, ticks, row = _stack(sizes)
    row_of_input = np.empty(chip.n_inputs, int)
    row_of_neuron = np.empty(chip.n_neurons, int)
    for (_, kind, sl), first in zip(groups, starts):
        (row_of_input if kind == "input" else row_of_neuron)[sl] = first + np.arange(sl.stop - sl.start)
    if window_ms is None:
        case_s = result.settings.protocol.case_s
        case_spikes = [(s, rec.window(s, s + case_s).times_s) for s in result.case_starts_s]
        last = max([0.0] + [float(t.max() - s) * 1e3 for s, t in case_spikes if t.size])
        window_ms = max(20.0, np.ceil(last / 10) * 10 + 10)
    n_cases = len(result.cases)
    fig, ax = plt.subplots(figsize=(min(4 + 0.9 * n_cases, 26), 2.5 + 0.18 * row))
    cmap = plt.get_cmap("tab20")
    for k, start in enumerate(result.case_starts_s):
        x0 = k * window_ms + CASE_LEAD_MS
        stop = start + (window_ms - CASE_LEAD_MS) / 1e3
        w = rec.window(start, stop)
        sent = (inputs.times_s >= start) & (inputs.times_s < stop)
        for g, (name, kind, sl) in enumerate(groups):
            if kind == "input":
                m = sent & (inputs.channels >= sl.start) & (inputs.channels < sl.stop)
                t, r = inputs.times_s[m], row_of_input[inputs.channels[m]]
            else:
                m = (w.ids >= sl.start) & (w.ids < sl.stop)
                t, r = w.times_s[m], row_of_neuron[w.ids[m]]
            ax.scatter(x0 + (t - start) * 1e3, r, s=6, marker="|", color=cmap(g % 20), linewidths=0.8)
        ax.text(k * window_ms + window_ms / 2, row + 0.2, _case_label(result.kind, result.cases[k]),
                ha="center", va="bottom", fontsize=6)
    _grid(ax, n_cases, window_ms, sizes, ticks, [name for name, _, _ in groups])
    ax.set_ylim(-0.8, row + 1.6)
    _case_axis(ax, n_cases, window_ms, "its burst")
    s = result.settings
    ax.set_title(f"{TITLES[result.kind]} — {_header(result.header)}  (seed {s.seed}, mismatch CV {s.mismatch_cv:g})",
                 fontsize=9, pad=22)
    return _save(plt, fig, path, 130)


def _short(population):
    for long, short in (("reference", "ref"), ("robot_coarse", "rob c"), ("robot_fine", "rob f"), ("robot", "rob")):
        population = population.replace(long, short)
    return population


def recording_raster(title, rows, chip_cases, model_cases, path):
    """The chip's recording above the model's replay of it: one row per neuron (`rows`:
    (population, size) in order), cases side by side, each from CASE_LEAD_MS before its first
    input spike.
    `*_cases`: per case (stimulus, [(population, index, ms after the onset)])."""
    plt = _pyplot()
    sizes = [size for _, size in rows]
    starts, ticks, row = _stack(sizes)
    row_of = {(name, i): first + i for (name, size), first in zip(rows, starts) for i in range(size)}
    last = max([0.0] + [t for cases in (chip_cases, model_cases) for _, spikes in cases for *_, t in spikes])
    window_ms = max(20.0, np.ceil(last / 10) * 10 + 5)
    n = len(chip_cases)
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(min(4 + 0.8 * n, 26), 2 * (1.6 + 0.16 * row)))
    cmap = plt.get_cmap("tab20")
    colour = {name: cmap(g % 20) for g, (name, _) in enumerate(rows)}
    for ax, cases, who in zip(axes, (chip_cases, model_cases), ("chip (recorded)", "model (replayed)")):
        for k, (stimulus, spikes) in enumerate(cases):
            x0 = k * window_ms
            if spikes:
                pops, idx, t = zip(*spikes)
                ax.scatter(x0 + CASE_LEAD_MS + np.array(t), [row_of[(p, i)] for p, i in zip(pops, idx)], s=6, marker="|",
                           color=[colour[p] for p in pops], linewidths=0.8)
            if who.startswith("chip"):
                label = "\n".join(f"{_short(p)} {i}" for p, i in stimulus.items())
                ax.text(x0 + window_ms / 2, row + 0.2, label, ha="center", va="bottom", fontsize=5)
        _grid(ax, n, window_ms, sizes, ticks, [name for name, _ in rows])
        ax.set_ylim(-0.8, row + (2.6 if who.startswith("chip") else 0.5))
        ax.set_ylabel(who, fontsize=8)
    _case_axis(axes[1], n, window_ms, "its first input spike")
    axes[0].set_title(title, fontsize=9)
    return _save(plt, fig, path, 130)


def _save(plt, fig, path, dpi):
    """Lay out, write the PNG whole or not at all, close; returns `path`."""
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
    return path


def _header(header):
    return ", ".join(f"{k} {v}" for k, v in header.items())


def _loop_axes(plt, result, with_raster):
    n_j = len(result.tasks)
    heights = [2.2] * n_j + ([2.6] if with_raster else []) + [1.4]
    fig, axes = plt.subplots(len(heights), 1, sharex=True, figsize=(10, sum(heights) + 0.8),
                             gridspec_kw={"height_ratios": heights})
    return fig, np.atleast_1d(axes)


def loop_figure(result, path):
    """A closed-loop run on one time axis: per joint the reference cell, the commanded
    (interpolated) cell and the joint angle (deg); the network's raster (snn); the motor drive (V)."""
    plt = _pyplot()
    with_raster = result.spikes is not None
    fig, axes = _loop_axes(plt, result, with_raster)
    t = result.t_s
    for j, (task, ax) in enumerate(zip(result.tasks, axes)):
        lo, hi = task.range_deg
        for edge in np.linspace(lo, hi, task.coarse * task.fine + 1):
            ax.axhline(edge, color="0.93", lw=0.5, zorder=0)
        for edge in np.linspace(lo, hi, task.coarse + 1):
            ax.axhline(edge, color="0.8", lw=0.7, zorder=0)
        ax.step(t, task.cell_centre_deg(result.reference_cell[:, j]), where="post", color="tab:blue", lw=1.2,
                label="reference cell")
        ax.step(t, task.cell_centre_deg(result.command_cell[:, j]), where="post", color="tab:orange", lw=1.2,
                ls="--", label="commanded cell (interpolated)")
        ax.plot(t, result.angle_deg[:, j], color="k", lw=1.4, label="joint angle")
        adv_t, adv_c = result.advances[j]
        ax.plot(adv_t, task.cell_centre_deg(adv_c), "v", color="tab:red", ms=5, label="next point requested")
        m = result.metrics[j]
        done = f"done in {m.completion_s:.2f} s" if m.completed else f"not completed: {m.reason or m.status}"
        ax.set_ylabel(f"{task.joint.name} (deg)")
        ax.set_title(f"{task.joint.name} {result.controller}: points {list(task.points)}, C={task.coarse} F={task.fine} "
                     f"offset {task.offset} — {done}, {m.stops} stops, final error {m.final_error_deg:.2f}°",
                     fontsize=8, loc="left")
        ax.set_ylim(lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))
    axes[0].legend(fontsize=7, loc="upper left", ncol=4)
    k = len(result.tasks)
    if with_raster:
        ax, chip, spikes = axes[k], result.chip, result.spikes
        row, ticks, labels = 0, [], []
        cmap = plt.get_cmap("tab20")
        many = len(result.tasks) > 1  # several joints: one label per joint's network
        for g, (name, sl) in enumerate(chip.neuron_slices.items()):
            m = (spikes.ids >= sl.start) & (spikes.ids < sl.stop)
            ax.scatter(spikes.times_s[m], row + spikes.ids[m] - sl.start, s=2, marker="|", color=cmap(g % 20),
                       linewidths=0.5, rasterized=True)
            if not many:
                ticks.append(row + (sl.stop - sl.start - 1) / 2)
                labels.append(name)
            row += sl.stop - sl.start
        if many:
            per = row / len(result.tasks)
            ticks = [per * (b + 0.5) for b in range(len(result.tasks))]
            labels = [f"{t.joint.name} network" for t in result.tasks]
            for b in range(1, len(result.tasks)):
                ax.axhline(per * b - 0.5, color="0.8", lw=0.6)
        ax.set_yticks(ticks, labels, fontsize=5 if not many else 7)
        ax.set_ylim(-1, row)
        ax.set_ylabel("network")
        k += 1
    ax = axes[k]
    for j, task in enumerate(result.tasks):
        ax.plot(t, result.drive_V[:, j], lw=0.8, label=task.joint.name)
    ax.set_ylabel("motor drive (V,\n1 ms mean)")
    ax.set_xlabel("time (s)")
    if len(result.tasks) > 1:
        ax.legend(fontsize=7, ncol=len(result.tasks), loc="upper right")
    return _save(plt, fig, path, 110)


def compare_figure(results, path):
    """The same trajectory under several controllers: joint angle against the points, one panel per joint."""
    plt = _pyplot()
    tasks = results[0].tasks
    fig, axes = plt.subplots(len(tasks), 1, figsize=(10, 2.6 * len(tasks) + 0.6), squeeze=False)
    colours = {"snn": "tab:green", "direct": "tab:purple", "stepped": "tab:gray"}
    for j, (task, ax) in enumerate(zip(tasks, axes[:, 0])):
        for r in results:
            m = r.metrics[j]
            end = f"{m.completion_s:.2f} s" if m.completed else m.status
            ax.plot(r.t_s, r.angle_deg[:, j], color=colours.get(r.controller), lw=1.3,
                    label=f"{r.controller}: {end}, {m.stops} stops")
        for p in task.cell_centre_deg(task.points):
            ax.axhline(p, color="tab:blue", lw=0.6, ls=":")
        ax.set_ylabel(f"{task.joint.name} (deg)")
        ax.legend(fontsize=7, loc="best")
        ax.set_title(f"{task.joint.name}: points {list(task.points)} (dotted: cell centres)", fontsize=8, loc="left")
    axes[-1, 0].set_xlabel("time (s)")
    return _save(plt, fig, path, 110)


def arm_animation(result, path, fps=20, max_s=None):
    """GIF of the arm (DH chain J1..J4, side and top views) following the run's joint angles."""
    plt = _pyplot()
    from matplotlib.animation import FuncAnimation, PillowWriter

    from .robot import kinematics

    names = [t.joint.name for t in result.tasks]
    cols = [kinematics.ARM_JOINTS.index(n) for n in names if n in kinematics.ARM_JOINTS]
    if not cols:
        raise ValueError(f"joints {names} have no DH links to draw; animate a run that includes one of J1..J4")
    stop = result.t_s[-1] if max_s is None else min(max_s, result.t_s[-1])
    frames = np.searchsorted(result.t_s, np.arange(0.0, stop + 1e-9, 1.0 / fps))
    angles = np.zeros((len(frames), len(kinematics.ARM_JOINTS)))
    for j, n in enumerate(names):
        if n in kinematics.ARM_JOINTS:
            angles[:, kinematics.ARM_JOINTS.index(n)] = result.angle_deg[frames, j]
    pts = kinematics.link_points_m(angles)
    fig, (side, top) = plt.subplots(1, 2, figsize=(8, 4))
    reach = 0.9
    for ax, title in ((side, "side (x–z)"), (top, "top (x–y)")):
        ax.set_aspect("equal")
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach * 0.6 if ax is side else -reach, reach)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_ylabel("z (m)" if ax is side else "y (m)", fontsize=8)
        ax.grid(color="0.92")
    line_s, = side.plot([], [], "-o", color="tab:blue", lw=3, ms=5)
    line_t, = top.plot([], [], "-o", color="tab:blue", lw=3, ms=5)
    trail_s, = side.plot([], [], color="tab:orange", lw=0.8)
    trail_t, = top.plot([], [], color="tab:orange", lw=0.8)
    label = fig.suptitle("")

    def draw(k):
        p = pts[k]
        line_s.set_data(p[:, 0], p[:, 2])
        line_t.set_data(p[:, 0], p[:, 1])
        trail_s.set_data(pts[:k + 1, -1, 0], pts[:k + 1, -1, 2])
        trail_t.set_data(pts[:k + 1, -1, 0], pts[:k + 1, -1, 1])
        label.set_text(f"ED-Scorbot, {result.controller} controller — t = {result.t_s[frames[k]]:.2f} s")
        return line_s, line_t, trail_s, trail_t, label

    anim = FuncAnimation(fig, draw, frames=len(frames), blit=False)
    with atomic_path(path) as tmp:
        anim.save(tmp, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return path
