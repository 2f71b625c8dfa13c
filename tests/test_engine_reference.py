"""The compiled engine against the plain reference implementation, spike for spike."""

import numpy as np
import pytest

import reference_engine
from spikearm.engine.inputs import burst
from spikearm.experiments.protocol import RunSettings
from spikearm.network import topologies


@pytest.mark.parametrize("network,active", [
    (topologies.shifted_wta(4, 1), {"reference": 2}),
    (topologies.comparator(4), {"robot": 1, "reference": 1}),
    (topologies.interpolator(), {"reference": 1, "robot_coarse": 1, "robot_fine": 1}),
])
def test_compiled_engine_matches_the_reference_spike_for_spike(network, active):
    sim = RunSettings(seed=7, mismatch_cv=0.2).simulator(network)
    inputs = sum((burst(int(sim.chip.channels(p)[i]), 0.0) for p, i in active.items()),
                 burst(int(sim.chip.channels(next(iter(active)))[0]), 0.05, 3))
    expected = reference_engine.run(sim, 0.12, inputs)
    rec = sim.run(0.12, inputs)
    got = list(zip(np.rint(rec.times_s / sim.dt_s).astype(int) - 1, rec.ids))
    assert len(expected) > 20
    assert got == expected
