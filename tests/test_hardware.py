"""Placement on DYNAP-SE2 boards, limit errors, the samna-shaped export and its round trip."""

import json

import numpy as np
import pytest

from spikearm.dynapse2 import limits
from spikearm.dynapse2.build import from_configuration
from spikearm.engine import Simulator
from spikearm.experiments.protocol import RunSettings
from spikearm.experiments.sweeps import sweep_comparator, sweep_interpolator, sweep_wta
from spikearm.hardware import configuration, samna_board
from spikearm.hardware.placement import Board, PlacementError, place
from spikearm.network import topologies
from spikearm.network.spec import Connection, Network, Population, all_to_all


def interpolators(coarse, fine, joints, repeat=16):
    nets = [topologies.interpolator(coarse, fine, 1, repeat=repeat) for _ in range(joints)]
    return nets[0] if joints == 1 else topologies.joints(nets)


def assert_within_limits(config):
    """Every entry of an exported configuration, against the chip's limits."""
    configuration.check(config)
    assert 1 <= len(config["chips"]) <= limits.MAX_CHIPS
    for chip in config["chips"]:
        for core in chip["cores"]:
            for p in core["parameters"].values():
                assert 0 <= p["coarse_value"] <= 5 and 0 <= p["fine_value"] <= 255
            for n in core["neurons"]:
                assert len(n["synapses"]) <= 64 and len(n["destinations"]) <= 4
                assert all(0 <= s["tag"] < 2048 and len(s["weight"]) == 4 for s in n["synapses"])
                assert all(-7 <= d["x_hop"] <= 7 and -7 <= d["y_hop"] <= 7 and 0 <= d["tag"] < 2048
                           for d in n["destinations"])


@pytest.mark.parametrize("coarse,fine,joints,repeat,chips", [(4, 4, 1, 16, 1), (4, 4, 4, 16, 1), (16, 8, 4, 4, 4)])
def test_networks_place_and_export_within_every_limit(coarse, fine, joints, repeat, chips):
    net = interpolators(coarse, fine, joints, repeat)
    placement = place(net, Board(chips))
    config = json.loads(json.dumps(configuration.export(placement)))
    assert_within_limits(config)
    assert len(config["spikearm"]["outputs"]) == net.n_neurons
    # populations with different parameter sets never share a physical core
    for a, pa in placement.physical_core.items():
        for b, pb in placement.physical_core.items():
            if set(pa) & set(pb):
                assert net.core_parameters[a] == net.core_parameters[b] or a == b


def test_the_paper_network_lands_on_the_authors_cores():
    placement = place(topologies.interpolator())
    cores = {name: set(placement.core_of[sl].tolist()) for name, sl in placement.table.neuron_slices.items()}
    assert cores["inR"] == {0} and cores["fine"] == {1} and cores["signal"] == {2}
    usage = {u["core"]: u for u in placement.usage()}
    assert usage[0]["neurons"] == 8 and usage[2]["neurons"] == 22 and usage[0]["cam_max"] == 64


def test_every_source_reaches_exactly_its_targets():
    placement = place(interpolators(4, 4, 4), Board(1))
    t = placement.table
    for e in range(0, len(t.post), 7):  # the tag of every CAM entry is sent by its source to that core
        core = placement.core_of[t.post[e]]
        assert any(chip * 4 + k == core and (mask >> k) & 1 and tag == placement.entry_tag[e]
                   for chip, mask, tag in placement.destinations[t.pre[e]] for k in range(4))
    # within a core, a tag identifies one source
    seen = {}
    for e in range(len(t.post)):
        key = (int(placement.core_of[t.post[e]]), int(placement.entry_tag[e]))
        assert seen.setdefault(key, int(t.pre[e])) == t.pre[e]


def test_cam_overflow_names_the_neuron_and_the_fix():
    with pytest.raises(PlacementError, match=r"CAM full: population 'inR' neuron 0 needs 128 CAM entries, 64 more.*repeat ≤ 8"):
        place(topologies.shifted_wta(8, 1))


def test_out_of_cores_says_how_many_more_and_suggests_chips():
    nets = [topologies.interpolator() for _ in range(40)]
    with pytest.raises(PlacementError, match=r"out of cores.*more core.*use more chips"):
        place(topologies.joints(nets), Board(1))


def test_sram_overflow_names_the_neuron_and_monitoring():
    pops = [Population("src", 1, 0)] + [Population(f"t{k}", 1, 4 * k + 1) for k in range(4)]
    params = {0: topologies.parameters.WTA_CORE, **{4 * k + 1: topologies.parameters.WTA_CORE.with_values(
        SOIF_DC_P=(0, k + 2)) for k in range(4)}}
    net = Network([Population("in", 1, virtual=True)] + pops,
                  [Connection("src", f"t{k}", "AMPA", [[0, 0]]) for k in range(4)], params)
    with pytest.raises(PlacementError, match=r"SRAM full: population 'src' neuron 0 projects to 4 chips.*monitor=False"):
        place(net, Board(4))
    # pinned so that three of the targets share chips: fits with monitoring kept
    pinned = {1: 1, 5: 2, 9: 5, 13: 6}
    assert place(net, Board(4), pinned).destinations[0][0][0] == 0


def test_tags_run_out_with_a_clear_error():
    big = Population("src", 1024, 0)
    params = {0: topologies.parameters.WTA_CORE, 1: topologies.parameters.WTA_CORE}
    net = Network([Population("in", 2048, virtual=True), big, Population("t", 1, 1)],
                  [Connection("in", "t", "AMPA", all_to_all(2048, 1)[:32]),
                   Connection("src", "t", "AMPA", all_to_all(1024, 1)[:32])], params)
    assert place(net, Board(4)).entry_tag.max() < 2048
    many = Network([Population("in", 2100, virtual=True), Population("t", 64, 0)],
                   [Connection("in", "t", "AMPA", np.stack([np.arange(2100), np.arange(2100) % 64], 1))],
                   {0: topologies.parameters.WTA_CORE})
    with pytest.raises(PlacementError, match=r"tags exhausted: input 'in' channel 2048.*all 2048 are taken"):
        place(many)


def test_bad_boards_and_pins_are_refused():
    with pytest.raises(ValueError, match="1..4 DYNAP-SE2 chips"):
        Board(5)
    with pytest.raises(PlacementError, match="physical cores 0..3"):
        place(topologies.interpolator(), Board(1), pinned={0: 7})


def test_a_broken_configuration_is_refused():
    config = configuration.export_network(topologies.interpolator())
    config["chips"][0]["cores"][0]["parameters"]["SOIF_GAIN_N"]["coarse_value"] = 6
    with pytest.raises(ValueError, match="SOIF_GAIN_N coarse 6 outside 0..5"):
        configuration.check(config)




@pytest.mark.parametrize("kind", ["wta", "comparator", "interpolator"])
def test_round_trip_gives_the_same_spikes_as_the_description(kind):
    settings = RunSettings(seed=5, mismatch_cv=0.2)
    run = {"wta": lambda s: sweep_wta(4, 1, "wrap", s), "comparator": lambda s: sweep_comparator(4, s),
           "interpolator": lambda s: sweep_interpolator(4, 4, 1, None, s)}[kind]
    direct = run(settings)

    class FromConfiguration(RunSettings):
        def simulator(self, network):
            config = json.loads(json.dumps(configuration.export_network(network)))
            return Simulator(from_configuration(config, self.seed, self.mismatch_cv, self.calibration), self.dt_s)

    via = run(FromConfiguration(seed=5, mismatch_cv=0.2))
    assert direct.record.times_s.size > 0
    assert np.array_equal(direct.record.ids, via.record.ids)
    assert np.array_equal(direct.record.times_s, via.record.times_s)


def test_samna_missing_is_a_clear_message():
    config = configuration.export_network(topologies.interpolator())
    with pytest.raises(RuntimeError, match="samna.*not importable.*SynSense"):
        samna_board.apply(config)


def test_monitored_events_map_back_to_populations():
    from types import SimpleNamespace

    config = configuration.export_network(topologies.interpolator())
    sl = config["spikearm"]["populations"]["neurons"]["signal"]
    tag = config["spikearm"]["outputs"][str(sl[0])]["monitor_tag"]
    events = [SimpleNamespace(event=SimpleNamespace(tag=tag), timestamp=1200),
              SimpleNamespace(event=SimpleNamespace(tag=2047), timestamp=1300)]  # no such output
    assert samna_board.output_spikes(config, events) == [(1200, "signal", 0)]
