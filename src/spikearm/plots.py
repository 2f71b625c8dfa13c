"""All figures, drawn as python-control draws them: each function takes the data and, optionally,
the axes (or an empty figure) to draw on, and returns the figure; `save` writes it. The only
module that imports matplotlib, and only when a figure is drawn."""

from pathlib import Path

import numpy as np

from .io import atomic_path

TITLES = {"wta": "Shifted WTA sweep", "comparator": "Coarse comparator sweep",
          "interpolator": "Full network (interpolator) sweep"}


def _pyplot():
    import matplotlib.pyplot as plt

    return plt


def _figure(ax, shape, what, figsize, dpi, layout="tight", **subplots):
    """The figure and its axes (`shape` = (rows, columns), flattened) to draw `what` on: a new
    figure when `ax` is None, new axes in `ax` when it is an empty Figure, else `ax` itself."""
    plt = _pyplot()
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    n = shape[0] * shape[1]
    if isinstance(ax, Figure) and ax.axes:
        raise ValueError(f"the figure given already holds {len(ax.axes)} axes; pass an empty figure, "
                         f"or the {n} axes to draw {what} on")
    if ax is not None and not isinstance(ax, Figure):
        axes = np.ravel(np.array(ax, dtype=object))
        if axes.size != n or not all(isinstance(a, Axes) for a in axes):
            given = f"{axes.size} axes" if all(isinstance(a, Axes) for a in axes) else f"a {type(ax).__name__}"
            raise ValueError(f"{what} draws on {n} axes, not on {given}: pass {n} matplotlib axes, "
                             "an empty figure or ax=None")
        return axes[0].figure, axes
    fig = plt.figure(figsize=figsize, dpi=dpi, layout=layout) if ax is None else ax
    if fig.get_layout_engine() is None:
        fig.set_layout_engine(layout)
    return fig, np.ravel(fig.subplots(*shape, squeeze=False, **subplots))


SAVED_AS = {"figure": ".png", "animation": ".gif"}
"""The file type each kind of drawing is written as."""


def check_path(path, kind):
    """`path`, if `save` writes a `kind` ("figure" or "animation") there; else a ValueError."""
    suffix = SAVED_AS[kind]
    if Path(path).suffix.lower() != suffix:
        raise ValueError(f"cannot save a {kind} as {str(path)!r}: a {kind} is written as {suffix}; "
                         f"name the file *{suffix}")
    return path


def save(drawing, path):
    """Write `drawing` (a Figure as PNG, an animation as GIF) to `path` whole or not at all, then
    close its figure (left open if the write fails, to be saved elsewhere); returns `path`."""
    plt = _pyplot()
    from matplotlib.animation import Animation
    from matplotlib.figure import Figure

    if isinstance(drawing, Animation):
        kind, fig = "animation", drawing._fig  # matplotlib keeps an animation's figure there, no public name
    elif isinstance(drawing, Figure):
        kind, fig = "figure", drawing
    else:
        raise ValueError(f"save takes a matplotlib Figure or animation, not {type(drawing).__name__}")
    check_path(path, kind)
    with atomic_path(path) as tmp:
        if kind == "animation":
            drawing.save(tmp, writer="pillow")
        else:
            fig.savefig(tmp, format="png")
    plt.close(fig)
    return path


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


def sweep_raster(result, ax=None, window_ms=None):
    """Raster of a sweep in the paper's style: one row per neuron (inputs at the bottom), cases
    side by side, each shown over `window_ms` from CASE_LEAD_MS before its burst (the silent rest
    of the read-out is cut). Drawn on `ax` (one axes), or a new figure; returns the figure."""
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
    fig, (ax,) = _figure(ax, (1, 1), "a sweep raster", (min(4 + 0.9 * n_cases, 26), 2.5 + 0.18 * row), 130)
    cmap = _pyplot().get_cmap("tab20")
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
    return fig


def _short(population):
    for long, short in (("reference", "ref"), ("robot_coarse", "rob c"), ("robot_fine", "rob f"), ("robot", "rob")):
        population = population.replace(long, short)
    return population


def recording_raster(title, rows, chip_cases, model_cases, ax=None):
    """The chip's recording above the model's replay of it: one row per neuron (`rows`:
    (population, size) in order), cases side by side, each from CASE_LEAD_MS before its first
    input spike. `*_cases`: per case (stimulus, [(population, index, ms after the onset)]).
    Drawn on `ax` (two axes: chip, model), or a new figure; returns the figure."""
    sizes = [size for _, size in rows]
    starts, ticks, row = _stack(sizes)
    row_of = {(name, i): first + i for (name, size), first in zip(rows, starts) for i in range(size)}
    last = max([0.0] + [t for cases in (chip_cases, model_cases) for _, spikes in cases for *_, t in spikes])
    window_ms = max(20.0, np.ceil(last / 10) * 10 + 5)
    n = len(chip_cases)
    fig, axes = _figure(ax, (2, 1), "a recording raster", (min(4 + 0.8 * n, 26), 2 * (1.6 + 0.16 * row)), 130,
                        sharex=True)
    cmap = _pyplot().get_cmap("tab20")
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
    return fig


def _header(header):
    return ", ".join(f"{k} {v}" for k, v in header.items())


def loop_figure(result, ax=None):
    """A closed-loop run on one time axis: per joint the reference cell, the commanded
    (interpolated) cell and the joint angle (deg); the network's raster (snn); the motor drive (V).
    Drawn on `ax` (one axes per panel), or a new figure; returns the figure."""
    with_raster = result.spikes is not None
    heights = [2.2] * len(result.tasks) + ([2.6] if with_raster else []) + [1.4]
    fig, axes = _figure(ax, (len(heights), 1), "the loop figure (a panel per joint, "
                        f"{'the raster, ' if with_raster else ''}the drive)", (10, sum(heights) + 0.8), 110,
                        sharex=True, gridspec_kw={"height_ratios": heights})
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
        ideal = " on an ideal chip (beyond the DYNAP-SE2)" if result.settings.get("ideal_chip") else ""
        ax.set_title(f"{task.joint.name} {result.controller}{ideal}: points {list(task.points)}, C={task.coarse} F={task.fine} "
                     f"offset {task.offset} — {done}, {m.stops} stops, final error {m.final_error_deg:.2f}°",
                     fontsize=8, loc="left")
        ax.set_ylim(lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))
    axes[0].legend(fontsize=7, loc="upper left", ncol=4)
    k = len(result.tasks)
    if with_raster:
        ax, chip, spikes = axes[k], result.chip, result.spikes
        row, ticks, labels = 0, [], []
        cmap = _pyplot().get_cmap("tab20")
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
    return fig


CONTROLLER_COLOURS = {"snn": "tab:green", "lookahead": "tab:olive", "direct": "tab:purple", "stepped": "tab:gray"}


def side_by_side(results, ax=None):
    """Runs of one trajectory under several controllers: each run's joint angle against the
    points, one panel per joint. Drawn on `ax` (one axes per joint), or a new figure; returns the figure."""
    if not results:
        raise ValueError("no results to compare: pass the runs of one trajectory, e.g. one per controller")
    tasks = results[0].tasks
    other = [r.controller for r in results if r.tasks != tasks]
    if other:
        raise ValueError(f"the {', '.join(other)} run(s) followed other tasks than the {results[0].controller} run; "
                         "side by side compares runs of the same tasks")
    fig, axes = _figure(ax, (len(tasks), 1), "the comparison (a panel per joint)", (10, 2.6 * len(tasks) + 0.6), 110)
    colours = CONTROLLER_COLOURS
    for j, (task, ax) in enumerate(zip(tasks, axes)):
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
    axes[-1].set_xlabel("time (s)")
    return fig


def arm_replay_figure(replay, ax=None):
    """The real arm's recorded angles (dots) against the joint model's replay (line), a panel per
    joint. Drawn on `ax` (one axes per joint), or a new figure; returns the figure."""
    n = len(replay.joints)
    fig, axes = _figure(ax, (n, 1), "the replay (a panel per joint)", (10, 2.4 * n + 0.6), 110, sharex=True)
    errors = replay.errors()
    for k, (name, ax) in enumerate(zip(replay.joints, axes)):
        ax.plot(replay.t_s, replay.simulated_deg[:, k], color="tab:orange", lw=1.2, label="joint model")
        ax.plot(replay.t_s, replay.recorded_deg[:, k], ".", color="k", ms=3, label="real arm (encoder)")
        e = errors[name]
        ax.set_title(f"{name}: RMS error {e['rms_error_deg']:.2f}°, max {e['max_error_deg']:.2f}°", fontsize=8,
                     loc="left")
        ax.set_ylabel(f"{name} (deg)")
    axes[0].legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    return fig


def evaluation_figure(evaluation, ax=None):
    """Per metric, its distribution under each controller (box: quartiles, whiskers 5–95 %,
    diamond: mean), completion rates in the labels. Drawn on `ax` (one axes per metric), or a new
    figure; returns the figure."""
    from .experiments.evaluate import SUMMARISED

    fig, axes = _figure(ax, (2, 3), "the evaluation (a panel per metric)", (12, 6.5), 110)
    names = list(evaluation.runs)
    labels = [f"{c}\n{np.mean([m.completed for m in evaluation.runs[c]]):.0%} done" for c in names]
    for key, ax in zip(SUMMARISED, axes):
        data = [[getattr(m, key) for m in evaluation.runs[c] if getattr(m, key) is not None
                 and (m.completed or key != "completion_s")] for c in names]
        data = [d if d else [np.nan] for d in data]
        box = ax.boxplot(data, whis=(5, 95), showfliers=False, patch_artist=True, showmeans=True,
                         meanprops={"marker": "D", "markerfacecolor": "k", "markeredgecolor": "k", "markersize": 4})
        for patch, c in zip(box["boxes"], names):
            patch.set_facecolor(CONTROLLER_COLOURS.get(c, "0.8"))
            patch.set_alpha(0.6)
        ax.set_xticks(range(1, len(names) + 1), labels, fontsize=7)
        ax.set_title(key + (" (completed runs)" if key == "completion_s" else ""), fontsize=9)
    fig.suptitle(f"{', '.join(evaluation.joints)}: {evaluation.trajectories} random trajectories, snn on "
                 f"{evaluation.seeds} chip instances", fontsize=10)
    return fig


def arm_animation(result, ax=None, fps=20, max_s=None):
    """The arm (DH chain J1..J4, side and top views) following the run's joint angles at `fps`
    frames per second of run time, up to `max_s`. Drawn on `ax` (two axes: side, top), or a new
    figure; returns the animation (`save` it as a GIF)."""
    from matplotlib.animation import FuncAnimation

    from .robot import kinematics

    if not fps > 0:
        raise ValueError(f"fps {fps!r} must be > 0 frames per second, e.g. 20")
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
    fig, (side, top) = _figure(ax, (1, 2), "the arm animation (side, top)", (8, 4), 100, layout=None)
    reach = 0.9
    for view, title in ((side, "side (x–z)"), (top, "top (x–y)")):
        view.set_aspect("equal")
        view.set_xlim(-reach, reach)
        view.set_ylim(-reach * 0.6 if view is side else -reach, reach)
        view.set_title(title, fontsize=9)
        view.set_xlabel("x (m)", fontsize=8)
        view.set_ylabel("z (m)" if view is side else "y (m)", fontsize=8)
        view.grid(color="0.92")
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

    if ax is None:  # laid out once, on the first frame: the views stay put while the arm moves
        draw(0)
        fig.tight_layout()
    return FuncAnimation(fig, draw, frames=len(frames), interval=1000 / fps, blit=False)



def yield_figure(result, ax=None):
    """A yield map: the yield with its 95 % interval against one swept bias (or the network's own
    biases, one point), or a heat map over two."""
    rows = result.to_dict()["points"]
    fig, (a,) = _figure(ax, (1, 1), "the yield map", (6.4, 4.2), 110)
    title = f"{result.network}: yield over {result.instances} instances at CV {result.mismatch_cv:g}"
    if len(result.axes) == 2:
        x, y = result.axes
        grid = np.array([r["yield"] for r in rows]).reshape(len(x.fines), len(y.fines)).T
        im = a.imshow(grid, origin="lower", vmin=0, vmax=1, cmap="viridis", aspect="auto",
                      extent=(-0.5, len(x.fines) - 0.5, -0.5, len(y.fines) - 0.5))
        a.set_xticks(range(len(x.fines)), x.fines)
        a.set_yticks(range(len(y.fines)), y.fines)
        for i in range(len(x.fines)):
            for j in range(len(y.fines)):
                a.text(i, j, f"{grid[j, i]:.2f}", ha="center", va="center", fontsize=7,
                       color="w" if grid[j, i] < 0.6 else "k")
        a.set_xlabel(x.label)
        a.set_ylabel(y.label)
        fig.colorbar(im, ax=a, label="yield")
    else:
        values = [f for f in result.axes[0].fines] if result.axes else [0]
        ys = np.array([r["yield"] for r in rows])
        lo, hi = (np.array([r["ci95"][k] for r in rows]) for k in (0, 1))
        a.fill_between(values, lo, hi, color="tab:blue", alpha=0.2, label="95 % interval")
        a.plot(values, ys, "o-", color="tab:blue", label="yield")
        a.set_ylim(-0.02, 1.02)
        a.set_xlabel(result.axes[0].label if result.axes else "the network's own biases")
        a.set_ylabel("yield (every case right)")
        a.legend(fontsize=8, loc="best")
    a.set_title(title, fontsize=9, loc="left")
    return fig


def robustness_figure(report, ax=None):
    """Completion rate (with its 95 % interval) per fault level of a robustness campaign."""
    levels = report.get("levels", [report])
    fig, (a,) = _figure(ax, (1, 1), "the robustness figure", (max(5.0, 1.1 * len(levels) + 2), 4.0), 110)
    rates = np.array([lv["completion_rate"] for lv in levels])
    lo, hi = (np.array([lv["ci95"][k] for lv in levels]) for k in (0, 1))
    x = np.arange(len(levels))
    a.bar(x, rates, color="tab:green", alpha=0.7)
    a.errorbar(x, rates, yerr=[rates - lo, hi - rates], fmt="none", ecolor="k", capsize=3, lw=0.8)
    labels = []
    for lv in levels:
        f = lv.get("faults", {})
        parts = [f"{k.replace('_', ' ')} {v:g}" for k, v in f.items() if k != "seed" and isinstance(v, float) and v]
        parts += [f"{k.replace('_', ' ')} {v[0]:g}@{v[1]:g}" for k, v in f.items() if isinstance(v, (list, tuple))]
        labels.append("\n".join(parts) or "no faults")
    a.set_xticks(x, labels, fontsize=7)
    for k, lv in enumerate(levels):
        bad = lv["limit_violations"] + lv["hangs"]
        a.text(k, max(rates[k], hi[k]) + 0.02, f"{rates[k]:.1%}" + (f"\n{bad} viol./hangs" if bad else ""),
               ha="center", va="bottom", fontsize=7)  # above the interval's cap
    a.set_ylim(0, 1.12)
    a.set_ylabel("trajectories completed in order")
    a.set_title(f"{report['joint']}: {report['trajectories']} trajectories x {report['seeds']} chip instances "
                f"(CV {report['mismatch_cv']:g}{', tuned' if report['tuned'] else ''})", fontsize=9, loc="left")
    return fig


def memory_loop_figure(result):
    """A closed-loop run whose references came from memories on the chip: each joint's memory
    raster (its point populations, labelled with their cells) above `loop_figure`'s panels."""
    n_loop = len(result.tasks) + 2
    heights = [2.0] + [2.2] * len(result.tasks) + [2.6, 1.4]
    fig = _pyplot().figure(figsize=(10, sum(heights) + 0.8), dpi=110, layout="tight")
    axes = fig.subplots(n_loop + 1, 1, sharex=True, gridspec_kw={"height_ratios": heights})
    loop_figure(result, axes[1:])
    ax, chip, spikes = axes[0], result.chip, result.spikes
    many = len(result.tasks) > 1
    row, ticks, labels = 0, [], []
    cmap = _pyplot().get_cmap("tab10")
    for j, (task, memory) in enumerate(zip(result.tasks, result.settings["memories"])):
        ids = chip.ids(f"j{j}.mem" if many else "mem")
        per = len(ids) // len(task.points)
        m = (spikes.ids >= ids[0]) & (spikes.ids <= ids[-1])
        point = (spikes.ids[m] - ids[0]) // per
        ax.scatter(spikes.times_s[m], row + spikes.ids[m] - ids[0], s=2, marker="|", linewidths=0.5,
                   color=[cmap(p % 10) for p in point], rasterized=True)
        ticks += [row + per * (k + 0.5) for k in range(len(task.points))]
        labels += [f"{task.joint.name} p{k}: cell {c}" for k, c in enumerate(task.points)]
        row += len(ids)
    ax.set_yticks(ticks, labels, fontsize=6)
    ax.set_ylim(-1, row)
    ax.set_ylabel("memory")
    ax.set_title("trajectory memory on the chip (the host sent only the cue at t = 0)", fontsize=8, loc="left")
    return fig


def memory_noise_figure(analysis, ax=None):
    """Recall hit rate against Poisson noise rate (Hz), a panel per noise target, a line per path
    length. Drawn on `ax` (one axes per target) or a new figure; returns the figure."""
    targets = list(analysis.by_target)
    fig, axes = _figure(ax, (1, len(targets)), "the noise figure (a panel per noise target)",
                        (4 * len(targets), 3.4), 110, sharey=True)
    rates = np.array(analysis.rates_hz, float)
    x = np.where(rates > 0, rates, rates[rates > 0].min() / 2 if (rates > 0).any() else 1.0)
    for ax, target in zip(axes, targets):
        for k in analysis.lengths:
            ax.plot(x, [100 * analysis.by_target[target][r][k] for r in analysis.rates_hz], "o-", ms=4,
                    label=f"{k} points")
        ax.set_xscale("log")
        ax.set_xticks(x, [f"{r:g}" for r in rates])
        ax.set_xlabel(f"Poisson noise on the {target} (Hz{' per neuron' if target == 'memory' else ''})")
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("recall hit rate (%)")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Trajectory memory: every point in order, {analysis.instances} chip instances per point, "
                 f"mismatch CV {analysis.mismatch_cv:g}", fontsize=9)
    return fig


def memory_mismatch_figure(rates, instances, ax=None):
    """Recall hit rate (%) against mismatch CV, a line per path length: `rates` maps CV →
    {length: hit rate}. Drawn on `ax` or a new figure; returns the figure."""
    fig, (ax,) = _figure(ax, (1, 1), "the mismatch figure", (5, 3.4), 110)
    cvs = sorted(rates)
    for k in next(iter(rates.values())):
        ax.plot(cvs, [100 * rates[cv][k] for cv in cvs], "o-", ms=4, label=f"{k} points")
    ax.set_xlabel("device mismatch CV")
    ax.set_ylabel("recall hit rate (%)")
    ax.set_ylim(-3, 103)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"Trajectory memory without noise, {instances} chip instances per point", fontsize=9)
    return fig
