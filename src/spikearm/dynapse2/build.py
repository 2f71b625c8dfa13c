"""Spec + parameters + mismatch seed → the arrays the engine steps (built once per chip instance).

Equations and units: docs/model.md. Neuron ids are global, in the order of the spec's
non-virtual populations; presynaptic ids ≥ n_neurons are the virtual (input) channels.
"""

from dataclasses import dataclass
from types import MappingProxyType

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


def build(network, seed: int = 0, mismatch_cv: float = 0.2, calibration: Calibration = CALIBRATION) -> ChipArrays:
    """Turn `network` into engine arrays for one chip instance (mismatch frozen by `seed`)."""
    mismatch.check_cv(mismatch_cv)
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed {seed!r} must be an integer ≥ 0")
    rng = np.random.default_rng(seed)
    draw = lambda shape: mismatch.factors(rng, mismatch_cv, shape)  # noqa: E731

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

    def per_neuron(name):
        """Nominal current of `name` for each neuron's core (A)."""
        values = {core: ps.current_A(name) for core, ps in network.core_parameters.items()}
        return np.array([values[c] for c in core_of], dtype=float)

    core_ref = np.array([calibration.core_refractory.get(int(c), 1.0) for c in core_of])

    leak = calibration.leak * per_neuron("SOIF_LEAK_N") * draw(n)
    gain = per_neuron("SOIF_GAIN_N") * draw(n)
    threshold = per_neuron("SOIF_SPKTHR_P") * draw(n)
    dc = per_neuron("SOIF_DC_P") * draw(n)
    refr = calibration.refractory * core_ref * _pulse_s(limits.C_REF_F, per_neuron("SOIF_REFR_N") * draw(n))
    nmda_thr = per_neuron("DENM_NMREV_N") * draw(n)
    pulse = _pulse_s(limits.C_PULSE_F, per_neuron("SYPD_EXT_N") * draw(n))

    syn_tau = np.empty((N_DENDRITES, n))
    syn_gain_ratio = np.empty((N_DENDRITES, n))
    prefixes = {"AMPA": ("DEAM_ETAU_P", "DEAM_EGAIN_P"), "NMDA": ("DENM_ETAU_P", "DENM_EGAIN_P"),
                "GABA": ("DEGA_ITAU_P", "DEGA_IGAIN_P"), "SHUNT": ("DESC_ITAU_P", "DESC_IGAIN_P")}
    for d, dendrite in enumerate(limits.DENDRITES):
        tau_name, gain_name = prefixes[dendrite]
        i_tau = per_neuron(tau_name) * draw(n)
        i_gain = per_neuron(gain_name) * draw(n)
        core_tau = np.array([calibration.core_synapse_tau.get((int(c), dendrite), 1.0) for c in core_of])
        syn_tau[d] = calibration.synapse_tau * core_tau * _tau_s(limits.DENDRITE_CAPACITANCE_F[dendrite], limits.KAPPA_P, i_tau)
        core_eff = np.array([calibration.core_efficacy.get((int(c), dendrite), 1.0) for c in core_of])
        syn_gain_ratio[d] = calibration.efficacy[dendrite] * core_eff * _dpi_jump_ratio(i_gain, i_tau, pulse, syn_tau[d])

    ahp_tau = _tau_s(limits.C_AHP_F, limits.KAPPA_P, per_neuron("SOAD_TAU_P") * draw(n))
    ahp_jump = _dpi_jump_ratio(per_neuron("SOAD_GAIN_P") * draw(n), per_neuron("SOAD_TAU_P"),
                               _pulse_s(limits.C_PULSE_F, per_neuron("SOAD_PWTAU_N") * draw(n)), ahp_tau)
    ahp_jump = ahp_jump * per_neuron("SOAD_W_N") * draw(n)

    # synapses: one row per (connection, pair); repeat entries each carry their own mismatch
    base_w = {core: np.array([ps.current_A(f"SYAM_W{k}_P") for k in range(limits.WEIGHT_BITS)])
              for core, ps in network.core_parameters.items()}
    delay_names = {(True, False): "SYPD_DLY0_P", (False, True): "SYPD_DLY1_P", (True, True): "SYPD_DLY2_P"}
    pres, posts, dends, jumps, delays = [], [], [], [], []
    for c in network.connections:
        src = network.population(c.source)
        offset = (input_slices[c.source].start + n) if src.virtual else neuron_slices[c.source].start
        pre = c.pairs[:, 0] + offset
        post = c.pairs[:, 1] + neuron_slices[c.target].start
        k = len(post)
        bits = np.array([(c.weight_mask >> b) & 1 for b in range(limits.WEIGHT_BITS)], dtype=float)
        tcore = network.population(c.target).core
        entry_w = float(bits @ base_w[tcore])
        weight = entry_w * draw((k, c.repeat)).sum(axis=1)
        jump = weight * syn_gain_ratio[c.dendrite_index, post]
        if (c.precise_delay, c.mismatched_delay) in delay_names:
            i_dly = network.core_parameters[tcore].current_A(delay_names[(c.precise_delay, c.mismatched_delay)])
            dly = _pulse_s(calibration.delay_capacitance_F, np.full(k, i_dly))
            if c.mismatched_delay:
                dly = dly * draw(k)
            dly = np.where(np.isfinite(dly), dly, 0.0)
        else:
            dly = np.zeros(k)
        pres.append(pre); posts.append(post); jumps.append(jump); delays.append(dly)
        dends.append(np.full(k, c.dendrite_index))
    cat = lambda parts, dtype: np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype)  # noqa: E731
    pre = cat(pres, np.int64)
    order = np.argsort(pre, kind="stable")
    ptr = np.zeros(n + m + 1, dtype=np.int64)
    np.add.at(ptr, pre + 1, 1)
    f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
    return ChipArrays(
        n_neurons=n, n_inputs=m,
        neuron_slices=MappingProxyType(neuron_slices), input_slices=MappingProxyType(input_slices),
        leak_A=f32(leak), gain_A=f32(gain), threshold_A=f32(threshold), dc_A=f32(dc),
        tau_mem_s=f32(_tau_s(limits.C_MEM_F, limits.KAPPA_N, leak)), refractory_s=f32(refr),
        nmda_threshold_A=f32(nmda_thr), synapse_tau_s=f32(syn_tau),
        ahp_tau_s=f32(ahp_tau), ahp_jump_A=f32(ahp_jump),
        syn_ptr=np.cumsum(ptr), syn_post=cat(posts, np.int32)[order],
        syn_dendrite=cat(dends, np.int8)[order], syn_jump_A=f32(cat(jumps, np.float64)[order]),
        syn_delay_s=f32(cat(delays, np.float64)[order]),
    )
