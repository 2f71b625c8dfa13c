"""The chip table: what a configured DYNAP-SE2 holds (every neuron's core, parameter set, latches
and CAM entries), made from a network spec; the CAM check; the error every chip limit raises.

Below the builder (`build`) and the hardware layer (`hardware.placement`, `hardware.configuration`),
which both read and write it.
"""

from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

import numpy as np

from . import limits

MODELLED_LATCHES = ("latch_so_dc", "latch_so_adaptation", "latch_denm_nmda")
"""The neuron latches the model simulates, each switching a circuit on: DC injection (SOIF_DC_P),
spike-frequency adaptation (SOAD_*), NMDA voltage gating (DENM_NMREV_N; off, NMDA passes ungated).
The chip's other latches stay off in every network spikearm builds."""


def latches(parameters, has_nmda: bool) -> tuple:
    """The MODELLED_LATCHES a neuron of a core with `parameters` needs, as bools: DC when SOIF_DC_P is on,
    adaptation when SOAD_W_N, SOAD_GAIN_P and SOAD_TAU_P are, NMDA gating when the neuron has NMDA
    synapses and DENM_NMREV_N is on ("on": a fine value above 0)."""
    on = lambda *names: all(parameters.is_on(n) for n in names)  # noqa: E731
    return on("SOIF_DC_P"), on("SOAD_W_N", "SOAD_GAIN_P", "SOAD_TAU_P"), has_nmda and on("DENM_NMREV_N")


@dataclass(frozen=True, eq=False)
class ChipTable:
    """What a configured chip holds, however it was described: every neuron's core (and that
    core's parameter set) and its CAM as rows of `repeat` identical consecutive entries, in CAM
    order per neuron.

    Presynaptic ids ≥ n_neurons are input channels. Built from a spec (`table`) or from an
    exported configuration (`hardware.configuration.table`); `dynapse2.build.from_table` makes a
    chip instance's arrays of it.
    """

    neuron_slices: Mapping[str, slice]
    input_slices: Mapping[str, slice]
    core_of: np.ndarray  # (n_neurons,) global core of each neuron
    core_parameters: Mapping  # global core → ParameterSet
    latches: np.ndarray  # (n_neurons, len(MODELLED_LATCHES)) bool: which modelled circuits each neuron has switched on
    pre: np.ndarray  # one row per run of identical CAM entries
    post: np.ndarray
    dendrite: np.ndarray  # index into limits.DENDRITES
    weight_mask: np.ndarray
    precise_delay: np.ndarray
    mismatched_delay: np.ndarray
    repeat: np.ndarray  # CAM entries of the row

    @property
    def n_neurons(self) -> int:
        return len(self.core_of)

    @property
    def n_inputs(self) -> int:
        return sum(s.stop - s.start for s in self.input_slices.values())

    def cam_entries(self) -> np.ndarray:
        """CAM entries used per neuron."""
        return np.bincount(self.post, weights=self.repeat, minlength=self.n_neurons).astype(np.int64)

    def name_of(self, i: int) -> str:
        """Source id `i` (a neuron, or an input channel when ≥ n_neurons) as the user named it."""
        for names, base in ((self.neuron_slices, 0), (self.input_slices, self.n_neurons)):
            for name, sl in names.items():
                if sl.start <= i - base < sl.stop:
                    return f"{'population' if base == 0 else 'input'} {name!r} " \
                           f"{'neuron' if base == 0 else 'channel'} {i - base - sl.start}"
        return f"source {i}"

    def first_slot(self) -> np.ndarray:
        """Each row's first CAM slot in its neuron (rows in table order fill slots 0, 1, ...)."""
        order = np.argsort(self.post, kind="stable")
        ends = np.cumsum(self.repeat[order])
        starts_of_post = np.concatenate([[0], np.cumsum(self.cam_entries())[:-1]])
        first = np.empty(len(order), np.int64)
        first[order] = ends - self.repeat[order] - starts_of_post[self.post[order]]
        return first


class ChipLimitError(ValueError):
    """A network breaks a DYNAP-SE2 limit: the message names where, the count, the limit and the fix."""


def check_cam(chip: ChipTable) -> None:
    """Every neuron's CAM entries fit the chip's CAM_ENTRIES_PER_NEURON, or ChipLimitError."""
    used = chip.cam_entries()
    over = np.flatnonzero(used > limits.CAM_ENTRIES_PER_NEURON)
    if not over.size:
        return
    i = over[np.argmax(used[over])]
    incoming = chip.post == i
    sources = len(set(zip(chip.pre[incoming].tolist(), chip.dendrite[incoming].tolist())))
    fit_repeat = limits.CAM_ENTRIES_PER_NEURON // max(sources, 1)
    fix = (f"use repeat ≤ {fit_repeat} for its {sources} incoming synapses or give it fewer" if fit_repeat >= 1 else
           f"it has {sources} distinct presynaptic sources, more than {limits.CAM_ENTRIES_PER_NEURON}: "
           f"reduce its fan-in")
    raise ChipLimitError(
        f"CAM full: {chip.name_of(int(i))} needs {used[i]} CAM entries, "
        f"{used[i] - limits.CAM_ENTRIES_PER_NEURON} more than the {limits.CAM_ENTRIES_PER_NEURON} "
        f"a neuron has ({len(over)} neuron(s) over); {fix}")


COLUMNS = {"pre": np.int32, "post": np.int32, "dendrite": np.int8, "weight_mask": np.int8,
           "precise_delay": bool, "mismatched_delay": bool, "repeat": np.int16}
"""Column types of a ChipTable (compact: large networks have millions of rows)."""


def table(network) -> ChipTable:
    """The chip-level table of a spec: connections in order, one row per pair with its `repeat`."""
    neuron_slices, input_slices, n, m = {}, {}, 0, 0
    for p in network.populations:
        if p.virtual:
            input_slices[p.name] = slice(m, m + p.size)
            m += p.size
        else:
            neuron_slices[p.name] = slice(n, n + p.size)
            n += p.size
    core_of = np.empty(n, dtype=np.int64)
    for p in network.neurons:
        core_of[neuron_slices[p.name]] = p.core
    cols = {k: [] for k in COLUMNS}
    for c in network.connections:
        src = network.population(c.source)
        offset = (input_slices[c.source].start + n) if src.virtual else neuron_slices[c.source].start
        k = len(c.pairs)
        cols["pre"].append(c.pairs[:, 0] + offset)
        cols["post"].append(c.pairs[:, 1] + neuron_slices[c.target].start)
        for name, value in (("dendrite", c.dendrite_index), ("weight_mask", c.weight_mask), ("repeat", c.repeat),
                            ("precise_delay", c.precise_delay), ("mismatched_delay", c.mismatched_delay)):
            cols[name].append(np.full(k, value))
    cols = columns(cols)
    has_nmda = np.zeros(n, bool)
    has_nmda[cols["post"][cols["dendrite"] == limits.DENDRITES.index("NMDA")]] = True
    latch = np.zeros((n, len(MODELLED_LATCHES)), bool)
    for core, params in network.core_parameters.items():
        for nmda in (False, True):
            latch[(core_of == core) & (has_nmda == nmda)] = latches(params, nmda)
    return ChipTable(MappingProxyType(neuron_slices), MappingProxyType(input_slices), core_of,
                     MappingProxyType(dict(network.core_parameters)), latches=latch, **cols)


def cam_columns(entries) -> dict:
    """CAM entries read off a chip, (post, pre, dendrite index, weight mask, precise delay,
    mismatched delay) in each neuron's CAM order → the ChipTable's arrays: consecutive identical
    entries of a neuron become one row with their `repeat`."""
    cols, previous = {k: [] for k in COLUMNS}, None
    for entry in entries:
        if entry == previous:
            cols["repeat"][-1] += 1
            continue
        previous = entry
        for name, value in zip(("post", "pre", "dendrite", "weight_mask", "precise_delay", "mismatched_delay"), entry):
            cols[name].append(value)
        cols["repeat"].append(1)
    return {k: np.array(v, dtype=COLUMNS[k]) for k, v in cols.items()}


def columns(cols: dict) -> dict:
    """Lists of column pieces → the ChipTable's arrays."""
    return {k: np.concatenate(v).astype(COLUMNS[k]) if len(v) else np.zeros(0, COLUMNS[k]) for k, v in cols.items()}
