"""The compiled, activity-driven engine against the plain reference implementation (every neuron
stepped every step), spike for spike, and in the final state up to the float32 rounding of the
decays the compiled engine takes in closed form (measured ≤ 5e-5 relative, or under 2e-19 A:
currents a million times under I_0, after thousands of steps' decay)."""

import numpy as np
import pytest

from spikearm.chip.instance import from_spec
from spikearm.chip.settings import RunSettings
from spikearm.dynapse2 import limits
from spikearm.engine import InputSpikes, Simulator, kernel
from spikearm.engine.inputs import burst, poisson
from spikearm.experiments.sweeps import sweep_interpolator
from spikearm.network import spec, topologies

import reference_engine


def assert_same_as_reference(sim, duration_s, inputs):
    expected, final = reference_engine.run(sim, duration_s, inputs)
    rec = sim.run(duration_s, inputs)
    got = list(zip(rec.steps.astype(int) - 1, rec.ids))
    assert len(expected) > 20
    assert got == expected
    assert np.array_equal(sim.state.refr_left, final.pop("refr_left"))
    for name, value in final.items():  # a sleeper's decays in closed form: float32 rounding apart
        np.testing.assert_allclose(getattr(sim.state, name), value, rtol=2e-4, atol=1e-18, err_msg=name)  # A


@pytest.mark.parametrize("network,active", [
    (topologies.shifted_wta(4, 1), {"reference": 2}),
    (topologies.comparator(4), {"robot": 1, "reference": 1}),
    (topologies.interpolator(), {"reference": 1, "robot_coarse": 1, "robot_fine": 1}),
])
def test_compiled_engine_matches_the_reference_spike_for_spike(network, active):
    sim = RunSettings(seed=7, mismatch_cv=0.2).simulator(network)
    inputs = sum((burst(int(sim.chip.channels(p)[i]), 0.0) for p, i in active.items()),
                 burst(int(sim.chip.channels(next(iter(active)))[0]), 0.05, 3))
    assert_same_as_reference(sim, 0.12, inputs)


def test_batched_instances_with_quiet_gaps_match_the_reference():
    """The Monte Carlo benchmark's shape: instances side by side, bursts apart by quiet stretches
    (neurons sleep, wake early or late, and the network is at rest in between)."""
    chip = from_spec(topologies.joints([topologies.interpolator()] * 3), seed=2, mismatch_cv=0.2)
    sim = Simulator(chip)
    per = chip.n_inputs // 3
    inputs = sum((burst(j * per + c, start) for j in range(3) for c in (0, 4, 8) for start in (0.0, 0.03, 0.2)),
                 InputSpikes.empty())
    assert_same_as_reference(sim, 0.3, inputs)


def test_a_busy_arm_at_a_coarse_step_matches_the_reference():
    """The arm benchmarks' shape: WTA and comparator, Poisson input on every channel, dt 0.1 ms."""
    chip = from_spec(spec.compose({"wta": topologies.shifted_wta(8, 1), "cmp": topologies.comparator(8)}),
                     seed=1, mismatch_cv=0.2)
    sim = Simulator(chip, 1e-4)
    inputs = poisson(np.arange(chip.n_inputs), 100.0, 0.0, 0.1, np.random.default_rng(0))
    assert_same_as_reference(sim, 0.15, inputs)


def test_counting_spikes_gives_the_counts_of_the_record():
    sim = RunSettings(seed=3).simulator(topologies.interpolator())
    inputs = burst(int(sim.chip.channels("reference")[1]), 0.0) + burst(int(sim.chip.channels("robot_coarse")[1]), 0.0)
    counts = sim.count_spikes(0.2, inputs)
    sim.reset()
    assert counts.sum() > 0
    assert np.array_equal(counts, sim.run(0.2, inputs).counts(sim.chip.n_neurons))


def test_the_network_is_at_rest_only_when_nothing_can_change():
    sim = RunSettings(seed=0).simulator(topologies.interpolator())
    assert not kernel.at_rest(sim.state)  # after reset every neuron is awake for one step
    sim.run(0.01)
    assert kernel.at_rest(sim.state)
    sim.run(0.001, burst(int(sim.chip.channels("reference")[0]), sim.time_s))
    assert not kernel.at_rest(sim.state)
    sim.run(0.6)
    assert kernel.at_rest(sim.state)


def test_a_sleeper_is_taken_for_at_rest_only_once_stepping_brings_it_there():
    """`surely_at_rest` (which lets a woken neuron skip replaying its relaxation) against stepping:
    never before the step its membrane reaches I_0, and within 5 % (+ 3 steps) after it (measured:
    ≤ 2.5 %, the bound's blocks of 64 steps)."""
    checked = 0
    for seed in (0, 1, 2):
        sim = RunSettings(seed=seed, mismatch_cv=0.2).simulator(topologies.interpolator())
        ch = sim.chip.channels
        inputs = burst(int(ch("reference")[1]), 0.0) + burst(int(ch("robot_coarse")[1]), 0.0) \
            + burst(int(ch("robot_fine")[2]), 0.0)
        for stop_s in (0.04, 0.06, 0.1):
            sim.reset()
            sim.run(stop_s, inputs)
            st = sim.state
            for i in np.flatnonzero(~st.is_awake & (st.imem > np.float32(limits.I0_A))):
                stepped = kernel.State(*[a.copy() for a in st])
                steps = 0
                while stepped.imem[i] > limits.I0_A:
                    kernel.relax_step(i, sim.dt_s, limits.I0_A, sim.net, stepped)
                    steps += 1
                assert not kernel.surely_at_rest(i, steps - 1, sim.dt_s, limits.I0_A, sim.net, st)
                assert kernel.surely_at_rest(i, int(steps * 1.05) + 3, sim.dt_s, limits.I0_A, sim.net, st)
                checked += 1
    assert checked >= 10


def test_the_paper_sweep_with_long_sleeps_matches_the_reference():
    """The full-network sweep's first three cases (bursts 0.6 s apart): neurons sleep through each
    read-out and gap, their decays taken in closed form, and wake at the next burst."""
    sweep = sweep_interpolator(4, 4, 1, None, RunSettings(seed=5))
    first = sweep.inputs.times_s < 1.8
    sim = Simulator(sweep.layout)
    assert_same_as_reference(sim, 1.8, InputSpikes(sweep.inputs.times_s[first], sweep.inputs.channels[first]))
