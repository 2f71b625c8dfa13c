"""Studies over many runs: the yield map, a robustness campaign, the controllers' evaluation, a tuning scan."""

import numpy as np

from ..experiments.evaluate import SUMMARISED, Evaluation
from ..experiments.montecarlo import YieldCurves, YieldResult
from ..experiments.robustness import CampaignReport
from ..experiments.tune import TuneScan
from ..words import count
from .base import CONTROLLER_COLOURS, figure, register


def _yield_map(a, fig, result, rows):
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


@register(YieldResult)
def yield_figure(result, ax=None):
    """A yield map: the yield with its 95 % interval against one swept bias (or the network's own
    biases, one point), or a heat map over two."""
    rows = result.to_dict()["points"]
    fig, (a,) = figure(ax, (1, 1), "the yield map", (6.4, 4.2), 110)
    title = f"{result.network}: yield over {count(result.instances, 'instance')} at CV {result.mismatch_cv:g}"
    if len(result.axes) == 2:
        _yield_map(a, fig, result, rows)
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


@register(YieldCurves)
def yield_curves_figure(result, ax=None):
    """The yield with its 95 % interval against mismatch CV or one bias, one curve per redundancy."""
    fig, (a,) = figure(ax, (1, 1), "the yield curves", (6.4, 4.2), 110)
    rows = result.to_dict()["curves"]
    calibrated = result.calibrated or (False,) * len(result.redundancies)
    for k, c, colour in zip(result.redundancies, calibrated, ("tab:red", "tab:blue", "tab:green", "tab:purple")):
        mine = [r for r in rows if (r["redundancy"], r["calibrated"]) == (k, c)]
        xs = [r["mismatch_cv"] if result.axis is None else r["biases"][f"{result.axis.core}:{result.axis.name}"][1]
              for r in mine]
        a.fill_between(xs, [r["ci95"][0] for r in mine], [r["ci95"][1] for r in mine], color=colour, alpha=0.2)
        a.plot(xs, [r["yield"] for r in mine], "o-", color=colour,
               label=f"{count(k, 'copy', 'copies')} per AND unit" + (" (the paper's network)" if k == 1 else "")
               + (", each chip calibrated" if c else ""))
    a.set_ylim(-0.02, 1.02)
    a.set_xlabel("device mismatch (coefficient of variation)" if result.axis is None else result.axis.label)
    a.set_ylabel("yield (every case right)")
    a.legend(fontsize=8, loc="best", title="shaded: 95 % interval", title_fontsize=7)
    n = rows[0]["instances"] if rows else 0
    at = "" if result.axis is None else f" at CV {result.mismatch_cvs[0]:g}"
    chips = "untuned or calibrated" if any(calibrated) else "untuned"
    a.set_title(f"{result.network}: yield of {chips} chips over {count(n, 'instance')} per point{at}", fontsize=9,
                loc="left")
    return fig


def _level_label(level):
    f = level.get("faults", {})
    parts = [f"{k.replace('_', ' ')} {v:g}" for k, v in f.items() if k != "seed" and isinstance(v, float) and v]
    parts += [f"{k.replace('_', ' ')} {v[0]:g}@{v[1]:g}" for k, v in f.items() if isinstance(v, (list, tuple))]
    return "\n".join(parts) or "no faults"


@register(CampaignReport)
def robustness_figure(campaign, ax=None):
    """Completion rate (with its 95 % interval) per fault level of a robustness campaign."""
    report = campaign.to_dict()
    levels = report.get("levels", [report])
    fig, (a,) = figure(ax, (1, 1), "the robustness figure", (max(5.0, 1.1 * len(levels) + 2), 4.0), 110)
    rates = np.array([lv["completion_rate"] for lv in levels])
    lo, hi = (np.array([lv["ci95"][k] for lv in levels]) for k in (0, 1))
    x = np.arange(len(levels))
    a.bar(x, rates, color="tab:green", alpha=0.7)
    a.errorbar(x, rates, yerr=[rates - lo, hi - rates], fmt="none", ecolor="k", capsize=3, lw=0.8)
    a.set_xticks(x, [_level_label(lv) for lv in levels], fontsize=7)
    for k, lv in enumerate(levels):
        bad = lv["limit_violations"] + lv["hangs"]
        a.text(k, max(rates[k], hi[k]) + 0.02, f"{rates[k]:.1%}" + (f"\n{bad} viol./hangs" if bad else ""),
               ha="center", va="bottom", fontsize=7)  # above the interval's cap
    a.set_ylim(0, 1.12)
    a.set_ylabel("trajectories completed in order")
    a.set_title(f"{report['joint']}: {count(report['trajectories'], 'trajectory', 'trajectories')} x "
                f"{count(report['seeds'], 'chip instance')} "
                f"(CV {report['mismatch_cv']:g}{', tuned' if report['tuned'] else ''})", fontsize=9, loc="left")
    return fig


@register(Evaluation)
def evaluation_figure(evaluation, ax=None):
    """Per metric, its distribution under each controller (box: quartiles, whiskers 5–95 %,
    diamond: mean), completion rates in the labels. Drawn on `ax` (one axes per metric), or a new
    figure; returns the figure."""
    fig, axes = figure(ax, (2, 3), "the evaluation (a panel per metric)", (12, 6.5), 110)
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
    runs = count(evaluation.trajectories, "random trajectory", "random trajectories")
    fig.suptitle(f"{', '.join(evaluation.joints)}: {runs}, snn on "
                 f"{count(evaluation.seeds, 'chip instance')}", fontsize=10)
    return fig


@register(TuneScan)
def tune_figure(scan, ax=None):
    """Per joint, which tuning trajectories completed at each fine value of DESC_IGAIN_P (coarse 0),
    the chosen value marked. Drawn on `ax` (one axes per joint) or a new figure."""
    n = len(scan.results)
    fig, axes = figure(ax, (n, 1), "the tuning scan (a panel per joint)", (8, 1.6 * n + 0.8), 110, sharex=True)
    for r, a in zip(scan.results, axes):
        grid = np.array(r.completed, float).T  # (trajectories, fine values)
        a.imshow(grid, cmap="Greens", vmin=0, vmax=1, aspect="auto", origin="lower",
                 extent=(r.fine_values[0] - 0.5, r.fine_values[-1] + 0.5, -0.5, len(r.trajectories) - 0.5))
        a.set_yticks(range(len(r.trajectories)), ["-".join(map(str, t)) for t in r.trajectories], fontsize=7)
        if r.chosen is not None:
            a.axvline(r.chosen[1], color="tab:red", lw=1.2)
        chosen = "none found" if r.chosen is None else f"chosen {r.chosen[0]},{r.chosen[1]}"
        a.set_title(f"{r.task.joint.name}, seed {r.seed}, CV {r.mismatch_cv:g}: green completed; {chosen}",
                    fontsize=8, loc="left")
    axes[-1].set_xlabel("DESC_IGAIN_P fine value (coarse 0)")
    return fig
