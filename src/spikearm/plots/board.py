"""A network placed on a board: what each core holds (`spikearm capacity`, `spikearm export`)."""

import numpy as np

from ..experiments.board import CapacityReport, ExportResult
from .base import figure, register


def usage_figure(rows, title, ax=None):
    """Per used core (chip.core): its neurons and its neurons' most CAM entries. `rows`: Placement.usage()."""
    fig, (a, b) = figure(ax, (2, 1), "the core usage (neurons, CAM)", (max(5.0, 0.4 * len(rows) + 2), 4.4), 110,
                         sharex=True)
    x = np.arange(len(rows))
    a.bar(x, [u["neurons"] for u in rows], color="tab:blue")
    a.set_ylabel("neurons")
    b.bar(x, [u["cam_max"] for u in rows], color="tab:orange")
    b.set_ylabel("CAM entries,\nmost per neuron")
    b.set_xticks(x, [f"{u['chip']}.{u['core']}" for u in rows], fontsize=6)
    b.set_xlabel("chip.core")
    a.set_title(title, fontsize=9, loc="left")
    return fig


@register(CapacityReport)
def capacity_figure(report, ax=None):
    return usage_figure(report.usage, f"C={report.coarse} F={report.fine} joints={report.joints} on "
                        f"{report.board.chips} chip(s)", ax)


@register(ExportResult)
def export_figure(result, ax=None):
    return usage_figure(result.usage, f"{result.path} ({result.fmt})", ax)
