"""What every figure shares: the one way from a result to its figure (`plot`, chosen by the
result's type from the functions `register`ed for it), the axes a figure draws on, the raster,
and `save`. matplotlib is imported only when a figure is drawn (importing spikearm stays light)."""

from pathlib import Path

import numpy as np

from ..io import atomic_path, check_writable
from ..progress import bar

_DRAWERS = {}
"""Result type → the function drawing its figure (`register`)."""


def register(result_type):
    """Decorator: the function `draw(result, ax=None) -> Figure` is `plot`'s for results of `result_type`."""
    def add(draw):
        _DRAWERS[result_type] = draw
        return draw
    return add


def plot(result, ax=None):
    """The figure of `result`, drawn by the function registered for its type on `ax` (the axes
    it takes, or an empty figure) or a new figure; returns the figure."""
    for kind in type(result).__mro__:
        if kind in _DRAWERS:
            return _DRAWERS[kind](result, ax)
    raise ValueError(f"no figure for a {type(result).__name__}: plot draws "
                     f"{', '.join(sorted(k.__name__ for k in _DRAWERS))}")


def pyplot():
    import matplotlib.pyplot as plt  # here, not at the top: importing spikearm does not import matplotlib

    return plt


def figure(ax, shape, what, figsize, dpi, layout="tight", **subplots):
    """The figure and its axes (`shape` = (rows, columns), flattened) to draw `what` on: a new
    figure when `ax` is None, new axes in `ax` when it is an empty Figure, else `ax` itself."""
    plt = pyplot()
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


def raster(ax, times, rows, colour, dense=False):
    """Spikes as ticks: at `times` (x), on `rows` (y), in `colour` (one, or one per spike);
    `dense` (a whole run): thinner ticks, drawn as an image in vector files."""
    size, width = (2, 0.5) if dense else (6, 0.8)
    ax.scatter(times, rows, s=size, marker="|", color=colour, linewidths=width, rasterized=dense)


MAX_WIDTH_PX = 2000
"""The widest a figure is drawn (px): it stays readable on a screen at normal size."""
OUTPUTS = ("cmpout", "signal")
"""The populations whose one or two spikes answer a case: marked over a raster (output_spikes)."""


def case_width_in(n_cases, dpi, per_case_in=0.9, base_in=4.0):
    """A raster's width (in) for `n_cases` side by side at `dpi`, at most MAX_WIDTH_PX."""
    return min(base_in + per_case_in * n_cases, MAX_WIDTH_PX / dpi)


def output_spikes(ax, times, rows):
    """A network's output spikes (`signal`, a comparator's outputs), drawn over its raster so that
    one or two of them stand out: red triangles."""
    ax.scatter(times, rows, s=14, marker="v", color="tab:red", edgecolors="k", linewidths=0.3, zorder=3)


def row_labels(ax, spans, fontsize):
    """Label a raster's rows by population, `spans` = (name, first row, rows) in order: neighbours
    too close to label apart at `fontsize` (pt) share one label ("first…last")."""
    bbox = ax.get_window_extent().transformed(ax.figure.dpi_scale_trans.inverted())
    lo, hi = ax.get_ylim()
    rows_per_pt = (hi - lo) / max(bbox.height * 72, 1.0)
    gap = 1.3 * fontsize * rows_per_pt
    groups = []
    for name, first, rows in spans:
        if groups and groups[-1][2] - groups[-1][1] < gap:
            groups[-1] = (groups[-1][0] + [name], groups[-1][1], first + rows)
        else:
            groups.append(([name], first, first + rows))
    ticks = [(start + stop - 1) / 2 for _, start, stop in groups]
    labels = [names[0] if len(names) == 1 else f"{names[0]}…{names[-1]}" for names, _, _ in groups]
    ax.set_yticks(ticks, labels, fontsize=fontsize)


def colours(name="tab20"):
    """The colour map populations are told apart by."""
    return pyplot().get_cmap(name)


SAVED_AS = {"figure": ".png", "animation": ".gif"}
"""The file type each kind of drawing is written as."""


def check_path(path, kind):
    """`path`, if `save` writes a `kind` ("figure" or "animation") there (`io.check_writable`); else a ValueError."""
    suffix = SAVED_AS[kind]
    if Path(path).suffix.lower() != suffix:
        raise ValueError(f"cannot save a {kind} as {str(path)!r}: a {kind} is written as {suffix}; "
                         f"name the file *{suffix}")
    check_writable(path)
    return path


def save(drawing, path):
    """Write `drawing` (a Figure as PNG, an animation as GIF) to `path` whole or not at all, then
    close its figure (left open if the write fails, to be saved elsewhere); returns `path`."""
    plt = pyplot()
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
            with bar(desc=f"render {Path(path).name}", unit="frame", leave=False) as frames:
                def step(i, n):
                    frames.total = n
                    frames.update(1)
                drawing.save(tmp, writer="pillow", progress_callback=step)
        else:
            fig.savefig(tmp, format="png")
    plt.close(fig)
    return path


def header(items: dict) -> str:
    """`{"positions": 4, "offset": 1}` → "positions 4, offset 1"."""
    return ", ".join(f"{k} {v}" for k, v in items.items())


CONTROLLER_COLOURS = {"snn": "tab:green", "lookahead": "tab:olive", "direct": "tab:purple", "stepped": "tab:gray"}
