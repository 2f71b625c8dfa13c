"""Closed-loop runs: a run on one time axis (with its memories' raster when the chip held them),
and runs of one trajectory under several controllers side by side."""

import numpy as np

from ..experiments.demo import DemoResult
from ..loop.results import LATENCY_PARTS, Comparison, LoopResult
from ..words import count
from .base import CONTROLLER_COLOURS, colours, figure, output_spikes, raster, register, row_labels


def _joint_panel(ax, result, j):
    """Joint j: the reference cell, the commanded (interpolated) cell and the joint angle (deg)."""
    task, t = result.tasks[j], result.t_s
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
    ideal = " on an ideal chip (beyond the DYNAP-SE2)" if result.settings.ideal_chip else ""
    if result.settings.chip != "model":
        ideal = f" on {result.settings.chip} with {result.settings.transport}"
    ax.set_title(f"{task.joint.name} {result.controller}{ideal}: points {list(task.points)}, C={task.coarse} "
                 f"F={task.fine} offset {task.offset} — {done}, {count(m.stops, 'stop')}, "
                 f"final error {m.final_error_deg:.2f}°",
                 fontsize=8, loc="left")
    ax.set_ylim(lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))


def _network_raster(ax, result):
    """The network's spikes, a row per neuron, `signal`'s marked: labelled by population (one joint;
    neighbours too close share a label) or by joint's network."""
    chip, spikes, n_joints = result.chip, result.spikes, len(result.tasks)
    row, spans = 0, []
    cmap = colours()
    for g, (name, sl) in enumerate(chip.neuron_slices.items()):
        m = (spikes.ids >= sl.start) & (spikes.ids < sl.stop)
        raster(ax, spikes.times_s[m], row + spikes.ids[m] - sl.start, cmap(g % 20), dense=True)
        if name.rpartition(".")[2] == "signal":
            output_spikes(ax, spikes.times_s[m], row + spikes.ids[m] - sl.start)
        spans.append((name, row, sl.stop - sl.start))
        row += sl.stop - sl.start
    ax.set_ylim(-1, row)
    if n_joints == 1:
        row_labels(ax, spans, 6)
    else:
        per = row / n_joints
        ax.set_yticks([per * (b + 0.5) for b in range(n_joints)], [f"{t.joint.name} network" for t in result.tasks],
                      fontsize=7)
        for b in range(1, n_joints):
            ax.axhline(per * b - 0.5, color="0.8", lw=0.6)
    ax.set_ylabel("network (▼ signal)")


def _drive_panel(ax, result):
    for j, task in enumerate(result.tasks):
        ax.plot(result.t_s, result.drive_V[:, j], lw=0.8, label=task.joint.name)
    ax.set_ylabel("motor drive (V,\n1 ms mean)")
    ax.set_xlabel("time (s)")
    if len(result.tasks) > 1:
        ax.legend(fontsize=7, ncol=len(result.tasks), loc="upper right")


def _latency_panel(ax, result):
    """On a board: each tick's latency budget (ms) over the run, against the tick and a 5× margin."""
    lat = result.latency
    t_s = np.arange(lat.parts_ms.shape[1]) * lat.tick_ms * 1e-3
    for k, name in enumerate(LATENCY_PARTS):
        ax.plot(t_s, lat.parts_ms[k], lw=0.6 if name != "work_ms" else 0.9, label=name.removesuffix("_ms"),
                color="k" if name == "work_ms" else None)
    ax.axhline(lat.tick_ms, color="tab:red", lw=0.8, ls="--", label=f"tick ({lat.tick_ms:g} ms)")
    ax.axhline(lat.tick_ms / 5, color="tab:red", lw=0.6, ls=":", label="5x margin")
    ax.set_ylim(0, 1.15 * max(lat.tick_ms, np.nanmax(lat.parts_ms, initial=0.0)))
    ax.set_ylabel("tick latency\n(ms)")
    ax.set_xlabel("time (s)")
    ax.set_title(lat.summary(), fontsize=7, loc="right")
    ax.legend(fontsize=6, ncol=4, loc="upper left")


def loop_figure(result, ax=None):
    """A closed-loop run on one time axis: per joint the reference cell, the commanded
    (interpolated) cell and the joint angle (deg); the network's raster (snn); the motor drive (V),
    or on a board each tick's latency budget (ms). Drawn on `ax` (one axes per panel), or a new
    figure; returns the figure."""
    with_raster = result.spikes is not None
    # a robot reports no drive: its panel is left out (a board's run shows its latency there)
    bottom = _latency_panel if result.latency is not None else _drive_panel if result.settings.transport is None \
        else None
    heights = [2.2] * len(result.tasks) + ([2.6] if with_raster else []) + ([1.4] if bottom else [])
    last = {_drive_panel: ", the drive", _latency_panel: ", the latency", None: ""}[bottom]
    fig, axes = figure(ax, (len(heights), 1), "the loop figure (a panel per joint"
                       f"{', the raster' if with_raster else ''}{last})", (10, sum(heights) + 0.8), 110,
                       sharex=True, gridspec_kw={"height_ratios": heights})
    for j in range(len(result.tasks)):
        _joint_panel(axes[j], result, j)
    axes[0].legend(fontsize=7, loc="upper left", ncol=4)
    if with_raster:
        _network_raster(axes[len(result.tasks)], result)
    if bottom:
        bottom(axes[-1], result)
    else:
        axes[-1].set_xlabel("time (s)")
    return fig


def memory_loop_figure(result, ax=None):
    """A closed-loop run whose references came from memories on the chip: each joint's memory
    raster (its point populations, labelled with their cells) above `loop_figure`'s panels.
    Drawn on `ax` (one axes per panel), or a new figure; returns the figure."""
    heights = [2.0] + [2.2] * len(result.tasks) + [2.6, 1.4]
    fig, axes = figure(ax, (len(heights), 1), "the memory run's figure (the memories, a panel per joint, the raster, "
                       "the drive)", (10, sum(heights) + 0.8), 110, sharex=True, gridspec_kw={"height_ratios": heights})
    loop_figure(result, axes[1:])
    ax, chip, spikes = axes[0], result.chip, result.spikes
    many = len(result.tasks) > 1
    row, ticks, labels = 0, [], []
    cmap = colours("tab10")
    for j, task in enumerate(result.tasks):
        ids = chip.ids(f"j{j}.mem" if many else "mem")
        per = len(ids) // len(task.points)
        m = (spikes.ids >= ids[0]) & (spikes.ids <= ids[-1])
        point = (spikes.ids[m] - ids[0]) // per
        raster(ax, spikes.times_s[m], row + spikes.ids[m] - ids[0], [cmap(p % 10) for p in point], dense=True)
        ticks += [row + per * (k + 0.5) for k in range(len(task.points))]
        labels += [f"{task.joint.name} p{k}: cell {c}" for k, c in enumerate(task.points)]
        row += len(ids)
    ax.set_yticks(ticks, labels, fontsize=6)
    ax.set_ylim(-1, row)
    ax.set_ylabel("memory")
    where = result.settings.memories[0]["runs_on"]
    where = "the chip" if where == "chip" else f"{where}, bridged to the chip by AER events"
    ax.set_title(f"trajectory memory on {where} (the host sent only the cue at t = 0)", fontsize=8, loc="left")
    return fig


@register(LoopResult)
def run_figure(result, ax=None):
    """`memory_loop_figure` for a run whose references came from memories on the chip, else `loop_figure`."""
    return (memory_loop_figure if result.settings.memories else loop_figure)(result, ax)


@register(Comparison)
def side_by_side(comparison, ax=None):
    """Runs of one trajectory under several controllers: each run's joint angle against the
    points, one panel per joint. Drawn on `ax` (one axes per joint), or a new figure; returns the figure."""
    results = comparison.runs
    tasks = results[0].tasks
    fig, axes = figure(ax, (len(tasks), 1), "the comparison (a panel per joint)", (10, 2.6 * len(tasks) + 0.6), 110)
    for j, (task, ax) in enumerate(zip(tasks, axes)):
        for r in results:
            m = r.metrics[j]
            end = f"{m.completion_s:.2f} s" if m.completed else m.status
            ax.plot(r.t_s, r.angle_deg[:, j], color=CONTROLLER_COLOURS.get(r.controller), lw=1.3,
                    label=f"{r.controller}: {end}, {count(m.stops, 'stop')}")
        for p in task.cell_centre_deg(task.points):
            ax.axhline(p, color="tab:blue", lw=0.6, ls=":")
        ax.set_ylabel(f"{task.joint.name} (deg)")
        ax.legend(fontsize=7, loc="best")
        ax.set_title(f"{task.joint.name}: points {list(task.points)} (dotted: cell centres)", fontsize=8, loc="left")
    axes[-1].set_xlabel("time (s)")
    return fig


@register(DemoResult)
def demo_figure(demo, ax=None):
    """The demo's central figure: J1 under every controller (its other figures: `DemoResult.figures`)."""
    return side_by_side(demo.comparison, ax)
