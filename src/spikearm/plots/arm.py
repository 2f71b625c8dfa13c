"""The arm: the joint model against recordings of the real arm, and the arm following a run (GIF)."""

import numpy as np

from ..experiments.arm_replay import GOAL_RMS_DEG, GROUPS, REPLAY_JOINTS, DatasetReplay, JointFits, Replay
from ..robot import kinematics
from .base import figure, register


@register(Replay)
def arm_replay_figure(replay, ax=None):
    """The real arm's recorded angles (dots) against the joint model's replay (line), a panel per
    joint. Drawn on `ax` (one axes per joint), or a new figure; returns the figure."""
    n = len(replay.joints)
    fig, axes = figure(ax, (n, 1), "the replay (a panel per joint)", (10, 2.4 * n + 0.6), 110, sharex=True)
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


@register(JointFits)
def joint_fit_figure(fits, ax=None):
    """Per joint fitted, its mean RMS error (deg) over the recordings before and after the fit."""
    fig, (a,) = figure(ax, (1, 1), "the joint fit", (max(4.0, 1.2 * len(fits.joints) + 2), 3.4), 110)
    x = np.arange(len(fits.joints))
    a.bar(x - 0.2, fits.before_deg, 0.4, color="0.6", label="joint table")
    a.bar(x + 0.2, fits.after_deg, 0.4, color="tab:orange", label="fitted")
    a.set_xticks(x, list(fits.joints))
    a.set_ylabel("mean RMS error (deg)")
    a.legend(fontsize=8)
    return fig


@register(DatasetReplay)
def dataset_replay_figure(dataset, ax=None):
    """Per joint, the mean RMS error (bars, deg) of each group of recordings (fitted, held out,
    multi-joint) and each recording's (dots), against the goal's line."""
    fig, (a,) = figure(ax, (1, 1), "the dataset replay", (7.5, 3.6), 110)
    means, width = dataset.means_deg(), 0.26
    colours = {"fitted": "0.6", "held out": "tab:blue", "multi-joint": "tab:orange"}
    for g, group in enumerate(GROUPS):
        x = np.arange(len(REPLAY_JOINTS)) + (g - 1) * width
        a.bar(x, [means[n].get(group, np.nan) for n in REPLAY_JOINTS], width, color=colours[group], label=group)
        for k, name in enumerate(REPLAY_JOINTS):
            errors = [e[name] for grp, _, e in dataset.rows if grp == group and name in e]
            a.plot(np.full(len(errors), x[k]), errors, ".", color="k", ms=2.5)
    a.axhline(GOAL_RMS_DEG, color="tab:red", lw=0.8, ls="--", label=f"goal {GOAL_RMS_DEG:g}°")
    a.set_xticks(np.arange(len(REPLAY_JOINTS)), list(REPLAY_JOINTS))
    a.set_ylabel("RMS error (deg)")
    a.legend(fontsize=7, ncol=4, loc="upper left")
    return fig


def arm_animation(result, ax=None, fps=20, max_s=None):
    """The arm (DH chain J1..J4, side and top views) following a LoopResult's joint angles at `fps`
    frames per second of run time, up to `max_s`. Drawn on `ax` (two axes: side, top), or a new
    figure; returns the animation (`save` it as a GIF)."""
    from matplotlib.animation import (
        FuncAnimation,  # here: importing spikearm does not import matplotlib
    )

    if not fps > 0:
        raise ValueError(f"fps {fps!r} must be > 0 frames per second, e.g. 20")
    names = [t.joint.name for t in result.tasks]
    if not any(n in kinematics.ARM_JOINTS for n in names):
        raise ValueError(f"joints {names} have no DH links to draw; animate a run that includes one of J1..J4")
    stop = result.t_s[-1] if max_s is None else min(max_s, result.t_s[-1])
    frames = np.searchsorted(result.t_s, np.arange(0.0, stop + 1e-9, 1.0 / fps))
    angles = np.zeros((len(frames), len(kinematics.ARM_JOINTS)))
    for j, n in enumerate(names):
        if n in kinematics.ARM_JOINTS:
            angles[:, kinematics.ARM_JOINTS.index(n)] = result.angle_deg[frames, j]
    pts = kinematics.link_points_m(angles)
    fig, (side, top) = figure(ax, (1, 2), "the arm animation (side, top)", (8, 4), 100, layout=None)
    _views(side, top)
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


def _views(side, top, reach=0.9):
    """The two views of the arm (m), `reach` around the base."""
    for view, title in ((side, "side (x–z)"), (top, "top (x–y)")):
        view.set_aspect("equal")
        view.set_xlim(-reach, reach)
        view.set_ylim(-reach * 0.6 if view is side else -reach, reach)
        view.set_title(title, fontsize=9)
        view.set_xlabel("x (m)", fontsize=8)
        view.set_ylabel("z (m)" if view is side else "y (m)", fontsize=8)
        view.grid(color="0.92")
