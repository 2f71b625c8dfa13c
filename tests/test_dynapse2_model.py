"""The chip model against its own equations: bias currents, time constants, refractoriness, mismatch."""

import numpy as np
import pytest

from spikearm.chip.instance import from_spec
from spikearm.dynapse2 import biases, limits
from spikearm.dynapse2.calibration import CALIBRATION
from spikearm.engine import InputSpikes, Simulator
from spikearm.engine.inputs import burst
from spikearm.engine.simulator import DEFAULT_DT_S
from spikearm.network import parameters, topologies
from spikearm.network.spec import Connection, Network, Population

# SynSense's measured bias-generator currents (A) at bias points the authors use, before the
# circuit's scale factor (`synsense/rockpool`, rockpool/devices/dynapse/lookup/paramgen.py).
SYNSENSE_TABLE_A = {("N", 0, 50): 1.452e-11, ("N", 3, 80): 1.162e-08, ("N", 2, 250): 4.469e-09,
                    ("P", 2, 40): 6.975e-10, ("P", 4, 80): 8.748e-08, ("P", 5, 250): 2.196e-06}
NAME_OF_TYPE = {"N": "SOIF_LEAK_N", "P": "DEAM_EGAIN_P"}


@pytest.mark.parametrize("point", sorted(SYNSENSE_TABLE_A))
def test_bias_generator_follows_synsenses_measured_table(point):
    kind, coarse, fine = point
    name = NAME_OF_TYPE[kind]
    scale = biases.PARAMETERS[name][1]
    current_A = biases.current_A(name, biases.BiasPair(coarse, fine))
    assert current_A / scale == pytest.approx(SYNSENSE_TABLE_A[point], rel=0.04)


def test_fine_zero_leaves_the_generators_leakage_floor_and_scale_factors_are_synsenses():
    assert biases.current_A("SOIF_REFR_N", biases.BiasPair(3, 255)) == pytest.approx(1.05 * 36.4e-9)
    assert biases.current_A("SYAM_W0_P", biases.BiasPair(0, 0)) == pytest.approx(0.22 * 0.37e-12)
    assert biases.current_A("SOIF_REFR_N", biases.BiasPair(3, 0)) == pytest.approx(1.05 * 1.08e-12)
    assert [biases.PARAMETERS[n][1] for n in ("SOAD_W_N", "SYPD_DLY0_P", "SYPD_DLY2_P", "DENM_NMREV_N")] == \
        [0.92, 0.22, 1.6, 1.05]


def test_latches_switch_dc_adaptation_and_nmda_gating_whatever_the_biases():
    """A neuron's DC, adaptation and NMDA gate act only when its latch is on: the bias of an unset
    circuit still delivers its floor current on the chip, and the latch keeps it out."""
    dc = parameters.WTA_CORE.with_values(SOIF_DC_P=(2, 200))
    net = lambda params: Network([Population("in", 1, virtual=True), Population("n", 1)],  # noqa: E731
                                 [Connection("in", "n", "NMDA", [[0, 0]])], {0: params})
    on = from_spec(net(dc.with_values(DENM_NMREV_N=(1, 100))), seed=0, mismatch_cv=0.0)
    off = from_spec(net(dc.with_values(SOIF_DC_P=(2, 0))), seed=0, mismatch_cv=0.0)
    assert on.dc_A[0] == pytest.approx(0.38 * 4.30e-9 * 200 / 255, rel=1e-3) and off.dc_A[0] == 0.0
    assert on.nmda_threshold_A[0] == pytest.approx(1.05 * 573e-12 * 100 / 255, rel=1e-3)
    assert off.nmda_threshold_A[0] == 0.0  # no latch: the NMDA current passes ungated
    assert on.ahp_jump_A[0] == 0.0  # no SOAD biases set: adaptation latched off
    counts = [Simulator(chip).count_spikes(0.05)[0] for chip in (on, off)]
    assert counts[0] > 20 and counts[1] == 0  # the DC drive fires the latched neuron only


def single_neuron(dendrite="AMPA", params=parameters.WTA_CORE, repeat=1, mask=0b0001):
    net = Network([Population("in", 1, virtual=True), Population("n", 1)],
                  [Connection("in", "n", dendrite, [[0, 0]], weight_mask=mask, repeat=repeat)], {0: params})
    return from_spec(net, seed=0, mismatch_cv=0.0)


def test_synaptic_current_decays_with_the_dpi_time_constant():
    chip = single_neuron()
    i_tau = parameters.WTA_CORE.current_A("DEAM_ETAU_P")
    tau = CALIBRATION.synapse_tau * limits.U_T_V / limits.KAPPA_P * limits.C_AMPA_F / i_tau
    sim = Simulator(chip, dt_s=1e-5)
    rec = sim.run(0.02, InputSpikes([0.0], [0]), trace_ids=[0])
    ampa = rec.synapse_A[:, 0, 0].astype(float)
    k0 = int(np.argmax(ampa))
    k1 = k0 + int(round(tau / 1e-5))
    assert ampa[k1] / ampa[k0] == pytest.approx(np.exp(-1), rel=0.01)


@pytest.mark.parametrize("dt_s", [25e-6, 12.5e-6])
def test_an_event_charges_its_synapse_for_the_pulse_width_then_the_current_decays(dt_s):
    chip = single_neuron()
    width = float(chip.pulse_s[0])
    assert width == pytest.approx(CALIBRATION.pulse_extension * limits.V_TH_V * limits.C_PULSE_F
                                  / parameters.WTA_CORE.current_A("SYPD_EXT_N"))
    rec = Simulator(chip, dt_s=dt_s).run(0.005, InputSpikes([0.0], [0]), trace_ids=[0])
    ampa = rec.synapse_A[:, 0, 0].astype(float)
    rising = int(np.argmax(ampa)) + 1  # steps with the current growing, from the event's step
    assert rising == round(width / dt_s) > 4
    assert np.all(np.diff(ampa[:rising]) > 0) and np.all(np.diff(ampa[rising:rising + 40]) < 0)
    assert ampa.max() == pytest.approx(float(chip.syn_jump_A[0]), rel=1e-5)  # the pulse brings ΔI


def test_refractory_period_bounds_the_firing_rate():
    chip = single_neuron(repeat=16, mask=0b1111)
    sim = Simulator(chip, dt_s=1e-5)
    rec = sim.run(0.05, burst(0, 0.0, 40, 2e-4))
    isi = np.diff(rec.times_s)
    assert rec.times_s.size > 10
    assert isi.min() >= chip.refractory_s[0] - 1e-9
    assert isi.min() <= chip.refractory_s[0] * 1.2


def test_more_input_gives_more_spikes():
    counts = []
    for mask in (0b0001, 0b0011, 0b1111):
        sim = Simulator(single_neuron(repeat=16, mask=mask))
        counts.append(sim.run(0.1, burst(0, 0.0)).times_s.size)
    assert counts[0] < counts[1] < counts[2]


def test_inhibition_suppresses_firing():
    base = [Population("in", 2, virtual=True), Population("n", 1)]
    exc = Connection("in", "n", "AMPA", [[0, 0]], repeat=16)
    spikes = {}
    # each inhibitory dendrite on a core where the authors set it strong
    for dendrite, core in (("GABA", parameters.FINE_COMPARATOR_CORE), ("SHUNT", parameters.WTA_CORE)):
        for inhibit in (False, True):
            conns = [exc] + ([Connection("in", "n", dendrite, [[1, 0]], repeat=16)] if inhibit else [])
            net = Network(base, conns, {0: core})
            sim = Simulator(from_spec(net, 0, 0.0))
            inputs = burst(0, 0.0) + (burst(1, 0.0) if inhibit else InputSpikes.empty())
            spikes[dendrite, inhibit] = sim.run(0.1, inputs).times_s.size
        assert spikes[dendrite, True] < spikes[dendrite, False] / 2, spikes


def shunted_nmda_response(nmda_repeat):
    """One core-2 neuron: a steady SHUNT train, and at 1 ms a 10-spike NMDA burst → (spikes,
    peak I_mem / threshold, peak equilibrium I_mem / threshold after the burst)."""
    net = Network([Population("in", 2, virtual=True), Population("n", 1, core=2)],
                  [Connection("in", "n", "NMDA", [[0, 0]], weight_mask=0b1111, repeat=nmda_repeat),
                   Connection("in", "n", "SHUNT", [[1, 0]], weight_mask=0b0001)],
                  {2: parameters.AUTHORS_COMPARATOR_CORE})
    chip = from_spec(net, seed=0, mismatch_cv=0.0)
    shunt_times = np.arange(0.0, 0.01, 2e-4)
    rec = Simulator(chip).run(0.01, burst(0, 1e-3) + InputSpikes(shunt_times, np.ones(shunt_times.size, int)),
                              trace_ids=[0])
    syn = rec.synapse_A[:, :, 0].astype(float)
    leak, gain, thr = float(chip.leak_A[0]), float(chip.gain_A[0]), float(chip.threshold_A[0])
    drive = gain / leak * (np.maximum(syn[:, 0] + syn[:, 1] - syn[:, 2], 0.0) - leak)
    equilibrium = drive / (1.0 + syn[:, 3] / leak)
    return rec.times_s.size, float(rec.imem_A[:, 0].max()) / thr, float(equilibrium.max()) / thr, float(syn[:, 1].max())


def test_a_large_jump_does_not_step_the_membrane_past_its_equilibrium():
    """The NMDA jump is > 2× what one step's growth from rest would carry over threshold
    (≈ 10 U_T C_mem / (κ dt) = 40 nA), but the SHUNT holds the equilibrium at ≈ 0.55 of threshold:
    I_mem settles there and the neuron stays silent. Twice the NMDA puts the equilibrium above
    threshold, and it fires."""
    spikes, peak, equilibrium, nmda = shunted_nmda_response(4)
    assert nmda > 2 * 10 * limits.U_T_V * limits.C_MEM_F / (limits.KAPPA_N * DEFAULT_DT_S)
    assert spikes == 0 and 0.4 < equilibrium < 0.7 and peak == pytest.approx(equilibrium, rel=0.01)
    spikes, _, equilibrium, _ = shunted_nmda_response(8)
    assert equilibrium > 1.0 and spikes > 0


def test_mismatch_draws_have_the_requested_spread_and_are_frozen_by_seed():
    net = topologies.joints([topologies.shifted_wta(64, 1) for _ in range(4)])
    a, b, c = (from_spec(net, seed, 0.2, ideal_chip=True) for seed in (1, 1, 2))
    assert np.array_equal(a.leak_A, b.leak_A) and np.array_equal(a.syn_jump_A, b.syn_jump_A)
    assert not np.array_equal(a.leak_A, c.leak_A)
    cv = lambda x: np.std(x) / np.mean(x)  # noqa: E731
    # per-neuron circuits at the calibrated share of the CV, or all of it
    assert cv(a.leak_A) == pytest.approx(0.2 * CALIBRATION.neuron_mismatch, rel=0.15)
    uniform = from_spec(net, 1, 0.2, CALIBRATION.with_values(neuron_mismatch=1.0), ideal_chip=True)
    assert cv(uniform.leak_A) == pytest.approx(0.2, abs=0.03)
    assert cv(uniform.threshold_A) == pytest.approx(0.2, abs=0.03)
    flat = from_spec(net, 1, 0.0, ideal_chip=True)
    assert np.ptp(flat.leak_A) == 0


def test_cam_entries_carry_the_whole_cv_and_repeats_average_it():
    """One entry's weight and pulse extender are drawn at the full CV; a 16-entry synapse is their sum."""
    def input_jumps(repeat):
        chip = from_spec(topologies.shifted_wta(256, 1, repeat=repeat), 3, 0.2, ideal_chip=True)
        first_input = chip.n_neurons
        rows = slice(chip.syn_ptr[first_input], chip.syn_ptr[-1])
        return chip.syn_jump_A[rows]
    single, repeated = input_jumps(1), input_jumps(16)
    cv = lambda x: np.std(x) / np.mean(x)  # noqa: E731
    assert cv(single) > 0.2
    assert cv(repeated) < cv(single) / 2.5


def test_bad_simulation_input_is_refused():
    chip = single_neuron()
    with pytest.raises(ValueError, match="time step"):
        Simulator(chip, dt_s=0.0)
    with pytest.raises(ValueError, match="must be finite and ≥ 0"):
        InputSpikes([-1e-3], [0])
    with pytest.raises(ValueError, match="must be finite and ≥ 0"):
        InputSpikes([np.nan], [0])
    sim = Simulator(chip)
    with pytest.raises(ValueError, match="input channel 3 does not exist"):
        sim.run(0.01, InputSpikes([0.0], [3]))
    sim.run(0.01)
    with pytest.raises(ValueError, match="before the simulator's current time"):
        sim.run(0.01, InputSpikes([0.0], [0]))
    with pytest.raises(ValueError, match="mismatch CV 1.0"):
        from_spec(topologies.shifted_wta(4), 0, 1.0)
