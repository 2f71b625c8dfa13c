"""Independent checks of the model's physics (docs/model.md, "Independent checks of the physics").

The expected values here come from closed-form solutions of the circuit equations written in
docs/model.md, computed from the bias currents (`biases.current_A` through `ParameterSet`), the
circuit constants (`limits`) and the calibration factors (`calibration.CALIBRATION`) — never from
the built chip's arrays nor from the engine's arithmetic (unlike tests/reference_engine.py). The
closed form of the membrane's time to threshold is itself checked against scipy's quadrature.

1. The DPI synapse, linear: τ dI/dt = −I + Σ_pulses I_p; each pulse of width t_pulse charges it,
   it decays exponentially otherwise; the response to a train is the superposition of each
   pulse's. Checked on all four dendrites for pulses shorter than a step, on the step grid and off
   it, at three time steps.
2. The neuron's f–I curve under a DC input: rate = 1 / (t_ref + T(I_dc)), T the time the membrane
   ODE takes from I_0 to the threshold; no spike at all below the rheobase, spikes just above it;
   the error shrinks as dt halves.
3. The circuit's nonlinear DPI equation against the linear one the engine integrates, for one
   pulse of each deployed synapse from rest (scipy's ODE solver).

`.venv/bin/python -m pytest tests/test_physics.py -q -s` prints the measured errors.
"""

import functools
from typing import NamedTuple

import numpy as np
import pytest
from scipy.integrate import quad

from spikearm.chip.instance import from_spec
from spikearm.dynapse2 import biases, limits
from spikearm.dynapse2.calibration import CALIBRATION
from spikearm.engine import InputSpikes, Simulator
from spikearm.network import parameters
from spikearm.network.spec import Connection, Network, Population

F32_ROUNDING = 2.0 ** -24
"""Relative rounding error of one float32 operation (round to nearest): the engine's state is float32."""

# ---------------------------------------------------------------------------------------------
# 1. The DPI synapse's response to a pulse train
# ---------------------------------------------------------------------------------------------

SYNAPSE_CORE = 2
"""Core 2 (the comparator's): every dendrite set and every per-core calibration factor in play."""
SYNAPSE_PARAMETERS = parameters.COMPARATOR_CORE
TAU_GAIN = {"AMPA": ("DEAM_ETAU_P", "DEAM_EGAIN_P"), "NMDA": ("DENM_ETAU_P", "DENM_EGAIN_P"),
            "GABA": ("DEGA_ITAU_P", "DEGA_IGAIN_P"), "SHUNT": ("DESC_ITAU_P", "DESC_IGAIN_P")}
MASK, REPEAT = 0b0011, 2
"""Each dendrite's synapse: 2 CAM entries selecting base weights W0 and W1."""
TRAIN_S = (0.0, 0.2e-3, 1.0e-3, 1.1e-3, 3.0e-3, 6.0e-3)
"""Event times: on every step grid used (multiples of 25 µs), pairs closer than a 0.3 ms pulse (overlaps)."""
TRAIN_RUN_S = 12e-3
PULSES = {"short": (5, 96), "off-grid": (4, 40), "calibrated": (3, 200)}
"""SYPD_EXT_N settings: t_pulse ≈ 10 µs (shorter than a step), ≈ 188 µs (7.5 steps of 25 µs)
and the deployed ≈ 300 µs (12.0 steps)."""
SYNAPSE_DTS = (25e-6, 12.5e-6, 5e-6)


def dpi_constants(params, core, dendrite):
    """(τ (s), I_p (A), t_pulse (s)) of `dendrite`'s DPI on `core` from the biases (docs/model.md):
    τ = k_τ (U_T/κ_p) C_d / I_τ, I_p = e_d e_core (I_gain/I_τ) I_w, t_pulse = k_pulse V_th C_pulse / I_EXT."""
    tau_name, gain_name = TAU_GAIN[dendrite]
    i_tau, i_gain = params.current_A(tau_name), params.current_A(gain_name)
    c = CALIBRATION
    tau = (c.synapse_tau * c.core_synapse_tau.get((core, dendrite), 1.0)
           * limits.U_T_V / limits.KAPPA_P * limits.DENDRITE_CAPACITANCE_F[dendrite] / i_tau)
    i_w = REPEAT * sum(params.current_A(f"SYAM_W{k}_P") for k in range(limits.WEIGHT_BITS) if MASK >> k & 1)
    i_p = c.efficacy[dendrite] * c.core_efficacy.get((core, dendrite), 1.0) * i_gain / i_tau * i_w
    width = c.pulse_extension * limits.V_TH_V * limits.C_PULSE_F / params.current_A("SYPD_EXT_N")
    return tau, i_p, width


def dpi_train_closed_form(t, starts, tau, i_p, width):
    """The linear DPI's current at times `t` for pulses of `width` starting at `starts`: the sum over
    pulses of I_p (1 − e^(−u/τ)) during one (u = t − start ≤ width) and
    I_p (1 − e^(−width/τ)) e^(−(u − width)/τ) after it."""
    total = np.zeros_like(t)
    for s in starts:
        u = t - s
        rising = i_p * -np.expm1(-np.clip(u, 0.0, width) / tau)
        total += np.where(u < 0, 0.0, np.where(u <= width, rising, rising * np.exp(-(u - width) / tau)))
    return total


def pulse_discretisation(tau, width, dt):
    """Bound on the relative error, at the step ends, of a pulse the engine resolves to whole steps.

    The engine's pulse lasts n = max(1, round(width/dt)) steps and brings the exact charge by its
    end (docs/model.md, "Synapses"): while both rise, engine / exact = r = (1 − e^(−width/τ)) /
    (1 − e^(−n dt/τ)) (no step end lies inside a pulse shorter than a step); after both end the
    engine's decay starts n dt − width later: engine / exact = e^((n dt − width)/τ). A train's
    current is a sum of positive terms each within that ratio, so the sum is too."""
    n = max(1, round(width / dt))
    r = -np.expm1(-width / tau) / -np.expm1(-n * dt / tau)
    rising = abs(r - 1.0) if width >= dt else 0.0
    return max(rising, abs(np.expm1((n * dt - width) / tau)))


def synapse_traces(ext, dt):
    """One core-2 neuron, one input channel on a synapse of each dendrite, the train TRAIN_S,
    no mismatch: (trace times (s), currents (steps, 4) in limits.DENDRITES order, parameters)."""
    params = SYNAPSE_PARAMETERS.with_values(SYPD_EXT_N=ext)
    net = Network([Population("in", 1, virtual=True), Population("n", 1, core=SYNAPSE_CORE)],
                  [Connection("in", "n", d, [[0, 0]], weight_mask=MASK, repeat=REPEAT) for d in limits.DENDRITES],
                  {SYNAPSE_CORE: params})
    sim = Simulator(from_spec(net, seed=0, mismatch_cv=0.0), dt_s=dt)
    rec = sim.run(TRAIN_RUN_S, InputSpikes(np.array(TRAIN_S), np.zeros(len(TRAIN_S), int)), trace_ids=[0])
    return rec.trace_t_s, rec.synapse_A[:, :, 0].astype(float), params


@pytest.mark.parametrize("dt", SYNAPSE_DTS, ids=lambda dt: f"dt{dt * 1e6:g}us")
@pytest.mark.parametrize("pulse", PULSES)
def test_dpi_current_is_the_linear_closed_form_of_the_pulse_train(pulse, dt):
    """At every step end from the first event on, each dendrite's current is the superposition of
    the closed-form pulse responses within the pulse discretisation bound plus float32 rounding
    ((k + 1)·2^-23: the decay factor's rounding compounds over the k steps, and each step rounds once)."""
    t, traces, params = synapse_traces(PULSES[pulse], dt)
    float_bound = (len(t) + 1) * 2 * F32_ROUNDING
    for d, dendrite in enumerate(limits.DENDRITES):
        tau, i_p, width = dpi_constants(params, SYNAPSE_CORE, dendrite)
        assert (width < dt) == (pulse == "short" and dt > 5e-6)  # at 5 µs the 10 µs pulse is 2 steps
        expected = dpi_train_closed_form(t, TRAIN_S, tau, i_p, width)
        assert expected.min() > 0  # the first event is at 0, the first trace sample at dt
        err = np.abs(traces[:, d] - expected) / expected
        bound = pulse_discretisation(tau, width, dt) + float_bound
        print(f"\nDPI {dendrite:5s} {pulse:10s} t_pulse {width * 1e6:6.1f} µs  τ {tau * 1e3:5.2f} ms  "
              f"dt {dt * 1e6:4.1f} µs: max relative error {err.max():.2e} (bound {bound:.2e})", end="")
        assert err.max() <= bound, (dendrite, err.max(), bound, t[np.argmax(err)])


def test_dpi_check_fails_on_a_wrong_time_constant_or_amplitude():
    """The check can fail: with τ or I_p 10 % off in the expected value the traces are far outside
    the bound (the engine is right; the expectation is wrong)."""
    t, traces, params = synapse_traces(PULSES["calibrated"], 25e-6)
    tau, i_p, width = dpi_constants(params, SYNAPSE_CORE, "AMPA")
    bound = pulse_discretisation(tau, width, 25e-6) + (len(t) + 1) * 2 * F32_ROUNDING
    for wrong in ((1.1 * tau, i_p), (tau, 1.1 * i_p)):
        expected = dpi_train_closed_form(t, TRAIN_S, *wrong, width)
        assert (np.abs(traces[:, 0] - expected) / expected).max() > 10 * bound


# ---------------------------------------------------------------------------------------------
# 2. The neuron's firing rate against injected DC current (f–I curve)
# ---------------------------------------------------------------------------------------------

NEURON_CORE = 0
NEURON_PARAMETERS = parameters.WTA_CORE
FI_LEVELS = ((0, 98), (0, 200), (1, 60), (1, 200), (2, 50), (2, 200), (3, 50), (4, 50), (5, 100))
"""SOIF_DC_P settings from just above the rheobase ((0, 98): 1.01×) to 3.4·10⁴× it."""
FI_DTS = (25e-6, 12.5e-6, 6.25e-6, 3.125e-6)
SILENT_RUN_S = 20.0


class Membrane:
    """The membrane's constants from the biases (docs/model.md, "Neuron"), no mismatch:
    I_leak (× the calibrated leak), I_gain, I_th, τ_mem = (U_T/κ_n) C_mem / I_leak and
    t_ref = k_ref V_th C_ref / I_REFR."""

    def __init__(self, params=NEURON_PARAMETERS, core=NEURON_CORE):
        c = CALIBRATION
        self.leak = c.leak * params.current_A("SOIF_LEAK_N")
        self.gain = params.current_A("SOIF_GAIN_N")
        self.thr = params.current_A("SOIF_SPKTHR_P")
        self.tau = limits.U_T_V / limits.KAPPA_N * limits.C_MEM_F / self.leak
        self.t_ref = (c.refractory * c.core_refractory.get(core, 1.0)
                      * limits.V_TH_V * limits.C_REF_F / params.current_A("SOIF_REFR_N"))
        self.i0 = limits.I0_A

    @property
    def rheobase(self):
        """I_dc above which the equilibrium A = G (I_dc − I_leak) lies above the threshold."""
        return self.leak * (1.0 + self.thr / self.gain)

    def drive(self, i_dc):
        """A = G (I_dc − I_leak), G = I_gain / I_leak: where the membrane current settles (A)."""
        return self.gain / self.leak * (i_dc - self.leak)

    def time_to_threshold(self, i_dc):
        """T (s) from I_0 to I_th: τ [(g/A) ln(I_th/I_0) + (1 + g/A) ln((A − I_0)/(A − I_th))]."""
        a, g = self.drive(i_dc), self.gain
        if a <= self.thr:
            return np.inf
        return self.tau * (g / a * np.log(self.thr / self.i0) + (1 + g / a) * np.log((a - self.i0) / (a - self.thr)))

    def time_to_threshold_quad(self, i_dc):
        """T by quadrature of dt = τ (1 + g/I) dI / (A − I) from I_0 to I_th."""
        a, g = self.drive(i_dc), self.gain
        return self.tau * quad(lambda x: (1 + g / x) / (a - x), self.i0, self.thr, limit=200, epsrel=1e-12)[0]

    def log_rate_ratio(self, i_dc):
        """ln(f(u_0) / f(u_th)), f = du/dt = (A − I)/(τ (I + g)): the engine's scheme error in T is
        (dt/2) times this to first order."""
        a, g = self.drive(i_dc), self.gain
        return np.log((a - self.i0) * (self.thr + g) / ((a - self.thr) * (self.i0 + g)))

    def float32_time_bound(self, i_dc, dt):
        """Worst-case shift of T by the float32 rounding of I_mem once a step: Σ 2^-24 / f(u_k)
        ≈ (2^-24/dt) ∫ du / f² = (2^-24/dt) ∫ τ² (I + g)² / (I (A − I)²) dI (s)."""
        a, g = self.drive(i_dc), self.gain
        j = quad(lambda x: self.tau ** 2 * (x + g) ** 2 / (x * (a - x) ** 2), self.i0, self.thr, limit=200)[0]
        return F32_ROUNDING * j / dt

    def time_tolerance(self, i_dc, dt):
        """|T_engine − T| bound (s): the threshold is tested at step ends (≤ dt late); the linearly
        implicit Euler's error, (dt/2) ln(f0/f_th) to first order, doubled for the higher orders of
        large steps; float32 rounding."""
        return dt * (1.0 + self.log_rate_ratio(i_dc)) + self.float32_time_bound(i_dc, dt)


MEMBRANE = Membrane()


def dc_neuron(pair, dt):
    """One core-0 neuron with SOIF_DC_P = `pair`, nothing else, no mismatch: (simulator, I_dc)."""
    params = NEURON_PARAMETERS.with_values(SOIF_DC_P=pair)
    net = Network([Population("n", 1, core=NEURON_CORE)], [], {NEURON_CORE: params})
    return Simulator(from_spec(net, seed=0, mismatch_cv=0.0), dt_s=dt), params.current_A("SOIF_DC_P")


class FiMeasurement(NamedTuple):
    i_dc: float  # A
    first_s: float  # the first spike, from rest at t = 0 (no refractory period before it)
    rate_hz: float
    intervals_s: np.ndarray  # the distinct inter-spike intervals


@functools.cache
def measured_fi(pair, dt):
    """The DC-driven neuron over a window of at least 12 periods and 1 s. The rate is the spike
    count over the window from the first spike to the last: (N − 1) / (t_N − t_1)."""
    sim, i_dc = dc_neuron(pair, dt)
    period = MEMBRANE.t_ref + MEMBRANE.time_to_threshold(i_dc)
    rec = sim.run(max(1.0, 12 * period + MEMBRANE.time_to_threshold(i_dc)))
    steps = rec.steps.astype(np.int64)
    assert steps.size >= 10, (pair, dt, steps.size)
    rate = (steps.size - 1) / ((steps[-1] - steps[0]) * dt)
    return FiMeasurement(i_dc, steps[0] * dt, rate, np.unique(np.diff(steps)) * dt)


def test_time_to_threshold_closed_form_agrees_with_quadrature():
    for pair in FI_LEVELS:
        i_dc = biases.current_A("SOIF_DC_P", biases.BiasPair(*pair))
        assert MEMBRANE.time_to_threshold(i_dc) == pytest.approx(MEMBRANE.time_to_threshold_quad(i_dc), rel=1e-9)
    assert MEMBRANE.time_to_threshold(0.999 * MEMBRANE.rheobase) == np.inf


def test_no_spike_below_the_rheobase_and_spikes_just_above_it():
    """Below the rheobase I_leak (1 + I_th/I_gain) the membrane settles under the threshold: not one
    spike in 20 s, for a DC under the leak (at rest), between leak and rheobase, and at the largest
    bias step under the rheobase (0.17 % under it in A). One bias step above it, the neuron fires,
    its first spike at T."""
    below = max(f for f in range(1, 256) if biases.current_A("SOIF_DC_P", biases.BiasPair(0, f)) < MEMBRANE.rheobase)
    assert (0, below + 1) == FI_LEVELS[0]
    for pair in ((0, 40), (0, 80), (0, below)):
        sim, i_dc = dc_neuron(pair, 25e-6)
        assert i_dc < MEMBRANE.rheobase
        assert sim.count_spikes(SILENT_RUN_S).sum() == 0, pair
    sim, i_dc = dc_neuron((0, below + 1), 25e-6)
    assert i_dc > MEMBRANE.rheobase
    first = sim.run(2 * MEMBRANE.time_to_threshold(i_dc)).times_s
    assert first.size >= 1
    assert abs(first[0] - MEMBRANE.time_to_threshold(i_dc)) <= MEMBRANE.time_tolerance(i_dc, 25e-6)


@pytest.mark.parametrize("dt", FI_DTS, ids=lambda dt: f"dt{dt * 1e6:g}us")
def test_firing_rate_is_the_closed_form_f_i_curve(dt):
    """rate = 1/(t_ref + T). Tolerance on the period: t_ref rounds to whole steps (≤ dt/2) plus T's
    (Membrane.time_tolerance). The DC-driven engine is exactly periodic (one distinct interval),
    each interval a refractory period and a climb from I_0 as from rest: interval − first spike is
    the refractory period, within dt/2 of t_ref."""
    for pair in FI_LEVELS:
        m = measured_fi(pair, dt)
        t = MEMBRANE.time_to_threshold(m.i_dc)
        expected = 1.0 / (MEMBRANE.t_ref + t)
        tol = (dt / 2 + MEMBRANE.time_tolerance(m.i_dc, dt)) * expected
        print(f"\nf-I dt {dt * 1e6:6.3f} µs  I_dc {m.i_dc:.3e} A ({m.i_dc / MEMBRANE.rheobase:8.3g}× rheobase): "
              f"rate {m.rate_hz:9.3f} Hz, closed form {expected:9.3f} Hz, "
              f"relative error {m.rate_hz / expected - 1:+.2e} "
              f"(tolerance {tol:.1e}); first spike − T {(m.first_s - t) / dt:+.2f} dt", end="")
        assert m.intervals_s.size == 1
        assert abs(m.intervals_s[0] - m.first_s - MEMBRANE.t_ref) <= dt / 2 + 1e-12, (pair, m.intervals_s, m.first_s)
        assert abs(m.rate_hz / expected - 1) <= tol, (pair, m.rate_hz, expected)
        assert abs(m.first_s - t) <= MEMBRANE.time_tolerance(m.i_dc, dt), (pair, m.first_s, t)


def test_the_rate_error_shrinks_as_dt_halves():
    """The largest relative rate error over the f–I levels falls at each halving of dt (25 µs down
    to 3.125 µs), to under a quarter of its value at 25 µs."""
    worst = []
    for dt in FI_DTS:
        errors = []
        for pair in FI_LEVELS:
            m = measured_fi(pair, dt)
            errors.append(abs(m.rate_hz * (MEMBRANE.t_ref + MEMBRANE.time_to_threshold(m.i_dc)) - 1))
        worst.append(max(errors))
    print("\nf-I worst relative rate error by dt "
          + ", ".join(f"{dt * 1e6:g} µs: {w:.2e}" for dt, w in zip(FI_DTS, worst)))
    assert all(b < a for a, b in zip(worst, worst[1:])), worst
    assert worst[-1] < worst[0] / 4, worst


def test_f_i_check_fails_on_a_wrong_membrane_time_constant():
    """The check can fail: with τ_mem 10 % off in the expected value, the measured rate falls outside
    the tolerance at every level where T is most of the period (the six slowest: T ≥ 65 % of it)."""
    wrong = Membrane()
    wrong.tau *= 1.1
    slow = 0
    for pair in FI_LEVELS:
        m = measured_fi(pair, 25e-6)
        t = wrong.time_to_threshold(m.i_dc)
        if t < 0.6 * (wrong.t_ref + t):
            continue
        slow += 1
        expected = 1.0 / (wrong.t_ref + t)
        assert abs(m.rate_hz / expected - 1) > (25e-6 / 2 + wrong.time_tolerance(m.i_dc, 25e-6)) * expected, pair
    assert slow == 6


# ---------------------------------------------------------------------------------------------
# 3. The circuit's own (nonlinear) DPI against the linear one the engine integrates
# ---------------------------------------------------------------------------------------------
# During a pulse the DPI obeys τ (1 + I_g/I) dI/dt = I_g I_w / I_τ − I_g − I (docs/model.md,
# "Synapses"); the engine integrates its linear limit (I ≫ I_g). Integrated here in u = ln I.

DEPLOYED_SYNAPSES = {  # dendrite: (core's parameter set, gain, tau, weight units, capacitance, core index)
    "AMPA": (parameters.WTA_CORE, "DEAM_EGAIN_P", "DEAM_ETAU_P", 16, limits.C_AMPA_F, 0),
    "NMDA": (parameters.COMPARATOR_CORE, "DENM_EGAIN_P", "DENM_ETAU_P", 16, limits.C_NMDA_F, 2),
    "GABA": (parameters.COMPARATOR_CORE, "DEGA_IGAIN_P", "DEGA_ITAU_P", 16, limits.C_GABA_F, 2),
    "SHUNT": (parameters.COMPARATOR_CORE, "DESC_IGAIN_P", "DESC_ITAU_P", 16, limits.C_SHUNT_F, 2),
}
"""A full-strength deployed synapse per dendrite (4 entries × mask 0b1111 = 16 base weights; the
AND's SHUNT kick, 16 × 0b0001, is as many)."""


def dpi_jumps(dendrite, weight_scale=1.0, pulse_scale=1.0):
    """(linear, nonlinear) current brought by one pulse from rest (A)."""
    from scipy.integrate import solve_ivp

    ps, gain, tau_name, units, cap, _ = DEPLOYED_SYNAPSES[dendrite]
    i_w = units * ps.current_A("SYAM_W0_P") * weight_scale
    i_g, i_tau = ps.current_A(gain), ps.current_A(tau_name)
    tau = limits.U_T_V / limits.KAPPA_P * cap / i_tau
    t_p = limits.V_TH_V * limits.C_PULSE_F / ps.current_A("SYPD_EXT_N") * pulse_scale
    linear = i_g * i_w / i_tau * -np.expm1(-t_p / tau)
    du = lambda t, u: [(i_g * i_w / i_tau - i_g - np.exp(u[0])) / (tau * (np.exp(u[0]) + i_g))]  # noqa: E731
    u_end = solve_ivp(du, (0.0, t_p), [np.log(limits.I0_A)], method="LSODA", rtol=1e-10, atol=1e-12).y[0, -1]
    return linear, np.exp(u_end) - limits.I0_A


@pytest.mark.parametrize("dendrite", sorted(DEPLOYED_SYNAPSES))
def test_at_nominal_strength_the_linear_dpi_is_the_circuits_within_a_fifth(dendrite):
    """A deployed synapse's pulse carries the DPI from rest into its linear regime within a small
    part of the pulse: the circuit's jump is 0.83–0.94 of the linear one the engine applies."""
    linear, nonlinear = dpi_jumps(dendrite)
    print(f"\n{dendrite}: linear {linear:.3g} A, circuit {nonlinear:.3g} A, ratio {nonlinear / linear:.3f}")
    assert 0.8 < nonlinear / linear < 1.0


@pytest.mark.parametrize("dendrite", ["AMPA", "NMDA"])
def test_the_tables_small_efficacies_are_no_weight_the_circuit_could_have(dendrite):
    """Read as a weight current, the table's AMPA and NMDA efficacies (≈ 1e-5, 1e-4) would leave
    the circuit's DPI on its floor (a millionth of the linear jump): they stand for the fit's
    freedom (durations depend on jumps only through their logarithm), not for a circuit; hence
    the refit with factors near 1 (docs/model.md, "Calibration")."""
    _, _, _, _, _, core = DEPLOYED_SYNAPSES[dendrite]
    scale = CALIBRATION.efficacy[dendrite] * CALIBRATION.core_efficacy.get((core, dendrite), 1.0)
    linear, nonlinear = dpi_jumps(dendrite, scale, CALIBRATION.pulse_extension)
    print(f"\n{dendrite} × {scale:.3g}: linear {linear:.3g} A, circuit {nonlinear:.3g} A")
    assert scale < 1e-3 and abs(nonlinear) < 1e-3 * linear
