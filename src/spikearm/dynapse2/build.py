"""Chip table + mismatch seed + calibration → the arrays the engine steps (built once per chip instance).

Equations and units: docs/model.md. Neuron ids are global, in the order of the spec's
non-virtual populations; presynaptic ids ≥ n_neurons are the virtual (input) channels.
"""

from dataclasses import dataclass
from types import MappingProxyType
from typing import NamedTuple

import numpy as np

from . import limits, mismatch
from .calibration import CALIBRATION, Calibration
from .table import ChipTable

N_DENDRITES = len(limits.DENDRITES)


@dataclass(frozen=True, eq=False)
class Layout:
    """Which neuron ids and input channels each population has."""

    n_neurons: int
    n_inputs: int
    neuron_slices: MappingProxyType  # population name → slice of neuron ids
    input_slices: MappingProxyType  # virtual population name → slice of input channels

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


@dataclass(frozen=True, eq=False)
class ChipArrays(Layout):
    """Per-neuron circuit values (SI units) and the synapse table, sorted by presynaptic id."""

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


ENTRY_CHUNK = 1 << 20
"""CAM entries whose mismatch factors are drawn at a time (memory stays O(chunk))."""


DELAY_PARAMETERS = {(True, False): "SYPD_DLY0_P", (False, True): "SYPD_DLY1_P", (True, True): "SYPD_DLY2_P"}
"""The delay current an entry uses, by its (precise, mismatched) delay flags."""


class _Cores(NamedTuple):
    """The cores a chip table uses and the nominal bias currents of their parameter sets."""

    table: ChipTable
    cores: list  # global core ids, sorted
    row_of: np.ndarray  # each neuron's core, as an index into `cores`

    @classmethod
    def of(cls, chip: ChipTable) -> "_Cores":
        cores = sorted(chip.core_parameters)
        return cls(chip, cores, np.searchsorted(cores, chip.core_of))

    def currents_A(self, name) -> np.ndarray:
        """Nominal current of parameter `name` on each of `cores` (A)."""
        return np.array([self.table.core_parameters[c].current_A(name) for c in self.cores], dtype=float)

    def per_neuron_A(self, name) -> np.ndarray:
        """Nominal current of parameter `name` for each neuron's core (A)."""
        return self.currents_A(name)[self.row_of]

    def per_neuron_factor(self, factors, key=lambda c: c) -> np.ndarray:
        """A calibration factor for each neuron, looked up by its core's index within its chip."""
        return np.array([factors.get(key(int(c) % limits.CORES_PER_CHIP), 1.0) for c in self.cores])[self.row_of]


class _Neurons(NamedTuple):
    """Per-neuron circuit values of one chip instance (A, s); synapse arrays are (4, n_neurons)."""

    leak_A: np.ndarray
    gain_A: np.ndarray
    threshold_A: np.ndarray
    dc_A: np.ndarray
    refractory_s: np.ndarray
    nmda_threshold_A: np.ndarray
    pulse_s: np.ndarray
    synapse_tau_s: np.ndarray
    synapse_gain_ratio: np.ndarray  # DPI gain / tau ratio × calibration efficacy, per dendrite
    ahp_tau_s: np.ndarray
    ahp_jump_A: np.ndarray


SYNAPSE_PARAMETERS = {"AMPA": ("DEAM_ETAU_P", "DEAM_EGAIN_P"), "NMDA": ("DENM_ETAU_P", "DENM_EGAIN_P"),
                      "GABA": ("DEGA_ITAU_P", "DEGA_IGAIN_P"), "SHUNT": ("DESC_ITAU_P", "DESC_IGAIN_P")}
"""Time-constant and gain parameters of each dendrite's DPI."""


def _neuron_circuits(cores: _Cores, rng, mismatch_cv, calibration) -> _Neurons:
    """Every neuron's currents (A) and time constants (s), each circuit value mismatched by its own
    draw from `rng` at CV × calibration.neuron_mismatch, in a fixed order."""
    draw = lambda shape: mismatch.factors(rng, mismatch_cv * calibration.neuron_mismatch, shape)  # noqa: E731
    n, per_neuron = cores.table.n_neurons, cores.per_neuron_A
    leak = calibration.leak * per_neuron("SOIF_LEAK_N") * draw(n)
    gain = per_neuron("SOIF_GAIN_N") * draw(n)
    threshold = per_neuron("SOIF_SPKTHR_P") * draw(n)
    dc_on, adaptation_on, nmda_gated = cores.table.latches.T
    dc = np.where(dc_on, per_neuron("SOIF_DC_P") * draw(n), 0.0)
    refr = (calibration.refractory * cores.per_neuron_factor(calibration.core_refractory)
            * _pulse_s(limits.C_REF_F, per_neuron("SOIF_REFR_N") * draw(n)))
    nmda_thr = np.where(nmda_gated, per_neuron("DENM_NMREV_N") * draw(n), 0.0)  # 0: I_mem > 0 always, ungated
    pulse = calibration.pulse_extension * _pulse_s(limits.C_PULSE_F, per_neuron("SYPD_EXT_N"))
    syn_tau = np.empty((N_DENDRITES, n))
    syn_gain_ratio = np.empty((N_DENDRITES, n))
    for d, dendrite in enumerate(limits.DENDRITES):
        tau_name, gain_name = SYNAPSE_PARAMETERS[dendrite]
        i_tau = per_neuron(tau_name) * draw(n)
        i_gain = per_neuron(gain_name) * draw(n)
        core_tau = cores.per_neuron_factor(calibration.core_synapse_tau, lambda c: (c, dendrite))
        syn_tau[d] = (calibration.synapse_tau * core_tau
                      * _tau_s(limits.DENDRITE_CAPACITANCE_F[dendrite], limits.KAPPA_P, i_tau))
        core_eff = cores.per_neuron_factor(calibration.core_efficacy, lambda c: (c, dendrite))
        syn_gain_ratio[d] = (calibration.efficacy[dendrite] * core_eff
                             * _dpi_jump_ratio(i_gain, i_tau, np.inf, syn_tau[d]))
    ahp_tau = _tau_s(limits.C_AHP_F, limits.KAPPA_P, per_neuron("SOAD_TAU_P") * draw(n))
    ahp_jump = _dpi_jump_ratio(per_neuron("SOAD_GAIN_P") * draw(n), per_neuron("SOAD_TAU_P"),
                               _pulse_s(limits.C_PULSE_F, per_neuron("SOAD_PWTAU_N") * draw(n)), ahp_tau)
    ahp_jump = np.where(adaptation_on, ahp_jump * per_neuron("SOAD_W_N") * draw(n), 0.0)
    return _Neurons(leak, gain, threshold, dc, refr, nmda_thr, pulse, syn_tau, syn_gain_ratio, ahp_tau, ahp_jump)


class _Synapses(NamedTuple):
    """Synapses by (pre, post, dendrite, delay): jump of the DPI per event (A), delay (s)."""

    pre: np.ndarray
    post: np.ndarray
    dendrite: np.ndarray
    jump_A: np.ndarray
    delay_s: np.ndarray


def _row_weights_and_delays(cores: _Cores, neurons: _Neurons, calibration) -> tuple:
    """Per row of the table: the nominal weight of one CAM entry (A per unit charge) and its delay (s)."""
    chip = cores.table
    base_w = np.stack([cores.currents_A(f"SYAM_W{k}_P") for k in range(limits.WEIGHT_BITS)], axis=1)
    core_row = cores.row_of[chip.post]
    bits = (chip.weight_mask[:, None] >> np.arange(limits.WEIGHT_BITS)) & 1
    row_w = (bits * base_w[core_row]).sum(axis=1) * neurons.synapse_gain_ratio[chip.dendrite, chip.post]
    row_delay = np.zeros(len(chip.post))
    for flags, name in DELAY_PARAMETERS.items():
        sel = (chip.precise_delay == flags[0]) & (chip.mismatched_delay == flags[1])
        if sel.any():
            i_dly = cores.currents_A(name)[core_row[sel]]
            row_delay[sel] = _pulse_s(calibration.delay_capacitance_F, i_dly)
    return row_w, row_delay


def _cam_entries(cores: _Cores, neurons: _Neurons, seed, mismatch_cv, calibration) -> _Synapses:
    """The synapses the CAM entries make. Every entry has its own weight, pulse-extender and delay
    factor at `mismatch_cv`, drawn in (neuron, slot) order from three streams of the seed (about
    ENTRY_CHUNK entries at a time), so any grouping of entries into rows gives the same instance.
    A row's entries act as one synapse (sum of jumps), unless their delays are mismatched: then
    each entry is a synapse of its own."""
    chip = cores.table
    streams = [np.random.default_rng([seed, k]) for k in (1, 2, 3)]
    row_w, row_delay = _row_weights_and_delays(cores, neurons, calibration)
    order = np.lexsort((chip.first_slot(), chip.post))
    pres, posts, dends, jumps, delays = [], [], [], [], []
    ends = np.cumsum(chip.repeat[order])
    start = 0
    while start < len(order):
        stop = int(np.searchsorted(ends, (ends[start - 1] if start else 0) + ENTRY_CHUNK, side="right"))
        stop = max(stop, start + 1)
        rows = order[start:stop]
        rep = chip.repeat[rows]
        w_f, p_f, d_f = (mismatch.factors(g, mismatch_cv, int(rep.sum())) for g in streams)
        of = np.repeat(np.arange(len(rows)), rep)
        post_e, dend_e = chip.post[rows][of], chip.dendrite[rows][of]
        entry_pulse = neurons.pulse_s[post_e] / p_f  # t_pulse ∝ 1 / I_ext
        charge = np.where(np.isfinite(entry_pulse), -np.expm1(-entry_pulse / neurons.synapse_tau_s[dend_e, post_e]),
                          1.0)
        entry_jump = row_w[rows][of] * w_f * charge
        spread = chip.mismatched_delay[rows]
        fixed = ~spread[of]
        starts = np.concatenate([[0], np.cumsum(rep)[:-1]])
        summed = np.add.reduceat(np.where(fixed, entry_jump, 0.0), starts) if len(rows) else np.zeros(0)
        keep = ~spread
        pres.append(chip.pre[rows][keep])
        posts.append(chip.post[rows][keep])
        dends.append(chip.dendrite[rows][keep])
        jumps.append(summed[keep])
        delays.append(row_delay[rows][keep])
        mm = ~fixed
        pres.append(chip.pre[rows][of][mm])
        posts.append(post_e[mm])
        dends.append(dend_e[mm])
        jumps.append(entry_jump[mm])
        delays.append((row_delay[rows][of] * d_f)[mm])
        start = stop
    cat = lambda parts, dtype: np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype)  # noqa: E731
    delay = cat(delays, np.float64)
    return _Synapses(cat(pres, np.int32), cat(posts, np.int32), cat(dends, np.int8), cat(jumps, np.float64),
                     np.where(np.isfinite(delay), delay, 0.0))


def _merge_equivalent(syn: _Synapses) -> _Synapses:
    """Synapses that differ only in weight act as one: one synapse with the sum of their jumps,
    sorted by (pre, post, dendrite, delay)."""
    order = np.lexsort((syn.delay_s, syn.dendrite, syn.post, syn.pre))
    pre_s, post_s, dend_s, delay_s, jump = (syn.pre[order], syn.post[order], syn.dendrite[order],
                                            syn.delay_s[order], syn.jump_A[order])
    new = np.ones(len(pre_s), bool)
    new[1:] = ((pre_s[1:] != pre_s[:-1]) | (post_s[1:] != post_s[:-1]) | (dend_s[1:] != dend_s[:-1])
               | (delay_s[1:] != delay_s[:-1]))
    merged_jump = np.bincount(np.cumsum(new) - 1, weights=jump) if len(new) else np.zeros(0)
    return _Synapses(pre_s[new].astype(np.int64), post_s[new], dend_s[new], merged_jump, delay_s[new])


def _csr_pointers(pre: np.ndarray, n_sources: int) -> np.ndarray:
    """Row pointers (n_sources + 1,) of synapses sorted by presynaptic id."""
    ptr = np.zeros(n_sources + 1, dtype=np.int64)
    np.add.at(ptr, pre + 1, 1)
    return np.cumsum(ptr)


def _check_instance(seed, mismatch_cv) -> None:
    mismatch.check_cv(mismatch_cv)
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed {seed!r} must be an integer ≥ 0")


def from_table(chip: ChipTable, seed: int = 0, mismatch_cv: float = mismatch.DEFAULT_CV,
               calibration: Calibration = CALIBRATION) -> ChipArrays:
    """Engine arrays of one chip instance of a chip table, its mismatch frozen by `seed`: per-neuron
    circuit values from the seed's stream, per-CAM-entry factors from three streams of their own."""
    _check_instance(seed, mismatch_cv)
    cores = _Cores.of(chip)
    neurons = _neuron_circuits(cores, np.random.default_rng(seed), mismatch_cv, calibration)
    syn = _merge_equivalent(_cam_entries(cores, neurons, seed, mismatch_cv, calibration))
    f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
    return ChipArrays(
        n_neurons=chip.n_neurons, n_inputs=chip.n_inputs,
        neuron_slices=MappingProxyType(dict(chip.neuron_slices)),
        input_slices=MappingProxyType(dict(chip.input_slices)),
        leak_A=f32(neurons.leak_A), gain_A=f32(neurons.gain_A), threshold_A=f32(neurons.threshold_A),
        dc_A=f32(neurons.dc_A), tau_mem_s=f32(_tau_s(limits.C_MEM_F, limits.KAPPA_N, neurons.leak_A)),
        refractory_s=f32(neurons.refractory_s), nmda_threshold_A=f32(neurons.nmda_threshold_A),
        synapse_tau_s=f32(neurons.synapse_tau_s), ahp_tau_s=f32(neurons.ahp_tau_s),
        ahp_jump_A=f32(neurons.ahp_jump_A), pulse_s=f32(neurons.pulse_s),
        syn_ptr=_csr_pointers(syn.pre, chip.n_neurons + chip.n_inputs), syn_post=syn.post.astype(np.int32),
        syn_dendrite=syn.dendrite.astype(np.int8), syn_jump_A=f32(syn.jump_A), syn_delay_s=f32(syn.delay_s),
    )
