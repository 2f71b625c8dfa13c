"""One joint's part of a closed-loop run: its range split into C × F cells, its points, its network;
the memory of its points and the task a memory recalls."""

import functools
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..dynapse2.biases import BiasPair
from ..network import memory, topologies
from ..network.redundancy import check_redundancy
from ..network.topologies import joint_network
from ..robot import joints as J

MODE_INPUTS = {1: topologies.DIRECTION_INPUTS["up"], -1: topologies.DIRECTION_INPUTS["down"],
               0: topologies.DIRECTION_INPUTS["stop"]}
"""The reference input a point drives, by its mode (JointTask.modes)."""


@dataclass(frozen=True)
class JointTask:
    """One joint's part of a run: range split into C × F cells, offset, points as coarse cells."""

    joint: J.Joint
    points: tuple
    coarse: int = 4
    fine: int = 4
    offset: int = 1
    range_deg: tuple = None
    fine_threshold: int = None
    start_deg: float = None
    comparator_shunt_gain: tuple = None
    """The comparator core's SHUNT gain `DESC_IGAIN_P` as (coarse, fine); None: the authors'
    (network.parameters.COMPARATOR_CORE). `experiments.tune` finds one for a chip instance."""
    redundancy: int = 1
    """Copies per AND unit of the comparators (network.topologies.COMPARATORS), `signal` their vote;
    with k > 1 and no SHUNT gain given, the comparator core runs at parameters.REDUNDANT_SHUNT_GAIN[k]."""
    kick_bits: tuple = None
    """Each AND unit's SHUNT kick in weight bits (cmpout[0..C-1], then `signal`; network.topologies.with_kicks)
    as `spikearm calibrate-chip` sets them for a chip; None: as built (redundancy 1 only)."""

    def __post_init__(self):
        topologies.check_positions(self.coarse, "coarse positions")
        topologies.check_positions(self.fine, "fine positions")
        topologies.check_offset(self.coarse, self.offset, "clamp")
        if self.offset < 0:
            raise ValueError(f"offset {self.offset} must be ≥ 0: "
                             "the loop shifts ahead in the direction of motion itself")
        lo_lim, hi_lim = self.joint.range_deg
        rng = self.range_deg if self.range_deg is not None else (max(lo_lim, -45.0), min(hi_lim, 45.0))
        lo, hi = (float(v) for v in rng)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(f"{self.joint.name}: range {rng!r} must be two finite angles, low < high (deg)")
        if lo < lo_lim - 1e-9 or hi > hi_lim + 1e-9:
            raise ValueError(f"{self.joint.name}: range [{lo:g}, {hi:g}]° leaves the joint's limits "
                             f"[{lo_lim:.1f}, {hi_lim:.1f}]° (software bounds and DSR limits); "
                             "choose a range inside them")
        object.__setattr__(self, "range_deg", (lo, hi))
        pts = tuple(self.points)
        if not pts:
            raise ValueError(f"{self.joint.name}: the trajectory is empty; give at least one point")
        for p in pts:
            if not isinstance(p, (int, np.integer)) or isinstance(p, bool) or not 0 <= p < self.coarse:
                raise ValueError(f"{self.joint.name}: trajectory point {p!r} "
                                 f"is not a coarse cell 0..{self.coarse - 1}; "
                                 f"points are cell indices (or use degrees in a trajectory file)")
        if any(a == b for a, b in zip(pts, pts[1:])):
            raise ValueError(f"{self.joint.name}: trajectory {list(pts)} repeats a point back to back; drop the repeat")
        object.__setattr__(self, "points", tuple(int(p) for p in pts))
        object.__setattr__(self, "fine_threshold", topologies.check_fine_threshold(self.fine, self.fine_threshold))
        start = self.cell_centre_deg(pts[0]) if self.start_deg is None else float(self.start_deg)
        if not lo <= start <= hi:
            raise ValueError(f"{self.joint.name}: start angle {start:g}° is outside the range [{lo:g}, {hi:g}]°")
        object.__setattr__(self, "start_deg", start)
        check_redundancy(self.redundancy)
        if self.comparator_shunt_gain is not None:
            gain = self.comparator_shunt_gain
            if isinstance(gain, (str, bytes)) or not hasattr(gain, "__len__") or len(gain) != 2:
                raise ValueError(f"{self.joint.name}: comparator SHUNT gain {gain!r} must be a bias pair "
                                 f"(coarse, fine), e.g. (0, 20)")
            pair = BiasPair(*gain)
            object.__setattr__(self, "comparator_shunt_gain", (pair.coarse, pair.fine))
        if self.kick_bits is not None:
            bits = self.kick_bits
            if self.redundancy != 1 or isinstance(bits, (str, bytes)) or len(bits) != self.coarse + 1:
                raise ValueError(f"{self.joint.name}: kick bits {bits!r} must be {self.coarse + 1} weight-bit counts "
                                 f"(one per coarse AND unit, one for signal) of the paper's network (redundancy 1)")
            object.__setattr__(self, "kick_bits", tuple(bits))

    @property
    def coarse_width_deg(self) -> float:
        return (self.range_deg[1] - self.range_deg[0]) / self.coarse

    @property
    def fine_width_deg(self) -> float:
        return self.coarse_width_deg / self.fine

    def cell_centre_deg(self, cell):
        """Centre (deg) of coarse cell `cell` (an index or an array of them)."""
        return self.range_deg[0] + (np.asarray(cell, dtype=float) + 0.5) * self.coarse_width_deg

    def cell_of_deg(self, angle_deg) -> int:
        """The coarse cell an angle (deg) lies in, clamped to the range."""
        return int(np.clip((angle_deg - self.range_deg[0]) // self.coarse_width_deg, 0, self.coarse - 1))

    @property
    def start_cell(self) -> int:
        """The coarse cell the joint starts in: the first command before the network speaks."""
        return self.cell_of_deg(self.start_deg)

    def modes(self) -> tuple:
        """Per point: +1 ahead upwards, −1 ahead downwards, 0 no shift (turning or last point)."""
        pts, out = self.points, []
        prev = self.start_deg
        for k, p in enumerate(pts):
            here = self.cell_centre_deg(p)
            direction = int(np.sign(here - prev)) if here != prev else 0
            nxt = int(np.sign(pts[k + 1] - p)) if k + 1 < len(pts) else 0
            out.append(direction if direction != 0 and nxt == direction else 0)
            prev = here
        return tuple(out)

    def network(self):
        return _joint_spec(self.coarse, self.fine, self.offset, self.fine_threshold, self.comparator_shunt_gain,
                           self.redundancy, self.kick_bits)


@functools.lru_cache(maxsize=64)
def _joint_spec(*args):
    """joint_network(*args), built once: a spec is frozen, and a yield runs the same joints' network
    on every chip instance."""
    return joint_network(*args)


def learn_memory(task, neurons=memory.NEURONS_PER_POINT, source="points", design="gated") -> memory.Memory:
    """The memory of `task`'s points (its cells and modes) by the one-shot rule (network.memory.RULE),
    of `design` (network.memory.DESIGNS); `source` says where the points were demonstrated."""
    memory.check_size(len(task.points), neurons, design)
    synapses = memory.hebbian_synapses(task.points, task.modes(), task.coarse, neurons)
    return memory.Memory(task.points, task.modes(), task.coarse, task.fine, neurons, synapses, source,
                         task.joint.name, task.range_deg, design)


def memory_task(learned, offset=1, fine_threshold=None, comparator_shunt_gain=None, redundancy=1) -> JointTask:
    """The JointTask the memory `learned` recalls: its joint, cells, range and points."""
    return JointTask(J.joint(learned.joint), learned.points, learned.coarse, learned.fine, offset, learned.range_deg,
                     fine_threshold, comparator_shunt_gain=comparator_shunt_gain, redundancy=redundancy)


class Geometry(NamedTuple):
    """Per joint (arrays): range start, fine and coarse cell widths (deg), cells, DSR per degree."""

    lo_deg: np.ndarray
    fine_w_deg: np.ndarray
    coarse_w_deg: np.ndarray
    n_coarse: np.ndarray
    n_fine: np.ndarray
    dsr_per_deg: np.ndarray


class Trajectory(NamedTuple):
    """Per joint: its points (coarse cells) and their modes, padded to the longest, and how many."""

    points: np.ndarray
    modes: np.ndarray
    n_points: np.ndarray


def geometry(tasks) -> Geometry:
    return Geometry(np.array([t.range_deg[0] for t in tasks]), np.array([t.fine_width_deg for t in tasks]),
                    np.array([t.coarse_width_deg for t in tasks]), np.array([t.coarse for t in tasks], np.int64),
                    np.array([t.fine for t in tasks], np.int64), np.array([t.joint.dsr_per_deg for t in tasks]))


def trajectory(tasks) -> Trajectory:
    max_pts = max(len(t.points) for t in tasks)
    points = np.zeros((len(tasks), max_pts), np.int64)
    modes = np.zeros((len(tasks), max_pts), np.int64)
    for j, t in enumerate(tasks):
        points[j, :len(t.points)] = t.points
        modes[j, :len(t.points)] = t.modes()
    return Trajectory(points, modes, np.array([len(t.points) for t in tasks], np.int64))


def comparators(tasks) -> tuple:
    """Per task, its comparator's SHUNT gain and kick bits as set (None: as built), for its results."""
    return tuple((t.comparator_shunt_gain, t.kick_bits) for t in tasks)


def network(tasks):
    """The spec of a run's network: the task's own, or one per joint on cores of their own."""
    return topologies.joints([t.network() for t in tasks]) if len(tasks) > 1 else tasks[0].network()
