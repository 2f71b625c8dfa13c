"""Placement on DYNAP-SE2 boards, limit errors, the exported configuration and its round trip."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from spikearm import trajectory_file
from spikearm.chip.instance import from_configuration, from_spec
from spikearm.chip.interface import ModelChip
from spikearm.chip.settings import HARDWARE, RunSettings
from spikearm.cli import main
from spikearm.dynapse2 import limits
from spikearm.dynapse2.table import ChipLimitError, table
from spikearm.engine import Simulator, SpikeRecord
from spikearm.engine.simulator import DEFAULT_DT_S
from spikearm.experiments.cases import Cases
from spikearm.experiments.sweeps import sweep_comparator, sweep_interpolator, sweep_wta
from spikearm.hardware import capacity, configuration
from spikearm.hardware.placement import Board, PlacementError, place
from spikearm.hardware.samna_model import CLEARED_SYNAPSE
from spikearm.loop.task import network as loop_network
from spikearm.network import topologies
from spikearm.network.parameters import DEFAULT_PRESET, PRESETS
from spikearm.network.spec import Connection, Network, Population, all_to_all


def interpolators(coarse, fine, joints):
    nets = [topologies.interpolator(coarse, fine, 1) for _ in range(joints)]
    return nets[0] if joints == 1 else topologies.joints(nets)


def assert_within_limits(config):
    """Every entry of an exported configuration, against the chip's limits."""
    configuration.check(config)
    assert 1 <= len(config["chips"]) <= limits.MAX_CHIPS
    for chip in config["chips"]:
        assert chip["shared_parameters01"] == chip["shared_parameters23"] == {
            "PG_BUF_N": {"coarse_value": 0, "fine_value": 100}}
        for core in chip["cores"]:
            assert len(core["parameters"]) == 26  # every core parameter, unset ones (0, 0)
            for p in core["parameters"].values():
                assert 0 <= p["coarse_value"] <= 5 and 0 <= p["fine_value"] <= 255
            assert len(core["neurons"]) == 256
            for n in core["neurons"]:
                assert len(n["synapses"]) <= 64 and len(n["destinations"]) <= 4
                assert all(1 <= s["tag"] < 2048 and len(s["weight"]) == 4 for s in n["synapses"])
                assert all(-7 <= d["x_hop"] <= 7 and d["y_hop"] == 0 and 1 <= d["tag"] < 2048
                           for d in n["destinations"])
        assert chip["cores"][0]["neurons"][0] == {"latches": [], "synapses": [], "destinations": []}  # reserved


@pytest.mark.parametrize("coarse,fine,joints,chips", [(4, 4, 1, 1), (4, 4, 4, 1), (16, 8, 4, 4), (16, 8, 4, 1)])
def test_loop_networks_place_and_export_within_every_limit(coarse, fine, joints, chips):
    """The closed loop's network (both directions, clamp, stop), up to 16 × 8 for four joints."""
    net = capacity.network(coarse, fine, joints)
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
    # inR: one excitatory and three inhibitory synapses of 16 entries, as the authors'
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
    """A 17-ring's inner neuron: 1 + 16 synapses × 4 entries. Placing, simulating and reading a
    configuration back are refused alike, in one line."""
    message = r"CAM full: population 'inR' neuron 0 needs 68 CAM entries, 4 more than the 64.*repeat ≤ 3"
    with pytest.raises(ChipLimitError, match=message):
        place(topologies.shifted_wta(17, 1))
    with pytest.raises(ChipLimitError, match=message + r".*ideal_chip=True") as err:
        from_spec(topologies.shifted_wta(17, 1), 0, 0.0)
    assert "\n" not in str(err.value)
    assert from_spec(topologies.shifted_wta(17, 1), 0, 0.0, ideal_chip=True).n_neurons == 34
    assert from_spec(topologies.shifted_wta(16, 3), 0, 0.0).n_neurons == 32  # 1 + 15 synapses × 4 = 64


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
    with pytest.raises(PlacementError,
                       match=r"SRAM full: population 'src' neuron 0 projects to 4 chips.*monitor=False"):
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
    tags = place(net, Board(4, monitor=False)).entry_tag
    assert tags.min() == 1 and tags.max() < 2048  # tag 0 is reserved
    many = Network([Population("in", 2100, virtual=True), Population("t", 64, 0)],
                   [Connection("in", "t", "AMPA", np.stack([np.arange(2100), np.arange(2100) % 64], 1))],
                   {0: topologies.parameters.WTA_CORE})
    with pytest.raises(PlacementError, match=r"tags exhausted: input 'in' channel 2047.*all 2047 usable tags "
                                             r"\(tag 0 is reserved\)"):
        place(many, Board(1, monitor=False))


def test_bad_boards_and_pins_are_refused():
    with pytest.raises(ValueError, match="1..4 DYNAP-SE2 chips"):
        Board(5)
    with pytest.raises(PlacementError, match="physical cores 0..3"):
        place(topologies.interpolator(), Board(1), pinned={0: 7})


@pytest.mark.parametrize("kind,fmt,seed,cv", [("wta", "samna", 5, 0.2), ("comparator", "spikearm", 5, 0.2),
                                              ("interpolator", "samna", 3, 0.2), ("interpolator", "spikearm", 0, 0.0)])
def test_round_trip_through_a_file_gives_the_same_spikes_as_the_description(kind, fmt, seed, cv, tmp_path):
    settings = RunSettings(seed=seed, mismatch_cv=cv)
    run = {"wta": lambda s: sweep_wta(4, 1, "wrap", s), "comparator": lambda s: sweep_comparator(4, s),
           "interpolator": lambda s: sweep_interpolator(4, 4, 1, None, s)}[kind]
    direct = run(settings)

    class FromConfiguration(RunSettings):
        def simulator(self, network):
            configuration.write(tmp_path / "cfg.json", configuration.export_network(network), fmt)
            config = configuration.read(tmp_path / "cfg.json")
            return Simulator(from_configuration(config, self.seed, self.mismatch_cv, self.calibration), self.dt_s)

    via = run(FromConfiguration(seed=seed, mismatch_cv=cv))
    assert direct.record.times_s.size > 0
    assert np.array_equal(direct.record.ids, via.record.ids)
    assert np.array_equal(direct.record.times_s, via.record.times_s)


def two_chip_joints():
    """Two joints' interpolators, joint 1 pinned to chip 1 (its logical cores 4, 5, 6)."""
    net = interpolators(4, 4, 2)
    return net, place(net, Board(2), pinned={4: 4, 5: 5, 6: 6})


def test_chips_sit_in_a_line_and_inputs_are_routed_to_their_chip():
    net, placement = two_chip_joints()
    config = configuration.export(placement)
    outputs = config["spikearm"]["outputs"]
    chip_of = {(o["population"], o["index"]): o["chip"] for o in outputs.values()}
    assert chip_of[("j0.inR", 0)] == 0 and chip_of[("j1.inR", 0)] == 1
    inputs = {(i["population"], i["index"]): i["destinations"] for i in config["spikearm"]["inputs"].values()}
    # the host's events enter at chip 0: x_hop is the target chip, y_hop 0
    assert [(d["x_hop"], d["y_hop"]) for d in inputs[("j0.reference", 0)]] == [(0, 0)]
    assert [(d["x_hop"], d["y_hop"]) for d in inputs[("j1.reference", 0)]] == [(1, 0)]
    # j1's reference drives outR (core 1·4 + 0) and the comparator's relay and inhibitor (core 4 + 2)
    assert inputs[("j1.reference", 0)][0]["core"] == [True, False, True, False]


def test_a_neuron_on_chip_0_reaches_chip_2_two_hops_along_x():
    params = {0: topologies.parameters.WTA_CORE, 8: topologies.parameters.FINE_COMPARATOR_CORE}
    net = Network([Population("in", 1, virtual=True), Population("a", 1, 0), Population("b", 1, 8)],
                  [Connection("in", "a", "AMPA", [[0, 0]]), Connection("a", "b", "AMPA", [[0, 0]])], params)
    config = configuration.export(place(net, Board(3), pinned={0: 0, 8: 8}))
    a = config["spikearm"]["outputs"]["0"]
    sram = config["chips"][0]["cores"][a["core"]]["neurons"][a["neuron"]]["destinations"]
    assert [(d["core"], d["x_hop"], d["y_hop"]) for d in sram] == [([True, False, False, False], 2, 0),
                                                                   ([True] * 4, -7, 0)]  # and its monitor


def test_monitor_tags_are_unique_on_the_board_or_the_limit_is_named():
    net, placement = two_chip_joints()
    config = configuration.export(placement)
    tags = [o["monitor_tag"] for o in config["spikearm"]["outputs"].values()]
    assert len(tags) == 2 * 31 and len(set(tags)) == len(tags) and min(tags) == 1
    big = Network([Population("in", 1, virtual=True)] + [Population(f"p{k}", 250, k) for k in range(9)],
                  [Connection("in", f"p{k}", "AMPA", [[0, 0]]) for k in range(9)],
                  {k: topologies.parameters.WTA_CORE.with_values(SOIF_DC_P=(0, k + 1)) for k in range(9)})
    with pytest.raises(PlacementError, match=r"monitoring: 2250 neurons need board-wide unique monitor tags, "
                                             r"203 more than the 2047 there are \(1\.\.2047\).*--no-monitor"):
        place(big, Board(4))
    assert place(big, Board(4, monitor=False)).monitor_tag is None


def test_the_reserved_neuron_stays_free_and_a_full_core_0_spills_over():
    net = Network([Population("in", 1, virtual=True), Population("p", 256, 0)],
                  [Connection("in", "p", "AMPA", all_to_all(1, 256))], {0: topologies.parameters.WTA_CORE})
    placement = place(net, Board(1))
    assert not np.any((placement.core_of == 0) & (placement.slot_of == 0))
    assert (placement.core_of == 0).sum() == 255 and (placement.core_of == 1).sum() == 1
    with pytest.raises(PlacementError, match=r"holds 256 neurons, 1 more than the 255 it has free "
                                             r"\(neuron 0 of core 0 is reserved\)"):
        place(net, Board(1), pinned={0: 0})


def test_latches_follow_the_circuits_the_model_simulates():
    params = topologies.parameters.WTA_CORE.with_values(SOAD_W_N=(1, 50), SOAD_GAIN_P=(1, 50), SOAD_TAU_P=(1, 50),
                                                        DENM_NMREV_N=(1, 20))
    net = Network([Population("in", 1, virtual=True), Population("n", 2, 1), Population("off", 1, 2)],
                  [Connection("in", "n", "NMDA", [[0, 0]]), Connection("in", "n", "AMPA", [[0, 1]]),
                   Connection("in", "off", "AMPA", [[0, 0]])],
                  {1: params, 2: topologies.parameters.WTA_CORE.with_values(SOIF_DC_P=(0, 0))})
    config = configuration.export(place(net, Board(1)))
    latches = {(o["population"], o["index"]): config["chips"][0]["cores"][o["core"]]["neurons"][o["neuron"]]["latches"]
               for o in config["spikearm"]["outputs"].values()}
    assert latches[("n", 0)] == ["latch_so_dc", "latch_so_adaptation", "latch_denm_nmda"]
    assert latches[("n", 1)] == ["latch_so_dc", "latch_so_adaptation"]  # no NMDA synapse: no gating
    assert latches[("off", 0)] == []  # DC (0, 0) is off


def broken(config, path, value):
    """`config` with the field at `path` (keys and indices) set to `value`."""
    target = config
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return config


@pytest.mark.parametrize("path,value,message", [
    (("chips", 0, "cores", 0, "parameters", "SOIF_GAIN_N", "coarse_value"), 6,
     r"chips\[0\]\.cores\[0\]\.parameters\.SOIF_GAIN_N\.coarse_value: 6 is outside 0\.\.5"),
    (("chips", 0, "cores", 2, "neurons", 3, "synapses", 0, "tag"), 2048,
     r"chips\[0\]\.cores\[2\]\.neurons\[3\]\.synapses\[0\]\.tag: 2048 is outside 0\.\.2047"),
    (("chips", 0, "cores", 0, "neurons", 1, "destinations", 0, "x_hop"), -8, r"x_hop: -8 is outside -7\.\.7"),
    (("chips", 0, "cores", 0, "neurons", 1, "synapses"), [CLEARED_SYNAPSE | {"dendrite": "ampa"}] * 65,
     r"neurons\[1\]\.synapses: 65 CAM entries; 0\.\.64 allowed"),
    (("chips", 0, "cores", 0, "neurons", 1, "latches"), ["latch_so_dc", "latch_turbo"],
     r"latches: .*must list latches"),
    (("chips", 0, "cores", 0, "parameters", "SOIF_TURBO_N"), {"coarse_value": 1, "fine_value": 1},
     r"unknown parameter 'SOIF_TURBO_N'"),
    (("chips", 0, "cores", 1, "neurons", 0, "colour"), "red", r"neurons\[0\]: unknown field 'colour'"),
    (("spikearm", "outputs", "0", "neuron"), 0, r"spikearm\.outputs\.0: neuron 0 of core 0 is reserved"),
    (("spikearm", "inputs", "0", "destinations", 0, "x_hop"), 1, r"hops \(1, 0\) lead off the 1-chip line"),
    (("chips", 0, "cores", 0, "neurons", 0, "latches"), ["latch_soif_kill"],
     r"chips\[0\]\.cores\[0\]\.neurons\[0\]\.latches: \['latch_soif_kill'\] but neuron 0 of core 0 is reserved "
     r".*leave it \[\] and use another neuron"),
    (("chips", 0, "cores", 0, "neurons", 0, "synapses"), [CLEARED_SYNAPSE | {"dendrite": "ampa", "tag": 5}],
     r"neurons\[0\]\.synapses: .* but neuron 0 of core 0 is reserved"),
    (("chips", 0, "cores", 0, "neurons", 0, "destinations"), [{"core": [True] * 4, "x_hop": 0, "y_hop": 0, "tag": 5}],
     r"neurons\[0\]\.destinations: .* but neuron 0 of core 0 is reserved"),
    (("chips", 0, "cores", 2, "neurons", 3, "synapses", 0, "tag"), 0,
     r"neurons\[3\]\.synapses\[0\]\.tag: 0 is reserved .*use a tag in 1\.\.2047"),
    (("chips", 0, "cores", 0, "neurons", 1, "destinations", 0, "tag"), 0,
     r"neurons\[1\]\.destinations\[0\]\.tag: 0 is reserved"),
    (("spikearm", "inputs", "0", "destinations", 0, "tag"), 0,
     r"spikearm\.inputs\.0\.destinations\[0\]\.tag: 0 is reserved"),
    (("chips", 0, "cores", 2, "neurons", 3, "synapses", 0, "stp"), True,
     r"neurons\[3\]\.synapses\[0\]\.stp: true: spikearm does not model short-term plasticity"),
    (("chips", 0, "cores", 0, "neurons", 1, "destinations", 0, "core"), [False] * 4,
     r"neurons\[1\]\.destinations\[0\]\.core: names no target core"),
])
def test_a_configuration_over_a_limit_is_refused_naming_the_field(path, value, message, tmp_path):
    config = broken(json.loads(json.dumps(configuration.export_network(topologies.interpolator()))), path, value)
    with pytest.raises(ValueError, match=message):
        configuration.check(config)
    with pytest.raises(ValueError, match=message):  # and no file is written
        configuration.write(tmp_path / "cfg.json", config)
    assert not (tmp_path / "cfg.json").exists()


@pytest.mark.parametrize("fmt", ["spikearm", "samna"])
def test_a_truncated_file_is_refused_in_one_line(fmt, tmp_path):
    path = tmp_path / "cfg.json"
    configuration.write(path, configuration.export_network(topologies.interpolator()), fmt)
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    with pytest.raises(ValueError, match=r"cfg\.json: not valid JSON at line \d+ column \d+ .*truncated"):
        configuration.read(path)


def test_a_file_missing_a_field_is_refused_naming_it(tmp_path):
    config = json.loads(json.dumps(configuration.export_network(topologies.interpolator())))
    del config["chips"][0]["cores"][3]["neurons"][7]["destinations"]
    (tmp_path / "cfg.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match=r"chips\[0\]\.cores\[3\]\.neurons\[7\]: field 'destinations' is missing"):
        configuration.read(tmp_path / "cfg.json")


def test_a_two_chip_configuration_builds_the_same_chip_instance_as_its_description():
    net, placement = two_chip_joints()
    config = json.loads(json.dumps(configuration.export(placement)))
    direct, via = from_spec(net, 3, 0.2), from_configuration(config, 3, 0.2)
    for f in dataclasses.fields(direct):
        a, b = getattr(direct, f.name), getattr(via, f.name)
        assert np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b, f.name
    # and a route to the wrong chip is caught: j1's reference sent to chip 0 lands on j0's tags there
    channel = config["spikearm"]["populations"]["inputs"]["j1.reference"][0]
    config["spikearm"]["inputs"][str(channel)]["destinations"][0]["x_hop"] = 0
    with pytest.raises(ValueError, match=rf"spikearm\.inputs\.{channel}\.destinations\[0\]: tag \d+ on chip 0 core \d "
                                         r"is sent by two sources"):
        from_configuration(config)


LOOP_CASES = (("reference", 2, 3), ("reference_down", 9, 4), ("reference_stop", 15, 0), ("reference", 5, 5))
"""(reference input, its cell = the robot's coarse cell, robot fine cell) as the loop sends them:
ahead upwards at f*, ahead downwards at F−1−f*, stop anywhere in the cell, and upwards off f*."""


def spikes(chip, joints):
    """Every joint driven alike through LOOP_CASES, with the hardware protocol."""
    cases, records = Cases(ModelChip(sim=Simulator(chip)), HARDWARE, DEFAULT_DT_S), []
    for ref, cell, fine in LOOP_CASES:
        active = {}
        for j in range(joints):
            active.update({f"j{j}.{ref}": cell, f"j{j}.robot_coarse": cell, f"j{j}.robot_fine": fine})
        records.append(cases.run(active)[0])
    return SpikeRecord.join(records)


@pytest.mark.parametrize("seed,cv", [(0, 0.0), (3, 0.2)])
def test_the_exported_loop_network_replays_spike_for_spike(seed, cv, tmp_path):
    """Four closed-loop joints of 16 × 8 on a 4-chip board: exported, read back and simulated,
    they fire exactly as their description does — and do what the loop needs (the nominal chip:
    `signal` exactly where the robot is at the reference's threshold or stop cell)."""
    net = capacity.network(16, 8, 4)
    configuration.write(tmp_path / "cfg.json", configuration.export_network(net, Board(4)), "samna")
    via = from_configuration(configuration.read(tmp_path / "cfg.json"), seed, cv)
    direct = from_spec(net, seed, cv)
    a, b = spikes(direct, 4), spikes(via, 4)
    assert np.array_equal(a.ids, b.ids) and np.array_equal(a.times_s, b.times_s)
    for j in range(4):  # winners 2 + 1, 9 − 1, 15, 5 + 1; `signal` in the first three cases only
        assert [a.of(direct.ids(f"j{j}.inR")[k]).ids.size > 0 for k in (3, 8, 15, 6)] == [True] * 4
        signal = a.of(direct.ids(f"j{j}.signal")).times_s
        in_case = [np.any((signal >= k * HARDWARE.case_s) & (signal < (k + 1) * HARDWARE.case_s)) for k in range(4)]
        assert cv > 0 or in_case == [True, True, True, False]


ARM = Path(__file__).parents[1] / "docs" / "arm.toml"


def test_export_writes_the_network_run_simulates(tmp_path, capsys):
    """`export --file arm.toml` holds the four joints' loop networks — direction inputs, clamp,
    stop relay, the default preset's redundant AND units — entry for entry as `spikearm run --file`
    builds them; `--coarse 16 --fine 8
    --joints 4 --chips 4` fits every chip limit."""
    main(["export", "--file", str(ARM), "--out", str(tmp_path / "arm.json")])
    config = configuration.read(tmp_path / "arm.json")
    assert_within_limits(config)
    simulated = table(loop_network(trajectory_file.load(ARM, PRESETS[DEFAULT_PRESET])))  # the commands' network
    exported = configuration.table(config)
    assert {n for n in exported.input_slices} >= {f"j{j}.reference_{d}" for j in range(4) for d in ("down", "stop")}
    assert dict(exported.neuron_slices) == dict(simulated.neuron_slices)
    for name in ("pre", "post", "dendrite", "weight_mask"):
        assert sorted(np.repeat(getattr(exported, name), exported.repeat)) == \
            sorted(np.repeat(getattr(simulated, name), simulated.repeat)), name
    main(["export", "--coarse", "16", "--fine", "8", "--offset", "1", "--joints", "4", "--chips", "4",
          "--out", str(tmp_path / "cfg.json")])
    assert "at most 64 per neuron" in capsys.readouterr().out
    assert_within_limits(configuration.read(tmp_path / "cfg.json"))


@pytest.mark.parametrize("args,words", [
    (["export", "--coarse", "17", "--fine", "8", "--out", "x.json"],
     ["population 'inR' neuron 0 needs 68 CAM entries", "than the 64", "repeat ≤ 3"]),
    (["sweep", "wta", "--positions", "17", "--offset", "3"],
     ["population 'inR' neuron 0 needs 68 CAM entries", "--ideal-chip"]),
])
def test_a_network_that_does_not_fit_is_refused_in_one_line(args, words, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_:
        main(args)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.count("\n") == 1 and err.startswith("spikearm: error: CAM full")
    assert all(w in err for w in words), err
    assert not (tmp_path / "x.json").exists()


def test_beyond_the_chip_only_when_asked_and_the_results_say_so(tmp_path):
    main(["sweep", "wta", "--positions", "16", "--offset", "3", "--mismatch", "0", "--json", str(tmp_path / "a.json")])
    deployed = json.loads((tmp_path / "a.json").read_text())
    assert "ideal_chip" not in deployed
    winners = [c["inner_counts"].index(max(c["inner_counts"])) for c in deployed["cases"]]
    assert winners == [(i + 3) % 16 for i in range(16)]
    main(["sweep", "wta", "--positions", "17", "--offset", "3", "--mismatch", "0", "--ideal-chip",
          "--json", str(tmp_path / "b.json")])
    assert json.loads((tmp_path / "b.json").read_text())["ideal_chip"] is True
