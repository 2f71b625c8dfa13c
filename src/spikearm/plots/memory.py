"""The trajectory memory: what was learned, and its recall hit rate against mismatch and against noise."""

import numpy as np

from ..experiments.memory import LearnedMemory, NoiseAnalysis, RecallRates
from ..network.memory import RELAYS
from ..words import count
from .base import figure, register


def _relay_labels(coarse):
    return [f"{relay} {cell}" for relay in RELAYS for cell in range(coarse)]


@register(LearnedMemory)
def learned_figure(learned, ax=None):
    """The learned CAM entries, a panel per role: how many connect each point's population (row:
    from) to each point's (column: to) — for `relay`, to each relay (mode, cell). Drawn on `ax`
    (one axes per role) or a new figure."""
    mem = learned.memory
    roles = list(mem.synapses)
    k = len(mem.points)
    fig, axes = figure(ax, (1, len(roles)), "the learned memory (a panel per role)", (2.6 * len(roles) + 1, 3.0), 110)
    for role, a in zip(roles, axes):
        pairs = np.asarray(mem.synapses[role], int).reshape(-1, 2)
        to_relays = role == "relay"
        labels = _relay_labels(mem.coarse) if to_relays else [str(c) for c in mem.points]
        counts = np.zeros((k, len(labels)))
        np.add.at(counts, (pairs[:, 0] // mem.neurons, pairs[:, 1] if to_relays else pairs[:, 1] // mem.neurons), 1)
        a.imshow(counts, cmap="Blues", origin="upper", aspect="auto")
        a.set_xticks(range(len(labels)), labels, fontsize=5 if to_relays else 6, rotation=90 if to_relays else 0)
        a.set_yticks(range(k), [str(c) for c in mem.points], fontsize=6)
        a.set_title(role, fontsize=8)
        a.set_xlabel("to relay (mode, cell)" if to_relays else "to point (cell)", fontsize=7)
    axes[0].set_ylabel("from point (cell)", fontsize=7)
    fig.suptitle(f"{mem.joint} memory of points {list(mem.points)}: {learned.cam_entries} CAM entries", fontsize=9)
    return fig


@register(NoiseAnalysis)
def memory_noise_figure(analysis, ax=None):
    """Recall hit rate against Poisson noise rate (Hz), a panel per noise target, a line per path
    length. Drawn on `ax` (one axes per target) or a new figure; returns the figure."""
    targets = list(analysis.by_target)
    fig, axes = figure(ax, (1, len(targets)), "the noise figure (a panel per noise target)",
                       (4 * len(targets), 3.4), 110, sharey=True)
    rates = np.array(analysis.rates_hz, float)
    x = np.where(rates > 0, rates, rates[rates > 0].min() / 2 if (rates > 0).any() else 1.0)
    for ax, target in zip(axes, targets):
        for k in analysis.lengths:
            ax.plot(x, [100 * analysis.by_target[target][r][k] for r in analysis.rates_hz], "o-", ms=4,
                    label=count(k, "point"))
        ax.set_xscale("log")
        ax.set_xticks(x, [f"{r:g}" for r in rates])
        ax.set_xlabel(f"Poisson noise on the {target} (Hz{' per neuron' if target == 'memory' else ''})")
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("recall hit rate (%)")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Trajectory memory ({analysis.design} design): every point in order, "
                 f"{count(analysis.instances, 'chip instance')} per point, mismatch CV {analysis.mismatch_cv:g}",
                 fontsize=9)
    return fig


@register(RecallRates)
def memory_mismatch_figure(result, ax=None):
    """Recall hit rate (%) against mismatch CV, a line per path length. Drawn on `ax` or a new
    figure; returns the figure."""
    rates = result.rates
    fig, (ax,) = figure(ax, (1, 1), "the mismatch figure", (5, 3.4), 110)
    cvs = sorted(rates)
    for k in next(iter(rates.values())):
        ax.plot(cvs, [100 * rates[cv][k] for cv in cvs], "o-", ms=4, label=count(k, "point"))
    ax.set_xlabel("device mismatch CV")
    ax.set_ylabel("recall hit rate (%)")
    ax.set_ylim(-3, 103)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"Trajectory memory ({result.design} design) without noise,\n"
                 f"{count(result.instances, 'chip instance')} per point", fontsize=9)
    return fig
