"""All figures. One way from a result to its figure: `plot(result, ax=None)`, drawn by the
function registered for the result's type (`base.register`), on the axes given (or an empty
figure) or a new figure; `save` writes it (PNG), or the arm's animation (GIF). A file per kind of
figure; the only package that imports matplotlib, and only when a figure is drawn."""

from . import board, loop, memory, recordings, studies, sweeps  # noqa: F401 (each registers its figures)
from .arm import arm_animation
from .base import check_path, plot, register, save

__all__ = ["arm_animation", "check_path", "plot", "register", "save"]
