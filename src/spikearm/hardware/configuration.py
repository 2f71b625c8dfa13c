"""Samna-shaped DYNAP-SE2 board configuration (JSON), and the chip table read back from one.

Mirrors samna's `Dynapse2Configuration`: chips[] → cores[] → parameters{NAME: {coarse_value,
fine_value}} and neurons[] → synapses[] {dendrite, weight[4], tag, precise_delay,
mismatched_delay, stp} and destinations[] {core[4], x_hop, y_hop, tag}; a top-level "spikearm"
section holds the input-channel → tag map and the output id → population/neuron map.
Schema: docs/configuration.md.
"""

from types import MappingProxyType

import numpy as np

from ..dynapse2 import limits
from ..dynapse2.build import COLUMNS, ChipTable
from ..network.spec import ParameterSet
from .placement import CHIP_GRID, Board, Placement, place

FORMAT = "spikearm.dynapse2-configuration"
VERSION = 1
MONITOR_HOP = (-7, 0)
"""Monitoring destination: events leave the chip grid towards the board's host interface."""
DENDRITE_NAMES = tuple(d.lower() for d in limits.DENDRITES)
"""samna's Dendrite enum names, in the engine's dendrite order."""


def _mask_bits(mask, width):
    return [bool((mask >> b) & 1) for b in range(width)]


def _bits_mask(bits):
    return sum(1 << b for b, on in enumerate(bits) if on)


def export(placement: Placement) -> dict:
    """The full configuration of a placed network (JSON-ready)."""
    t, board = placement.table, placement.board
    n = t.n_neurons
    chips = [{"cores": [{"parameters": {}, "neurons": [{"synapses": [], "destinations": []}
                                                      for _ in range(limits.NEURONS_PER_CORE)]}
                        for _ in range(limits.CORES_PER_CHIP)]} for _ in range(board.chips)]
    for logical, physical in placement.physical_core.items():
        params = {name: {"coarse_value": p.coarse, "fine_value": p.fine}
                  for name, p in sorted(placement.network.core_parameters[logical].values.items())}
        for core in physical:
            chips[core // limits.CORES_PER_CHIP]["cores"][core % limits.CORES_PER_CHIP]["parameters"] = params
    def neuron(i):
        c = placement.core_of[i]
        return chips[c // limits.CORES_PER_CHIP]["cores"][c % limits.CORES_PER_CHIP]["neurons"][placement.slot_of[i]]
    for e in range(len(t.post)):  # CAM in table order = CAM order per neuron; a row is `repeat` entries
        entry = {"dendrite": DENDRITE_NAMES[t.dendrite[e]], "weight": _mask_bits(int(t.weight_mask[e]), limits.WEIGHT_BITS),
                 "tag": int(placement.entry_tag[e]), "precise_delay": bool(t.precise_delay[e]),
                 "mismatched_delay": bool(t.mismatched_delay[e]), "stp": False}
        neuron(t.post[e])["synapses"].extend(dict(entry) for _ in range(int(t.repeat[e])))
    outputs, names = {}, np.empty(n, object)
    for name, sl in t.neuron_slices.items():
        names[sl] = name
    for i in range(n):
        chip = int(placement.core_of[i] // limits.CORES_PER_CHIP)
        for target_chip, mask, tag in placement.destinations[i]:
            x, y = placement.hops(chip, target_chip)
            neuron(i)["destinations"].append({"core": _mask_bits(mask, limits.CORES_PER_CHIP), "x_hop": x,
                                              "y_hop": y, "tag": tag})
        if board.monitor:
            neuron(i)["destinations"].append({"core": [True] * limits.CORES_PER_CHIP, "x_hop": MONITOR_HOP[0],
                                              "y_hop": MONITOR_HOP[1], "tag": i % limits.N_TAGS})
        core = int(placement.core_of[i])
        outputs[str(i)] = {"population": names[i], "index": i - t.neuron_slices[names[i]].start, "chip": chip,
                           "core": core % limits.CORES_PER_CHIP, "neuron": int(placement.slot_of[i]),
                           "monitor_tag": i % limits.N_TAGS if board.monitor else None}
    inputs = {}
    for name, sl in t.input_slices.items():
        for k in range(sl.stop - sl.start):
            ch = sl.start + k
            inputs[str(ch)] = {"population": name, "index": k, "destinations": [
                {"chip": chip, "core": _mask_bits(mask, limits.CORES_PER_CHIP), "x_hop": 0, "y_hop": 0, "tag": tag}
                for chip, mask, tag in placement.destinations[n + ch]]}
    return {"format": FORMAT, "version": VERSION, "chips": chips,
            "spikearm": {"board": {"chips": board.chips, "monitor": board.monitor},
                         "populations": {"neurons": {k: [v.start, v.stop] for k, v in t.neuron_slices.items()},
                                         "inputs": {k: [v.start, v.stop] for k, v in t.input_slices.items()}},
                         "inputs": inputs, "outputs": outputs}}


def export_network(network, board: Board = Board(), pinned=None) -> dict:
    """Place and export in one call."""
    return export(place(network, board, pinned))


def _fail(where, what):
    raise ValueError(f"configuration {where}: {what}")


def check(config: dict) -> None:
    """Every hardware limit of an exported configuration, with a clear error for the first broken one."""
    if config.get("format") != FORMAT or config.get("version") != VERSION:
        _fail("header", f"format {config.get('format')!r} version {config.get('version')!r}; expected "
                        f"{FORMAT!r} version {VERSION} (export it with spikearm export)")
    chips = config["chips"]
    if not 1 <= len(chips) <= limits.MAX_CHIPS:
        _fail("chips", f"{len(chips)} chips; a board has 1..{limits.MAX_CHIPS}")
    for c, chip in enumerate(chips):
        if len(chip["cores"]) != limits.CORES_PER_CHIP:
            _fail(f"chip {c}", f"{len(chip['cores'])} cores; a chip has {limits.CORES_PER_CHIP}")
        for k, core in enumerate(chip["cores"]):
            where = f"chip {c} core {k}"
            for name, p in core["parameters"].items():
                if not limits.COARSE_MIN <= p["coarse_value"] <= limits.COARSE_MAX:
                    _fail(where, f"{name} coarse {p['coarse_value']} outside {limits.COARSE_MIN}..{limits.COARSE_MAX}")
                if not limits.FINE_MIN <= p["fine_value"] <= limits.FINE_MAX:
                    _fail(where, f"{name} fine {p['fine_value']} outside {limits.FINE_MIN}..{limits.FINE_MAX}")
            if len(core["neurons"]) != limits.NEURONS_PER_CORE:
                _fail(where, f"{len(core['neurons'])} neurons; a core has {limits.NEURONS_PER_CORE}")
            for i, nrn in enumerate(core["neurons"]):
                w = f"{where} neuron {i}"
                if len(nrn["synapses"]) > limits.CAM_ENTRIES_PER_NEURON:
                    _fail(w, f"{len(nrn['synapses'])} CAM entries > {limits.CAM_ENTRIES_PER_NEURON}")
                if len(nrn["destinations"]) > limits.SRAM_DESTINATIONS_PER_NEURON:
                    _fail(w, f"{len(nrn['destinations'])} destinations > {limits.SRAM_DESTINATIONS_PER_NEURON}")
                for s in nrn["synapses"]:
                    if not 0 <= s["tag"] < limits.N_TAGS or s["dendrite"] not in DENDRITE_NAMES or len(s["weight"]) != 4:
                        _fail(w, f"bad CAM entry {s} (tag 0..{limits.N_TAGS - 1}, dendrite one of {DENDRITE_NAMES})")
                for d in nrn["destinations"]:
                    if not (0 <= d["tag"] < limits.N_TAGS and limits.HOP_MIN <= d["x_hop"] <= limits.HOP_MAX
                            and limits.HOP_MIN <= d["y_hop"] <= limits.HOP_MAX and len(d["core"]) == 4):
                        _fail(w, f"bad destination {d} (tag 0..{limits.N_TAGS - 1}, hops {limits.HOP_MIN}..{limits.HOP_MAX})")


def table(config: dict) -> ChipTable:
    """The chip table a configuration programs (biases, CAM, SRAM), for building the simulator from it.

    Neuron ids follow the output map; each CAM entry's source is found by routing: the neuron or
    input channel whose destination reaches that core with that tag."""
    check(config)
    meta = config["spikearm"]
    n = len(meta["outputs"])
    loc = np.zeros((n, 3), np.int64)
    for key, o in meta["outputs"].items():
        loc[int(key)] = (o["chip"], o["core"], o["neuron"])
    source_at = {}  # (chip, core, tag) → source id
    for i in range(n):
        chip, core, slot = loc[i]
        for d in config["chips"][chip]["cores"][core]["neurons"][slot]["destinations"]:
            if (d["x_hop"], d["y_hop"]) == MONITOR_HOP:
                continue
            x, y = CHIP_GRID[int(chip)]
            target = next(c for c, xy in CHIP_GRID.items() if xy == (x + d["x_hop"], y + d["y_hop"]))
            for k in range(limits.CORES_PER_CHIP):
                if d["core"][k]:
                    source_at[(target, k, d["tag"])] = i
    for key, inp in meta["inputs"].items():
        for d in inp["destinations"]:
            for k in range(limits.CORES_PER_CHIP):
                if d["core"][k]:
                    source_at[(d["chip"], k, d["tag"])] = n + int(key)
    cols = {k: [] for k in COLUMNS}
    core_params = {}
    for i in range(n):
        chip, core, slot = (int(v) for v in loc[i])
        c = config["chips"][chip]["cores"][core]
        gcore = chip * limits.CORES_PER_CHIP + core
        if gcore not in core_params:
            core_params[gcore] = ParameterSet({k: (v["coarse_value"], v["fine_value"]) for k, v in c["parameters"].items()})
        previous = None
        for s in c["neurons"][slot]["synapses"]:
            if (chip, core, s["tag"]) not in source_at:
                _fail(f"chip {chip} core {core} neuron {slot}", f"CAM tag {s['tag']} is sent by no neuron or input")
            row = (source_at[(chip, core, s["tag"])], DENDRITE_NAMES.index(s["dendrite"]), _bits_mask(s["weight"]),
                   bool(s["precise_delay"]), bool(s["mismatched_delay"]))
            if row == previous:  # identical consecutive entries: one row, repeated
                cols["repeat"][-1] += 1
                continue
            previous = row
            for key, value in zip(("pre", "dendrite", "weight_mask", "precise_delay", "mismatched_delay"), row):
                cols[key].append(value)
            cols["post"].append(i)
            cols["repeat"].append(1)
    slices = lambda d: MappingProxyType({k: slice(*v) for k, v in d.items()})  # noqa: E731
    return ChipTable(slices(meta["populations"]["neurons"]), slices(meta["populations"]["inputs"]),
                     loc[:, 0] * limits.CORES_PER_CHIP + loc[:, 1], MappingProxyType(core_params),
                     **{k: np.array(v, dtype=COLUMNS[k]) for k, v in cols.items()})
