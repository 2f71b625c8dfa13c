"""How large a closed-loop network fits a board: the search behind `spikearm capacity`."""

from ..dynapse2.table import ChipLimitError
from ..network import topologies
from .placement import Board, place

SEARCH_MAX = 1024
"""Sizes are searched up to this; larger is reported as "≥ SEARCH_MAX"."""


def network(coarse, fine, joints, offset=1, fine_threshold=None, redundancy=1):
    """`joints` closed-loop joints of C × F positions (AND units of `redundancy` copies), composed as
    `loop.task.network` composes a run's."""
    nets = [topologies.joint_network(coarse, fine, offset, fine_threshold, redundancy=redundancy)
            for _ in range(joints)]
    return nets[0] if joints == 1 else topologies.joints(nets)


def fits(coarse, fine, joints, chips, monitor=True, redundancy=1) -> bool:
    """Whether `joints` loop joints of C × F (offset 1, or 0 for C = 2; AND units of `redundancy`
    copies) fit a board of `chips` chips."""
    try:
        place(network(coarse, fine, joints, min(1, coarse - 2), redundancy=redundancy), Board(chips, monitor))
        return True
    except ChipLimitError:
        return False


def largest(vary, coarse, fine, joints, chips, monitor=True, redundancy=1):
    """The largest value of `vary` ('coarse', 'fine' or 'joints') that fits, the others held; None if none."""
    sizes = {"coarse": coarse, "fine": fine, "joints": joints}
    low = 2 if vary != "joints" else 1
    test = lambda v: fits(**{**sizes, vary: v}, chips=chips, monitor=monitor, redundancy=redundancy)  # noqa: E731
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
