"""Place a network spec on a DYNAP-SE2 board: neurons on (chip, core, neuron), tags, CAM, SRAM.

Rules: populations whose cores carry different parameter sets land on different physical cores
(parameters are per core); populations with identical parameter sets share cores and are packed;
`pinned` fixes a logical core onto a physical one. Every source (neuron or input channel) gets,
per target chip, one SRAM destination (core mask) and a tag that is free in every core of that
mask; with monitoring every neuron gets a board-wide unique monitor tag. The board's chips sit
in a line along x; neuron 0 of core 0 of each chip and tag 0 stay unused. Every limit is
checked; a network that does not fit raises PlacementError saying which limit, where, by how
much and what would make it fit.
"""

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ..dynapse2 import limits
from ..dynapse2.table import ChipLimitError, check_cam, table

RESERVED_CORE, RESERVED_NEURON = 0, 0
"""Neuron 0 of core 0 of every chip stays unused, as the authors' scripts keep it ("not working
the first neuron/synapse")."""
RESERVED_TAG = 0
"""Tag 0 is matched by no CAM entry and sent by no source (the authors' scripts keep it for their dummy)."""
HOST_CHIP = 0
"""Input events from the host enter the chip line where chip 0 sits: their x_hop is the target chip."""
MONITOR_TAGS = range(RESERVED_TAG + 1, limits.N_TAGS)
"""Board-wide unique monitor tags, one per neuron."""


def hops(source_chip: int, target_chip: int) -> tuple:
    """(x_hop, y_hop) from one chip to another: a board's chips sit in a line along x."""
    return target_chip - source_chip, 0


def usable_slots(core: int) -> np.ndarray:
    """Neuron indices placement may use in physical (global) core `core`."""
    first = RESERVED_NEURON + 1 if core % limits.CORES_PER_CHIP == RESERVED_CORE else 0
    return np.arange(first, limits.NEURONS_PER_CORE)


class PlacementError(ChipLimitError):
    """A network does not fit the board: the message names the limit, where, by how much, the fix."""


@dataclass(frozen=True)
class Board:
    """A DYNAP-SE2 board of `chips` chips; `monitor` keeps one SRAM destination for monitoring."""

    chips: int = 1
    monitor: bool = True

    def __post_init__(self):
        if not isinstance(self.chips, int) or not 1 <= self.chips <= limits.MAX_CHIPS:
            raise ValueError(f"board chips = {self.chips!r}: a board has 1..{limits.MAX_CHIPS} DYNAP-SE2 chips")

    @property
    def destinations_per_neuron(self) -> int:
        return limits.SRAM_DESTINATIONS_PER_NEURON - (1 if self.monitor else 0)

    @property
    def n_cores(self) -> int:
        return self.chips * limits.CORES_PER_CHIP


@dataclass(frozen=True, eq=False)
class Placement:
    """Where every neuron lives and how every event is routed (global core = chip · 4 + core)."""

    network: object
    board: Board
    table: object  # dynapse2.table.ChipTable of the network (logical cores)
    core_of: np.ndarray  # (n_neurons,) physical global core
    slot_of: np.ndarray  # (n_neurons,) neuron index 0..255 in its core
    physical_core: MappingProxyType  # logical core → tuple of physical cores it uses
    entry_tag: np.ndarray  # per row of `table`: the tag its CAM entries match
    destinations: tuple  # per source id (neurons, then inputs): tuple of (chip, core mask, tag)
    cam_used: np.ndarray  # (n_neurons,) CAM entries used
    monitor_tag: np.ndarray | None  # (n_neurons,) board-wide unique monitor tags (None without monitoring)

    def chip_of(self, ids):
        return self.core_of[ids] // limits.CORES_PER_CHIP

    def usage(self) -> list:
        """Per used physical core: neurons, max/total CAM entries, max SRAM destinations."""
        n = self.table.n_neurons
        sram = np.array([len(d) for d in self.destinations[:n]]) if n else np.zeros(0, int)
        rows = []
        for core in sorted(set(self.core_of.tolist())):
            sel = self.core_of == core
            rows.append({"chip": core // limits.CORES_PER_CHIP, "core": core % limits.CORES_PER_CHIP,
                         "neurons": int(sel.sum()), "cam_max": int(self.cam_used[sel].max()),
                         "cam_total": int(self.cam_used[sel].sum()), "sram_max": int(sram[sel].max())})
        return rows


def _parameter_key(ps):
    return tuple(sorted((k, v.coarse, v.fine) for k, v in ps.values.items()))


def _assign_cores(network, chip_table, board, pinned):
    """Logical cores → physical cores; neurons → (physical core, slot). Packs equal parameter sets."""
    groups = {}  # parameter key → logical cores, in first-use order
    for core in dict.fromkeys(int(c) for c in chip_table.core_of):
        key = ("pinned", core) if core in pinned else _parameter_key(network.core_parameters[core])
        groups.setdefault(key, []).append(core)
    free = [c for c in range(board.n_cores) if c not in pinned.values()]
    for logical, physical in pinned.items():
        if not isinstance(physical, int) or not 0 <= physical < board.n_cores:
            raise PlacementError(f"pinned core {logical} → {physical!r}: the board has physical cores "
                                 f"0..{board.n_cores - 1} ({board.chips} chip(s)); pin inside them or add chips")
    core_of = np.empty(chip_table.n_neurons, np.int64)
    slot_of = np.empty(chip_table.n_neurons, np.int64)
    physical_core = {}
    for key, logical_cores in groups.items():
        ids = np.flatnonzero(np.isin(chip_table.core_of, logical_cores))
        if key[0] == "pinned":
            physical = pinned[logical_cores[0]]
            room = len(usable_slots(physical))
            if len(ids) > room:
                raise PlacementError(
                    f"core {logical_cores[0]} is pinned to physical core {physical} but holds "
                    f"{len(ids)} neurons, {len(ids) - room} more than the {room} it has free"
                    f"{' (neuron 0 of core 0 is reserved)' if room < limits.NEURONS_PER_CORE else ''}; "
                    f"unpin it or split its populations")
            cores = [physical]
        else:  # prefer the cores with the same index in their chip (the calibration is per core index)
            index = logical_cores[0] % limits.CORES_PER_CHIP
            ranked = sorted(free, key=lambda c: (c % limits.CORES_PER_CHIP != index, c))
            cores, left = [], len(ids)
            for c in ranked:
                if left <= 0:
                    break
                cores.append(c)
                left -= len(usable_slots(c))
            if left > 0:
                raise PlacementError(
                    f"out of cores: {chip_table.name_of(int(ids[len(ids) - left]))} "
                    f"needs {-(-left // limits.NEURONS_PER_CORE)} more core(s) than the {board.n_cores} of a "
                    f"{board.chips}-chip board leave free (each distinct parameter set needs its own cores, "
                    f"{limits.NEURONS_PER_CORE} neurons each, neuron 0 of core 0 reserved); use more chips "
                    f"(up to {limits.MAX_CHIPS}) or fewer/smaller populations")
            for c in cores:
                free.remove(c)
        core_slots = [(c, slot) for c in cores for slot in usable_slots(c)][:len(ids)]
        core_of[ids] = [c for c, _ in core_slots]
        slot_of[ids] = [slot for _, slot in core_slots]
        for lc in logical_cores:
            physical_core[lc] = tuple(cores)
    return core_of, slot_of, physical_core


def place(network, board: Board = Board(), pinned=None) -> Placement:
    """Place `network` on `board`; `pinned` = {logical core: physical global core}."""
    pinned = dict(pinned or {})
    chip_table = table(network)
    core_of, slot_of, physical_core = _assign_cores(network, chip_table, board, pinned)
    n = chip_table.n_neurons
    check_cam(chip_table)
    cam_used = chip_table.cam_entries()
    # fan-out: per source, the physical cores its targets live on, grouped by chip
    post_core = core_of[chip_table.post]
    pairs = np.unique(np.stack([chip_table.pre, post_core], 1), axis=0) if len(post_core) else np.zeros((0, 2), int)
    used = np.zeros((board.n_cores, limits.N_TAGS), bool)
    used[:, RESERVED_TAG] = True
    n_sources = n + chip_table.n_inputs
    destinations = [() for _ in range(n_sources)]
    tag_of = {}  # (source, physical core) → tag
    starts = np.searchsorted(pairs[:, 0], np.arange(n_sources + 1)) if len(pairs) else np.zeros(n_sources + 1, int)
    for src in range(n_sources):
        cores = pairs[starts[src]:starts[src + 1], 1]
        if not cores.size:
            continue
        chips = np.unique(cores // limits.CORES_PER_CHIP)
        if src < n and len(chips) > board.destinations_per_neuron:
            raise PlacementError(
                f"SRAM full: {chip_table.name_of(src)} projects to {len(chips)} chips but a neuron has "
                f"{board.destinations_per_neuron} destination(s) left "
                f"({limits.SRAM_DESTINATIONS_PER_NEURON}{' minus one kept for monitoring' if board.monitor else ''}); "
                f"place its targets on fewer chips"
                + (" or give up monitoring (monitor=False)" if board.monitor else ""))
        dest = []
        for chip in chips:
            on_chip = cores[cores // limits.CORES_PER_CHIP == chip]
            free = np.flatnonzero(~used[on_chip].any(axis=0))
            if not free.size:
                raise PlacementError(
                    f"tags exhausted: {chip_table.name_of(src)} needs a tag free in chip {chip} cores "
                    f"{sorted((on_chip % limits.CORES_PER_CHIP).tolist())}, but all {limits.N_TAGS - 1} usable tags "
                    f"(tag {RESERVED_TAG} is reserved) are taken there; "
                    f"spread the populations that project there over more cores or chips")
            tag = int(free[0])
            used[on_chip, tag] = True
            mask = sum(1 << int(c % limits.CORES_PER_CHIP) for c in on_chip)
            dest.append((int(chip), mask, tag))
            for c in on_chip:
                tag_of[(src, int(c))] = tag
        destinations[src] = tuple(dest)
    entry_tag = np.array([tag_of[(int(p), int(c))] for p, c in zip(chip_table.pre, post_core)], np.int64)
    return Placement(network, board, chip_table, core_of, slot_of, MappingProxyType(physical_core), entry_tag,
                     tuple(destinations), cam_used, _monitor_tags(board, n))


def _monitor_tags(board, n_neurons):
    """One board-wide unique monitor tag per neuron, or None without monitoring."""
    if not board.monitor:
        return None
    if n_neurons > len(MONITOR_TAGS):
        raise PlacementError(
            f"monitoring: {n_neurons} neurons need board-wide unique monitor tags, {n_neurons - len(MONITOR_TAGS)} "
            f"more than the {len(MONITOR_TAGS)} there are ({MONITOR_TAGS.start}..{MONITOR_TAGS.stop - 1}); "
            f"give up monitoring (monitor=False, --no-monitor) or place a smaller network")
    return np.arange(n_neurons) + MONITOR_TAGS.start
