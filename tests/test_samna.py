"""samna's side: the JSON samna reads (cross-checked against Rockpool's independent serializer of
samna's object model) and the board driver against a strict stand-in of samna."""

import json
import sys

import pytest

from spikearm import cli
from spikearm.dynapse2 import biases
from spikearm.experiments import recordings
from spikearm.hardware import capacity, configuration, samna_board, samna_json
from spikearm.hardware.placement import Board, place
from spikearm.network import topologies
from spikearm.network.parameters import DEFAULT_PRESET, PRESETS

import strict_samna


@pytest.fixture(scope="module")
def paper():
    """The paper's network exported for one chip, as a file would hold it."""
    return json.loads(json.dumps(configuration.export_network(topologies.interpolator())))


def where(config, population, index=0):
    o = next(o for o in config["spikearm"]["outputs"].values() if (o["population"], o["index"]) == (population, index))
    return o["chip"], o["core"], o["neuron"]


def test_samna_json_has_cereal_shapes_and_samna_enums(paper):
    doc = samna_json.dumps(paper)
    assert list(doc) == ["value0", "spikearm"]  # samna's from_json reads the first member
    chip = doc["value0"]["chips"][0]
    assert sorted(chip)[:4] == ["bioamps", "cores", "dvsIf", "enablePg0ReferenceMonitor"]
    _, core, slot = where(paper, "cmpout")
    neuron = chip["cores"][f"value{core}"]["neurons"][f"value{slot}"]
    assert list(neuron["synapses"]) == [f"value{k}" for k in range(64)] and len(neuron["destinations"]) == 4
    codes = [neuron["synapses"][f"value{k}"]["dendrite"] for k in range(64)]
    # cmpout: 16 NMDA from each relay, 16 GABA (precise delay) and 16 SHUNT (weight bit 0) from its inhibitor
    assert codes == [256] * 32 + [512] * 16 + [128] * 16
    shunt = neuron["synapses"]["value48"]
    assert shunt["weight"] == {"value0": True, "value1": False, "value2": False, "value3": False}
    assert neuron["synapses"]["value32"]["preciseDelay"] is True and neuron["latchSoDc"] is True
    params = {p["key"]: p["value"] for p in chip["cores"][f"value{core}"]["parameters"]}
    assert params["SYPD_DLY0_P"]["coarseValue"] == 2 and params["SYPD_DLY0_P"]["fineValue"] == 200
    assert params["SOIF_GAIN_N"]["type"] == ord("N") and params["SOIF_DC_P"]["type"] == ord("P")
    assert chip["sharedParameters01"] == chip["sharedParameters23"] == [
        {"key": "PG_BUF_N", "value": {"type": 78, "coarseValue": 0, "fineValue": 100, "_address": 0, "_cookie": 0,
                                      "_initialType": 1, "_switchableType": False}}]
    unused = 17
    assert chip["cores"]["value3"]["neurons"][f"value{unused}"]["synapses"]["value0"] == {
        "dendrite": 0, "stp": False, "weight": {f"value{k}": False for k in range(4)}, "preciseDelay": False,
        "mismatchedDelay": False, "tag": 0}


def rockpool_configuration(config):
    """The same configuration as Rockpool's samna_alias objects (its own serializer of samna's model)."""
    alias = pytest.importorskip("rockpool.devices.dynapse.samna_alias")
    from spikearm.hardware.samna_model import all_slots

    def params(values):
        return {name: alias.Dynapse2Parameter(type=name[-1], coarse_value=p["coarse_value"],
                                              fine_value=p["fine_value"],
                                              _initial_type=alias.ParameterType[name[-1].lower()])
                for name, p in values.items()}

    def neuron(n):
        synapses, destinations = all_slots(n)
        return alias.Dynapse2Neuron(
            synapses=[alias.Dynapse2Synapse(dendrite=alias.Dendrite[s["dendrite"]], stp=s["stp"], weight=s["weight"],
                                            precise_delay=s["precise_delay"], mismatched_delay=s["mismatched_delay"],
                                            tag=s["tag"]) for s in synapses],
            destinations=[alias.Dynapse2Destination(core=d["core"], x_hop=d["x_hop"], y_hop=d["y_hop"], tag=d["tag"])
                          for d in destinations],
            **{name: name in n["latches"] for name in strict_samna.LATCHES})

    def core(c, k):
        enables = alias.Dynapse2Core_CoreSadcEnables(*[False] * 14)
        return alias.Dynapse2Core(neurons=[neuron(n) for n in c["neurons"]], neuron_monitoring_on=False,
                                  monitored_neuron=0, parameters=params(c["parameters"]), sadc_enables=enables,
                                  enable_syaw_stdbuf_an=False, enable_pulse_extender_monitor1=False,
                                  enable_pulse_extender_monitor2=False, _id=k)

    def chip(c):
        zero = alias.Vec2_int(0, 0)
        dvs = alias.Dynapse2DvsInterface(
            drop_events=False, dvs_mode=alias.DvsMode.Dvs128, off_events=False, on_events=False,
            pooling_shift=alias.Vec2_unsigned_int(0, 0), copy_events=False, copy_hop=zero,
            davis_req_ack_bugfix_delay_ns=0, origin=alias.Vec2_unsigned_int(0, 0), max=alias.Vec2_unsigned_int(0, 0),
            pixel_destinations=[], filter=alias.Dynapse2DvsFilter())
        bioamps = alias.Dynapse2Bioamps(common_parameters={}, channel_parameters=[], param_gen2_powerdown=False,
                                        gain=0, separate_parameters=False, monitor_channel_thuc=False,
                                        monitor_channel_thdc=False, monitor_channel_qfruc=False,
                                        monitor_channel_oruc=False, monitor_channel_osuc=False,
                                        monitor_channel_oauc=False, route=[])
        return alias.Dynapse2Chip(
            cores=[core(x, k) for k, x in enumerate(c["cores"])], global_parameters={},
            shared_parameters01=params(c["shared_parameters01"]), shared_parameters23=params(c["shared_parameters23"]),
            sadc_group_parameters01=[], sadc_group_parameters23=[],
            sadc_enables=alias.Dynapse2Chip_ConfigSadcEnables(*[False] * 8), dvs_if=dvs, bioamps=bioamps,
            enable_pg0_reference_monitor=False, enable_pg1_reference_monitor=False, param_gen0_powerdown=False,
            param_gen1_powerdown=False)

    return alias.Dynapse2Configuration(chips=[chip(c) for c in config["chips"]])


def test_samna_json_is_what_rockpools_samna_alias_writes_for_the_same_configuration():
    config = json.loads(json.dumps(configuration.export_network(
        topologies.joints([topologies.interpolator()] * 2), Board(2), pinned={4: 4, 5: 5, 6: 6})))
    theirs = json.loads(rockpool_configuration(config).to_json())
    assert json.loads(json.dumps(samna_json.dumps(config)))["value0"] == theirs["value0"]


def test_export_help_says_the_samna_file_is_unverified_and_points_to_apply(capsys):
    cli.main(["export", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "Unverified: no public source gives samna's parameter addresses" in text
    assert "program a board with samna_board.apply" in text


def test_both_file_formats_read_back_into_the_same_configuration(tmp_path):
    """`spikearm export` (the closed loop's network, C = F = 4) in either format."""
    loop_network = json.loads(json.dumps(configuration.export_network(  # the commands' network (its preset)
        capacity.network(4, 4, 1, redundancy=PRESETS[DEFAULT_PRESET]))))
    for fmt in configuration.FORMATS:
        assert cli.main(["export", "--out", str(tmp_path / f"{fmt}.json"), "--format", fmt]) is None
        assert configuration.read(tmp_path / f"{fmt}.json") == loop_network


@pytest.mark.parametrize("edit,message", [
    (lambda d: d["value0"]["chips"][0]["cores"]["value2"]["neurons"]["value5"]["synapses"]["value3"].update(dendrite=3),
     r"samna configuration value0\.chips\[0\]\.cores\[2\]\.neurons\[5\]\.synapses\[3\]\.dendrite: 3 is not a "
     r"samna Dendrite \(none 0, ampa 1024, gaba 512, nmda 256, shunt 128\)"),
    (lambda d: d["value0"]["chips"][0]["cores"]["value2"]["neurons"]["value5"]["synapses"]["value40"]
     .update(dendrite=False),
     r"synapses\[40\]\.dendrite: False is not a samna Dendrite"),
    (lambda d: d["value0"]["chips"][0]["cores"]["value2"]["neurons"]["value5"]["synapses"]["value40"]
     .update(dendrite=0.0),
     r"synapses\[40\]\.dendrite: 0\.0 is not a samna Dendrite"),
    (lambda d: d["value0"]["chips"][0]["cores"]["value1"]["neurons"]["value9"].update(latchTurbo=True),
     r"neurons\[9\]: unknown field 'latchTurbo'"),
    (lambda d: d["value0"]["chips"][0]["cores"]["value1"]["neurons"]["value9"]["synapses"].pop("value63"),
     r"neurons\[9\]\.synapses: must hold exactly 64 items value0\.\.value63"),
    (lambda d: d["value0"]["chips"][0]["cores"]["value0"]["parameters"][0]["value"].update(fineValue=300),
     r"chips\[0\]\.cores\[0\]\.parameters\.DEAM_EGAIN_P\.fine_value: 300 is outside 0\.\.255"),
    # unknown fields anywhere, a parameter twice
    (lambda d: d["value0"].update(extra=1), r"samna configuration value0: unknown field 'extra'; .* are chips$"),
    (lambda d: d["value0"]["chips"][0]["cores"]["value1"]["parameters"][0]["value"].update(fooBar=7),
     r"cores\[1\]\.parameters\.DEAM_EGAIN_P: unknown field 'fooBar'"),
    (lambda d: d["value0"]["chips"][0]["cores"]["value1"]["parameters"][0].update(note="x"),
     r"cores\[1\]\.parameters\[0\]: unknown field 'note'; samna's fields here are key, value"),
    (lambda d: d["value0"]["chips"][0]["cores"]["value1"]["parameters"].append(
        d["value0"]["chips"][0]["cores"]["value1"]["parameters"][3]),
     r"cores\[1\]\.parameters\[26\]: DEGA_ITAU_P is also entry 3; samna's map holds each parameter once"),
    # settings spikearm does not model: refused, never dropped
    (lambda d: d["value0"]["chips"][0]["cores"]["value1"]["parameters"][0]["value"].update(_address=123),
     r"parameters\.DEAM_EGAIN_P\._address: found 123; spikearm accepts only 0 here \(it does not model"),
    (lambda d: d["value0"]["chips"][0]["cores"]["value1"]["parameters"][0]["value"].update(_initialType=1),
     r"parameters\.DEAM_EGAIN_P\._initialType: found 1; spikearm accepts only 0 here \(DEAM_EGAIN_P is P-type"),
    (lambda d: d["value0"]["chips"][0]["cores"]["value1"].update(neuronMonitoringOn=True),
     r"cores\[1\]\.neuronMonitoringOn: found true; spikearm accepts only false here"),
    (lambda d: d["value0"]["chips"][0]["cores"]["value1"].update(_id=5),
     r"cores\[1\]\._id: found 5; spikearm accepts only 1"),
    (lambda d: d["value0"]["chips"][0]["dvsIf"].update(dvsMode=2),
     r"chips\[0\]\.dvsIf\.dvsMode: found 2; spikearm accepts only 0"),
    (lambda d: d["value0"]["chips"][0]["sadcEnables"].update(SyW42=True),
     r"chips\[0\]\.sadcEnables: unknown field 'SyW42'"),
    # an unused slot (dendrite none) must be cleared entirely
    (lambda d: d["value0"]["chips"][0]["cores"]["value3"]["neurons"]["value17"]["synapses"]["value0"].update(stp=1),
     r"neurons\[17\]\.synapses\[0\]\.stp: found 1; spikearm accepts only false here "
     r"\(the slot is unused \(dendrite 0, none\): every field cleared\)$"),
])
def test_a_bad_samna_file_is_refused_naming_the_field(paper, edit, message, tmp_path):
    doc = json.loads(json.dumps(samna_json.dumps(paper)))
    edit(doc)
    (tmp_path / "cfg.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=message):
        configuration.read(tmp_path / "cfg.json")


@pytest.fixture
def samna(monkeypatch):
    """The strict stand-in installed as `samna`, with one board of two chips."""
    board = strict_samna.Dynapse2Interface(n_chips=2)
    monkeypatch.setitem(sys.modules, "samna", strict_samna.module([board]))
    return board


def test_samna_missing_is_a_clear_message(paper, monkeypatch):
    monkeypatch.setitem(sys.modules, "samna", None)  # import samna raises ImportError
    with pytest.raises(RuntimeError, match="samna.*not importable.*SynSense"):
        samna_board.apply(paper, board=None)


def test_apply_writes_every_slot_latch_and_parameter_and_clears_stale_ones(paper, samna):
    stale = samna.get_model()._configuration.chips[0].cores[0].neurons[200]  # a previous experiment's neuron
    synapses = stale.synapses
    synapses[5].tag, synapses[5].dendrite = 77, strict_samna.Dendrite.ampa
    stale.synapses, stale.latch_soif_kill = synapses, True
    samna.calls.clear()
    samna_board.apply(paper, samna, settle_s=0)
    assert [c[0] for c in samna.calls] == ["get_model", "reset", "apply_configuration"]
    assert samna.calls[1] == ("reset", "PowerCycle", 0b11)  # both chips of the board
    chip = samna.calls[2][1]["chips"][0]
    cores = chip["cores"]
    assert chip["shared_parameters01"]["PG_BUF_N"] == chip["shared_parameters23"]["PG_BUF_N"] == (0, 100)
    assert cores[0]["parameters"]["SOIF_GAIN_N"] == (3, 80) and cores[0]["parameters"]["DEGA_ITAU_P"] == (0, 0)
    assert cores[2]["parameters"]["SYPD_DLY1_P"] == (5, 200) and cores[3]["parameters"]["SOIF_LEAK_N"] == (0, 0)
    # set on the board's own parameter objects: samna's map keeps the parameters spikearm does not set
    assert list(cores[0]["parameters"]) == list(strict_samna.CORE_PARAMETERS)
    _, core, slot = where(paper, "inR", 2)
    inr = cores[core]["neurons"][slot]
    # inR[2]: 16 AMPA entries from outR[1], then 16 SHUNT from each other inR, each with one base
    # weight: all 64 slots used
    assert [s["dendrite"] for s in inr["synapses"]] == ["ampa"] * 16 + ["shunt"] * 48
    assert len({s["tag"] for s in inr["synapses"]}) == 4
    assert all(s["weight"] == [True, False, False, False] for s in inr["synapses"])
    assert inr["latches"] == {name: name == "latch_so_dc" for name in strict_samna.LATCHES}
    _, core, slot = where(paper, "fine")
    fine = cores[core]["neurons"][slot]
    assert [s["dendrite"] for s in fine["synapses"]] == ["ampa"] * 16 + ["none"] * 48
    assert fine["synapses"][16:] == [{"dendrite": "none", "weight": [False] * 4, "tag": 0, "stp": False,
                                      "precise_delay": False, "mismatched_delay": False}] * 48
    tag = paper["spikearm"]["outputs"][str(paper["spikearm"]["populations"]["neurons"]["fine"][0])]["monitor_tag"]
    # fine → out_inB on its own chip, then its monitor copy, then two cleared slots
    assert fine["destinations"][0]["x_hop"] == 0 and fine["destinations"][0]["core"] == [False, False, True, False]
    assert fine["destinations"][1:] == [{"core": [True] * 4, "x_hop": -7, "y_hop": 0, "tag": tag}] + [
        {"core": [False] * 4, "x_hop": 0, "y_hop": 0, "tag": 0}] * 2
    # the stale neuron and the reserved one: every slot cleared, every latch off
    for neuron in (cores[0]["neurons"][200], cores[0]["neurons"][0]):
        assert {s["dendrite"] for s in neuron["synapses"]} == {"none"} and {s["tag"] for s in neuron["synapses"]} == {0}
        assert not any(neuron["latches"].values()) and {d["tag"] for d in neuron["destinations"]} == {0}


@pytest.mark.parametrize("reset_clears", [True, False])
def test_chips_beyond_the_configuration_are_reset_and_cleared(paper, samna, monkeypatch, reset_clears):
    """A one-chip configuration on a two-chip board: chip 1 ends with every slot empty, every latch
    off and no monitoring, whether or not samna's reset clears what the model holds."""
    if not reset_clears:
        monkeypatch.setattr(strict_samna.Dynapse2Model, "reset",
                            lambda model, kind, mask: model._board.calls.append(("reset", kind.name, mask)))
    chip = samna.get_model()._configuration.chips[1]  # a previous experiment: neuron 5 sends into chip 0
    neuron = chip.cores[0].neurons[5]
    destinations, synapses = neuron.destinations, neuron.synapses
    destinations[0].core, destinations[0].x_hop, destinations[0].tag = [True] * 4, -1, 7
    synapses[3].dendrite, synapses[3].tag = strict_samna.Dendrite.ampa, 9
    neuron.destinations, neuron.synapses, neuron.latch_so_dc = destinations, synapses, True
    chip.cores[2].neuron_monitoring_on, chip.cores[2].monitored_neuron = True, 17
    samna_board.apply(paper, samna, settle_s=0)
    assert ("reset", "PowerCycle", 0b11) in samna.calls
    applied = samna.calls[-1][1]["chips"]
    fresh = strict_samna.snapshot(strict_samna.Dynapse2Configuration(1))["chips"][0]
    assert len(applied) == 2
    for core, clean in zip(applied[1]["cores"], fresh["cores"]):
        assert core["neurons"] == clean["neurons"]
        assert (core["neuron_monitoring_on"], core["monitored_neuron"]) == (False, 0)
        assert {core["parameters"][name] for name in biases.PARAMETERS} == {(0, 0)}


def test_nothing_reaches_the_board_from_a_bad_configuration(paper, samna):
    bad = json.loads(json.dumps(paper))
    bad["chips"][0]["cores"][2]["neurons"][5]["synapses"] = [{"dendrite": "ampa", "weight": [True] * 4, "tag": 4000,
                                                             "precise_delay": False, "mismatched_delay": False,
                                                             "stp": False}]
    with pytest.raises(ValueError, match=r"synapses\[0\]\.tag: 4000 is outside 0\.\.2047"):
        samna_board.apply(bad, samna, settle_s=0)
    four_chips = configuration.export_network(topologies.interpolator(), Board(4))
    with pytest.raises(ValueError, match="configuration has 4 chips but the board has 2"):
        samna_board.apply(four_chips, samna, settle_s=0)
    assert samna.calls == []


def test_open_board_loads_the_bitfile_and_refuses_what_is_missing(samna, tmp_path, monkeypatch):
    with pytest.raises(ValueError, match=r"FPGA bitfile .*Dynapse2Stack\.bit: no such file"):
        samna_board.open_board(tmp_path / "Dynapse2Stack.bit")
    (tmp_path / "Dynapse2Stack.bit").write_bytes(b"\0")
    assert samna_board.open_board(tmp_path / "Dynapse2Stack.bit") is samna
    assert samna.calls == [("configure_opal_kelly", str(tmp_path / "Dynapse2Stack.bit")), ("reset_fpga",)]
    with pytest.raises(RuntimeError, match=r"no DYNAP-SE2 board #1: samna sees 1"):
        samna_board.open_board(tmp_path / "Dynapse2Stack.bit", index=1)


def test_run_sends_routed_stimuli_and_an_end_marker_and_reads_until_it_returns(samna):
    net = topologies.joints([topologies.interpolator()] * 2)
    config = json.loads(json.dumps(configuration.export(place(net, Board(2), pinned={4: 4, 5: 5, 6: 6}))))
    meta = config["spikearm"]
    channel = meta["populations"]["inputs"]["j1.reference"][0]
    inp = meta["inputs"][str(channel)]
    signal = meta["outputs"][str(meta["populations"]["neurons"]["j1.signal"][0])]["monitor_tag"]
    samna.spikes = [(signal, 1200)]  # the chip's j1.signal fires 1.2 ms after the first input spike
    spikes = samna_board.run(samna, config, [channel] * 3, [0, 1, 2], listen_us=500_000)
    assert spikes == [(0, "j1.reference", 0), (1, "j1.reference", 0), (2, "j1.reference", 0), (1200, "j1.signal", 0)]
    probe, stimulus = samna.calls[0][2], samna.calls[1][2]
    assert probe == [(1024, [True] * 4, -1, -1, 0)]
    start = samna.time_us + samna_board.LEAD_US
    route = inp["destinations"][0]
    assert (route["x_hop"], route["y_hop"]) == (1, 0)  # to chip 1
    assert stimulus == [(route["tag"], route["core"], 1, 0, start + t) for t in range(3)] + [
        (2047, [True] * 4, -1, -1, start + 2 + 500_000)] * 2


def test_a_board_run_becomes_a_recording_that_calibrate_reads(samna, tmp_path):
    rec = recordings.of_network(tmp_path / "run.txt", "interpolator")
    config = json.loads(json.dumps(configuration.export_network(rec.network)))
    meta = config["spikearm"]
    channel = lambda pop, i: meta["populations"]["inputs"][pop][0] + i  # noqa: E731
    tag = lambda pop, i: meta["outputs"][str(meta["populations"]["neurons"][pop][0] + i)]["monitor_tag"]  # noqa: E731
    samna.spikes = [(tag("inR", 1), 3000), (tag("signal", 0), 9000)]  # what the chip answers each case
    cases = []
    for robot in (0, 1):
        channels = ([channel("robot_coarse", robot)] * 10 + [channel("robot_fine", 1)] * 10
                    + [channel("reference", 0)] * 10)
        cases.append(samna_board.run(samna, config, channels, list(range(10)) * 3, listen_us=500_000))
    recordings.write(rec, cases)
    read = recordings.read(rec)
    assert [stimulus for stimulus, _ in read] == [{"robot_coarse": r, "robot_fine": 1, "reference": 0} for r in (0, 1)]
    assert read[0][1] == read[1][1] == [("inR", 1, 3.0), ("signal", 0, 9.0)]
