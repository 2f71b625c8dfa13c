"""How large a paper interpolator fits a board: the search behind `spikearm capacity`."""

from ..network import topologies
from .placement import Board, PlacementError, place

SEARCH_MAX = 1024
"""Sizes are searched up to this; larger is reported as "≥ SEARCH_MAX"."""


def network(coarse, fine, joints, repeat=topologies.REPEAT):
    nets = [topologies.interpolator(coarse, fine, 1 if coarse > 2 else 0, repeat=repeat) for _ in range(joints)]
    return nets[0] if joints == 1 else topologies.joints(nets)


def fits(coarse, fine, joints, chips, repeat=topologies.REPEAT) -> bool:
    try:
        place(network(coarse, fine, joints, repeat), Board(chips))
        return True
    except PlacementError:
        return False


def largest(vary, coarse, fine, joints, chips, repeat=topologies.REPEAT):
    """The largest value of `vary` ('coarse', 'fine' or 'joints') that fits, the others held; None if none."""
    sizes = {"coarse": coarse, "fine": fine, "joints": joints}
    low = 2 if vary != "joints" else 1
    test = lambda v: fits(**{**sizes, vary: v}, chips=chips, repeat=repeat)  # noqa: E731
    if not test(low):
        return None
    hi = low
    while hi < SEARCH_MAX and test(min(hi * 2, SEARCH_MAX)):
        hi = min(hi * 2, SEARCH_MAX)
    if hi >= SEARCH_MAX:
        return SEARCH_MAX
    lo, hi = hi, min(hi * 2, SEARCH_MAX)  # lo fits, hi does not
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if test(mid) else (lo, mid)
    return lo
