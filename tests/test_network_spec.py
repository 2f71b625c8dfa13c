import numpy as np
import pytest

from spikearm.chip.instance import from_spec
from spikearm.dynapse2.table import table
from spikearm.network import parameters, topologies
from spikearm.network.spec import Connection, Network, ParameterSet, Population


def test_interpolator_has_the_papers_31_neurons_on_the_authors_cores():
    net = topologies.interpolator(4, 4, 1)
    assert net.n_neurons == 31
    cores = {p.name: p.core for p in net.neurons}
    assert cores["outR"] == cores["inR"] == 0
    assert cores["fine"] == 1
    assert {cores[n] for n in ("cmprobp", "cmprefp", "linh", "cmpout", "signal")} == {2}
    # every synapse over 16 entries × one base weight, as the authors' over 16 (their efficacy: below)
    assert all(c.repeat == 16 and c.weight_mask == 0b0001 for c in net.connections)


def test_synapses_keep_the_authors_efficacy_on_the_deployed_sets():
    """Nominal chip: each synapse's current jump with the deployed sets and entries equals the
    authors' (their biases, 16 entries each) within the bias generator's steps — for the
    paper's network, and for a 16-ring whose inner neurons keep 4 entries per synapse."""
    for ours, theirs in (
            (topologies.interpolator(), topologies.interpolator(repeat=parameters.AUTHORS_REPEAT, core_parameters=(
                parameters.AUTHORS_WTA_CORE, parameters.AUTHORS_FINE_COMPARATOR_CORE,
                parameters.AUTHORS_COMPARATOR_CORE))),
            (topologies.shifted_wta(16, 3), topologies.shifted_wta(16, 3, repeat=parameters.AUTHORS_REPEAT,
                                                                   core_parameters=parameters.AUTHORS_WTA_CORE))):
        a, b = from_spec(ours, 0, 0.0), from_spec(theirs, 0, 0.0, ideal_chip=True)
        assert np.array_equal(a.syn_post, b.syn_post) and np.array_equal(a.syn_ptr, b.syn_ptr)
        assert np.allclose(a.syn_jump_A, b.syn_jump_A, rtol=0.013)
    assert max(table(ours).cam_entries()) == 64 and max(table(theirs).cam_entries()) == 256


def test_the_loop_network_drives_one_outer_ring_at_three_shifts():
    """`reference[i]` → outR[i+x], `reference_down[i]` → outR[i−x], `reference_stop[i]` → outR[i]
    (clamped), outR[j] → inR[j]; the stop input reaches the fine comparator through `stop`."""
    net = topologies.interpolator(6, 4, 2, boundary="clamp", bidirectional=True)
    pairs = {(c.source, c.target): [tuple(p) for p in c.pairs] for c in net.connections if c.dendrite == "AMPA"}
    assert pairs["reference", "outR"] == [(0, 2), (1, 3), (2, 4), (3, 5), (4, 5), (5, 5)]
    assert pairs["reference_down", "outR"] == [(0, 0), (1, 0), (2, 0), (3, 1), (4, 2), (5, 3)]
    assert pairs["reference_stop", "outR"] == [(i, i) for i in range(6)]
    assert pairs["outR", "inR"] == [(i, i) for i in range(6)]
    assert pairs["reference_stop", "stop"] == [(i, 0) for i in range(6)] and pairs["stop", "fine"] == [(0, 0)]
    assert pairs["robot_fine", "fine"] == [(1, 0), (2, 0)]


@pytest.mark.parametrize("n,x", [(4, 1), (8, 3), (16, 3), (5, -2)])
def test_wrapping_shift_targets(n, x):
    net = topologies.shifted_wta(n, x)
    (conn,) = [c for c in net.connections if (c.source, c.target) == ("outR", "inR")]
    assert [tuple(p) for p in conn.pairs] == [(i, (i + x) % n) for i in range(n)]
    (inh,) = [c for c in net.connections if c.dendrite == "SHUNT"]
    assert len(inh.pairs) == n * (n - 1) and not any(a == b for a, b in inh.pairs)


def test_clamped_shift_stops_at_the_ends():
    assert list(topologies.shift_targets(5, 2, "clamp")) == [2, 3, 4, 4, 4]
    assert list(topologies.shift_targets(5, -2, "clamp")) == [0, 0, 0, 1, 2]


def test_comparator_unit_wiring_follows_the_authors():
    """Their comparator script (the shared recording) drives the inhibitor from both inputs
    through AMPA; their full network drives it from the robot through NMDA."""
    net = topologies.comparator(4)
    dend = {(c.source, c.target, c.dendrite) for c in net.connections}
    assert ("robot", "linh", "AMPA") in dend and ("reference", "linh", "AMPA") in dend
    full = {(c.source, c.target, c.dendrite) for c in topologies.interpolator().connections}
    assert ("robot_coarse", "linh", "NMDA") in full and ("reference", "linh", "AMPA") in full
    (gaba,) = [c for c in net.connections if c.dendrite == "GABA"]
    (shunt,) = [c for c in net.connections if c.dendrite == "SHUNT"]
    # the kick is a quarter of a synapse: 16 entries × one base weight, on the authors' SHUNT gain
    assert gaba.precise_delay and gaba.repeat == shunt.repeat == 16 and shunt.weight_mask == 0b0001
    core = net.core_parameters[topologies.COMPARATOR_CORE].values
    assert core["DESC_IGAIN_P"] == parameters.AUTHORS_COMPARATOR_CORE.values["DESC_IGAIN_P"]


def test_compose_puts_joints_on_their_own_cores():
    net = topologies.joints([topologies.interpolator(), topologies.interpolator(8, 4, 2)])
    assert net.n_neurons == 31 + (8 * 2 + 8 * 4 + 1 + 6)
    # joint k keeps the paper's layout on (logical) chip k: WTA core 0, fine 1, comparators 2
    assert net.population("j1.inR").core == 4 and net.population("j1.fine").core == 5
    assert net.population("j1.signal").core == 6
    assert set(net.core_parameters) == {0, 1, 2, 4, 5, 6}


@pytest.mark.parametrize("call,words", [
    (lambda: topologies.shifted_wta(1, 0), ["positions = 1", "≥ 2"]),
    (lambda: topologies.shifted_wta(4, 4), ["offset 4", "≤ 3"]),
    (lambda: topologies.shifted_wta(4, 3, "clamp"), ["offset 3", "≤ 2", "clamp"]),
    (lambda: topologies.shifted_wta(4, 1, "reflect"), ["boundary 'reflect'", "wrap, clamp"]),
    (lambda: topologies.interpolator(4, 4, 1, fine_threshold=4), ["fine threshold 4", "0..3"]),
    (lambda: ParameterSet({"SOIF_GAIN_N": (6, 80)}), ["SOIF_GAIN_N", "coarse value 6", "0..5"]),
    (lambda: ParameterSet({"SOIF_GAIN_N": (3, 256)}), ["fine value 256", "0..255"]),
    (lambda: ParameterSet({"SOIF_GAIN": (3, 80)}), ["unknown DYNAP-SE2 parameter 'SOIF_GAIN'", "SOIF_GAIN_N"]),
    (lambda: Connection("a", "b", "GLUT", [[0, 0]]), ["unknown dendrite 'GLUT'", "AMPA"]),
    (lambda: Connection("a", "b", "AMPA", [[0, 0]], weight_mask=16), ["weight mask 16", "0..15"]),
    (lambda: Connection("a", "b", "AMPA", [[0, 0]], repeat=65), ["repeat 65", "1..64"]),
])
def test_bad_descriptions_get_one_clear_message(call, words):
    with pytest.raises(ValueError) as err:
        call()
    for w in words:
        assert w in str(err.value)


def test_network_checks_references_and_indices():
    pops = [Population("in", 2, virtual=True), Population("a", 2)]
    with pytest.raises(ValueError, match="no parameter set"):
        Network(pops, [], {})
    with pytest.raises(ValueError, match="outside the populations' sizes"):
        Network(pops, [Connection("in", "a", "AMPA", [[0, 2]])], {0: parameters.WTA_CORE})
    with pytest.raises(ValueError, match="'b' is not a population"):
        Network(pops, [Connection("in", "b", "AMPA", [[0, 0]])], {0: parameters.WTA_CORE})
    with pytest.raises(ValueError, match="virtual"):
        Network(pops, [Connection("a", "in", "AMPA", [[0, 0]])], {0: parameters.WTA_CORE})


def test_specs_are_frozen():
    net = topologies.shifted_wta(4, 1)
    with pytest.raises(Exception):
        net.connections[0].pairs[0, 0] = 3
    with pytest.raises(Exception):
        net.core_parameters[5] = parameters.WTA_CORE
    assert np.array_equal(net.connections[0].pairs[:, 0], np.arange(4))
