"""Spec + parameters + mismatch seed → the arrays the engine steps (built once per chip instance).

Equations and units: docs/model.md. Neuron ids are global, in the order of the spec's
non-virtual populations; presynaptic ids ≥ n_neurons are the virtual (input) channels.
"""

from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

import numpy as np

from . import limits, mismatch
from .calibration import CALIBRATION, Calibration

N_DENDRITES = len(limits.DENDRITES)


@dataclass(frozen=True, eq=False)
class ChipArrays:
    """Per-neuron circuit values (SI units) and the synapse table, sorted by presynaptic id."""

    n_neurons: int
    n_inputs: int
    neuron_slices: MappingProxyType  # population name → slice of neuron ids
    input_slices: MappingProxyType  # virtual population name → slice of input channels
    leak_A: np.ndarray
    gain_A: np.ndarray
    threshold_A: np.ndarray
    dc_A: np.ndarray
    tau_mem_s: np.ndarray
    refractory_s: np.ndarray
    nmda_threshold_A: np.ndarray
    synapse_tau_s: np.ndarray  # (4, n_neurons), dendrites in limits.DENDRITES order
    ahp_tau_s: np.ndarray
    ahp_jump_A: np.ndarray
    pulse_s: np.ndarray  # how long an event's pulse charges this neuron's synapses (nominal width of its core)
    syn_ptr: np.ndarray  # (n_neurons + n_inputs + 1,) CSR row pointers by presynaptic id
    syn_post: np.ndarray
    syn_dendrite: np.ndarray
    syn_jump_A: np.ndarray
    syn_delay_s: np.ndarray

    @property
    def n_synapses(self) -> int:
        return len(self.syn_post)

    def ids(self, population: str) -> np.ndarray:
        """Global neuron ids of a (non-virtual) population."""
        if population not in self.neuron_slices:
            raise KeyError(f"no neuron population {population!r}; have: {', '.join(self.neuron_slices)}")
        s = self.neuron_slices[population]
        return np.arange(s.start, s.stop)

    def channels(self, population: str) -> np.ndarray:
        """Input channel numbers of a virtual population."""
        if population not in self.input_slices:
            raise KeyError(f"no input population {population!r}; have: {', '.join(self.input_slices)}")
        s = self.input_slices[population]
        return np.arange(s.start, s.stop)


def _tau_s(capacitance_F, kappa, current_A):
    with np.errstate(divide="ignore"):
        return np.where(current_A > 0, limits.U_T_V / kappa * capacitance_F / np.maximum(current_A, 1e-30), np.inf)


def _pulse_s(capacitance_F, current_A):
    with np.errstate(divide="ignore"):
        return np.where(current_A > 0, limits.V_TH_V * capacitance_F / np.maximum(current_A, 1e-30), np.inf)


def _dpi_jump_ratio(i_gain_A, i_tau_A, pulse_s, tau_s):
    """Current jump of a DPI per ampere of weight for one input pulse: (I_gain/I_tau)(1 − e^(−t_pulse/τ))."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(i_tau_A > 0, i_gain_A / np.maximum(i_tau_A, 1e-30), 0.0)
        charge = np.where(np.isfinite(pulse_s), -np.expm1(-pulse_s / tau_s), 1.0)
    return ratio * charge


@dataclass(frozen=True, eq=False)
class ChipTable:
    """What a configured chip holds, however it was described: every neuron's core (and that
    core's parameter set) and its CAM as rows of `repeat` identical consecutive entries, in CAM
    order per neuron.

    Presynaptic ids ≥ n_neurons are input channels. Built from a spec (`table`) or from an
    exported configuration (`spikearm.hardware.configuration.table`); `build` makes arrays of it.
    """

    neuron_slices: Mapping[str, slice]
    input_slices: Mapping[str, slice]
    core_of: np.ndarray  # (n_neurons,) global core of each neuron
    core_parameters: Mapping  # global core → ParameterSet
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

    def first_slot(self) -> np.ndarray:
        """Each row's first CAM slot in its neuron (rows in table order fill slots 0, 1, ...)."""
        order = np.argsort(self.post, kind="stable")
        ends = np.cumsum(self.repeat[order])
        starts_of_post = np.concatenate([[0], np.cumsum(self.cam_entries())[:-1]])
        first = np.empty(len(order), np.int64)
        first[order] = ends - self.repeat[order] - starts_of_post[self.post[order]]
        return first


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
    return ChipTable(MappingProxyType(neuron_slices), MappingProxyType(input_slices), core_of,
                     MappingProxyType(dict(network.core_parameters)), **columns(cols))


def columns(cols: dict) -> dict:
    """Lists of column pieces → the ChipTable's arrays."""
    return {k: np.concatenate(v).astype(COLUMNS[k]) if len(v) else np.zeros(0, COLUMNS[k]) for k, v in cols.items()}


ENTRY_CHUNK = 1 << 20
"""CAM entries whose mismatch factors are drawn at a time (memory stays O(chunk))."""


DELAY_PARAMETERS = {(True, False): "SYPD_DLY0_P", (False, True): "SYPD_DLY1_P", (True, True): "SYPD_DLY2_P"}
"""The delay current an entry uses, by its (precise, mismatched) delay flags."""


def build(network, seed: int = 0, mismatch_cv: float = mismatch.DEFAULT_CV, calibration: Calibration = CALIBRATION) -> ChipArrays:
    """Turn a spec (or a ChipTable) into engine arrays for one chip instance (mismatch frozen by `seed`).

    Draws (so that a spec and its exported configuration give the same instance): each per-neuron
    circuit value over all neurons from the seed's stream, at CV × calibration.neuron_mismatch;
    one weight, one pulse-extender and one delay factor per CAM entry, at CV, in (neuron, slot)
    order, from three streams of their own."""
    mismatch.check_cv(mismatch_cv)
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed {seed!r} must be an integer ≥ 0")
    chip = network if isinstance(network, ChipTable) else table(network)
    rng = np.random.default_rng(seed)
    draw = lambda shape: mismatch.factors(rng, mismatch_cv * calibration.neuron_mismatch, shape)  # noqa: E731
    n, m = chip.n_neurons, chip.n_inputs
    cores = sorted(chip.core_parameters)
    row_of = np.searchsorted(cores, chip.core_of)  # each neuron's core, as an index into `cores`

    def core_currents(name):
        """Nominal current of `name` on each of `cores` (A)."""
        return np.array([chip.core_parameters[c].current_A(name) for c in cores], dtype=float)

    def per_neuron(name):
        """Nominal current of `name` for each neuron's core (A)."""
        return core_currents(name)[row_of]

    def per_core(table_, key=lambda c: c):
        """A calibration factor by core index within its chip (the recorded chip's bias generators)."""
        return np.array([table_.get(key(int(c) % limits.CORES_PER_CHIP), 1.0) for c in cores])[row_of]

    leak = calibration.leak * per_neuron("SOIF_LEAK_N") * draw(n)
    gain = per_neuron("SOIF_GAIN_N") * draw(n)
    threshold = per_neuron("SOIF_SPKTHR_P") * draw(n)
    dc = per_neuron("SOIF_DC_P") * draw(n)
    refr = (calibration.refractory * per_core(calibration.core_refractory)
            * _pulse_s(limits.C_REF_F, per_neuron("SOIF_REFR_N") * draw(n)))
    nmda_thr = per_neuron("DENM_NMREV_N") * draw(n)
    pulse = calibration.pulse_extension * _pulse_s(limits.C_PULSE_F, per_neuron("SYPD_EXT_N"))  # each CAM entry's own charge below

    syn_tau = np.empty((N_DENDRITES, n))
    syn_gain_ratio = np.empty((N_DENDRITES, n))
    prefixes = {"AMPA": ("DEAM_ETAU_P", "DEAM_EGAIN_P"), "NMDA": ("DENM_ETAU_P", "DENM_EGAIN_P"),
                "GABA": ("DEGA_ITAU_P", "DEGA_IGAIN_P"), "SHUNT": ("DESC_ITAU_P", "DESC_IGAIN_P")}
    for d, dendrite in enumerate(limits.DENDRITES):
        tau_name, gain_name = prefixes[dendrite]
        i_tau = per_neuron(tau_name) * draw(n)
        i_gain = per_neuron(gain_name) * draw(n)
        core_tau = per_core(calibration.core_synapse_tau, lambda c: (c, dendrite))
        syn_tau[d] = calibration.synapse_tau * core_tau * _tau_s(limits.DENDRITE_CAPACITANCE_F[dendrite], limits.KAPPA_P, i_tau)
        core_eff = per_core(calibration.core_efficacy, lambda c: (c, dendrite))
        syn_gain_ratio[d] = calibration.efficacy[dendrite] * core_eff * _dpi_jump_ratio(i_gain, i_tau, np.inf, syn_tau[d])

    ahp_tau = _tau_s(limits.C_AHP_F, limits.KAPPA_P, per_neuron("SOAD_TAU_P") * draw(n))
    ahp_jump = _dpi_jump_ratio(per_neuron("SOAD_GAIN_P") * draw(n), per_neuron("SOAD_TAU_P"),
                               _pulse_s(limits.C_PULSE_F, per_neuron("SOAD_PWTAU_N") * draw(n)), ahp_tau)
    ahp_jump = ahp_jump * per_neuron("SOAD_W_N") * draw(n)

    # synapses: every CAM entry has its own weight, pulse-extender and mismatched-delay factor,
    # drawn in (neuron, slot) order from their own streams, so any grouping of entries into rows
    # (a spec, an exported configuration) gives the same instance
    streams = [np.random.default_rng([seed, k]) for k in (1, 2, 3)]
    base_w = np.stack([core_currents(f"SYAM_W{k}_P") for k in range(limits.WEIGHT_BITS)], axis=1)
    core_row = row_of[chip.post]
    bits = (chip.weight_mask[:, None] >> np.arange(limits.WEIGHT_BITS)) & 1
    row_w = (bits * base_w[core_row]).sum(axis=1) * syn_gain_ratio[chip.dendrite, chip.post]
    row_delay = np.zeros(len(chip.post))
    for flags, name in DELAY_PARAMETERS.items():
        sel = (chip.precise_delay == flags[0]) & (chip.mismatched_delay == flags[1])
        if sel.any():
            i_dly = core_currents(name)[core_row[sel]]
            row_delay[sel] = _pulse_s(calibration.delay_capacitance_F, i_dly)
    order = np.lexsort((chip.first_slot(), chip.post))
    pres, posts, dends, jumps, delays = [], [], [], [], []
    ends = np.cumsum(chip.repeat[order])
    start = 0
    while start < len(order):  # rows in (neuron, slot) order, about ENTRY_CHUNK entries at a time
        stop = int(np.searchsorted(ends, (ends[start - 1] if start else 0) + ENTRY_CHUNK, side="right"))
        stop = max(stop, start + 1)
        rows = order[start:stop]
        rep = chip.repeat[rows]
        w_f, p_f, d_f = (mismatch.factors(g, mismatch_cv, int(rep.sum())) for g in streams)
        of = np.repeat(np.arange(len(rows)), rep)
        post_e, dend_e = chip.post[rows][of], chip.dendrite[rows][of]
        entry_pulse = pulse[post_e] / p_f  # t_pulse ∝ 1 / I_ext
        charge = np.where(np.isfinite(entry_pulse), -np.expm1(-entry_pulse / syn_tau[dend_e, post_e]), 1.0)
        entry_jump = row_w[rows][of] * w_f * charge
        spread = chip.mismatched_delay[rows]
        fixed = ~spread[of]  # entries of one row act as one synapse (sum of jumps) ...
        starts = np.concatenate([[0], np.cumsum(rep)[:-1]])
        summed = np.add.reduceat(np.where(fixed, entry_jump, 0.0), starts) if len(rows) else np.zeros(0)
        keep = ~spread
        pres.append(chip.pre[rows][keep]); posts.append(chip.post[rows][keep]); dends.append(chip.dendrite[rows][keep])
        jumps.append(summed[keep]); delays.append(row_delay[rows][keep])
        mm = ~fixed  # ... unless their delays are mismatched: then each entry is its own synapse
        pres.append(chip.pre[rows][of][mm]); posts.append(post_e[mm]); dends.append(dend_e[mm])
        jumps.append(entry_jump[mm]); delays.append((row_delay[rows][of] * d_f)[mm])
        start = stop
    cat = lambda parts, dtype: np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype)  # noqa: E731
    pre_s, post_s, dend_s = cat(pres, np.int32), cat(posts, np.int32), cat(dends, np.int8)
    jump, delay = cat(jumps, np.float64), cat(delays, np.float64)
    del pres, posts, dends, jumps, delays
    delay = np.where(np.isfinite(delay), delay, 0.0)
    # synapses that differ only in weight act as one: merge them (sum of jumps)
    order = np.lexsort((delay, dend_s, post_s, pre_s))
    pre_s, post_s, dend_s, delay_s, jump = pre_s[order], post_s[order], dend_s[order], delay[order], jump[order]
    del order, delay
    new = np.ones(len(pre_s), bool)
    new[1:] = ((pre_s[1:] != pre_s[:-1]) | (post_s[1:] != post_s[:-1]) | (dend_s[1:] != dend_s[:-1])
               | (delay_s[1:] != delay_s[:-1]))
    merged_jump = np.bincount(np.cumsum(new) - 1, weights=jump) if len(new) else np.zeros(0)
    pre, post, dend, delay_s = pre_s[new].astype(np.int64), post_s[new], dend_s[new], delay_s[new]
    ptr = np.zeros(n + m + 1, dtype=np.int64)
    np.add.at(ptr, pre + 1, 1)
    f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
    return ChipArrays(
        n_neurons=n, n_inputs=m,
        neuron_slices=MappingProxyType(dict(chip.neuron_slices)), input_slices=MappingProxyType(dict(chip.input_slices)),
        leak_A=f32(leak), gain_A=f32(gain), threshold_A=f32(threshold), dc_A=f32(dc),
        tau_mem_s=f32(_tau_s(limits.C_MEM_F, limits.KAPPA_N, leak)), refractory_s=f32(refr),
        nmda_threshold_A=f32(nmda_thr), synapse_tau_s=f32(syn_tau),
        ahp_tau_s=f32(ahp_tau), ahp_jump_A=f32(ahp_jump), pulse_s=f32(pulse),
        syn_ptr=np.cumsum(ptr), syn_post=post.astype(np.int32), syn_dendrite=dend.astype(np.int8),
        syn_jump_A=f32(merged_jump), syn_delay_s=f32(delay_s),
    )
