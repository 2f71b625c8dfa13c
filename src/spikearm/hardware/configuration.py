"""A DYNAP-SE2 board configuration (samna's `Dynapse2Configuration` object model), its file
formats, its checks, and the chip table read back from one.

The configuration is a JSON-ready dict: chips[] → shared parameter maps and cores[] →
parameters{NAME: {coarse_value, fine_value}} (every parameter spikearm knows; (0, 0), the bias
generator's floor, for the unset ones) and 256 neurons[] → latches (the ones switched on),
synapses[] (CAM slots 0, 1, … in use; the rest of the 64 are cleared) and destinations[] (SRAM
slots in use; the rest of the 4 are cleared); a "spikearm" section holds the board, the
population ranges, the input-channel routes and the output map. Files: `write(path, config,
"spikearm")` (this dict) or `write(path, config, "samna")` (samna's own JSON); `read` takes
either. Schema: docs/configuration.md.
"""

import json
from pathlib import Path
from types import MappingProxyType

import numpy as np

from ..dynapse2 import biases, limits
from ..dynapse2.build import Layout
from ..dynapse2.table import MODELLED_LATCHES, ChipTable, cam_columns
from ..io import atomic_path
from ..network.spec import ParameterSet
from . import samna_json
from .placement import (
    HOST_CHIP,
    RESERVED_CORE,
    RESERVED_NEURON,
    RESERVED_TAG,
    Board,
    Placement,
    hops,
    place,
)
from .samna_model import (
    CHIP_LATCHES,
    CLEARED_SYNAPSE,
    MONITOR_HOP,
    SHARED_PARAMETER_MAPS,
    SHARED_PARAMETERS,
)

FORMAT = "spikearm.dynapse2-configuration"
VERSION = 2
FORMATS = ("spikearm", "samna")
"""File formats `write` and `read` know: spikearm's readable file, samna's cereal JSON."""
DENDRITE_NAMES = tuple(d.lower() for d in limits.DENDRITES)
"""samna's Dendrite enum names, in the engine's dendrite order."""


def _bits(mask, width):
    return [bool((mask >> b) & 1) for b in range(width)]


def _mask(bits):
    return sum(1 << b for b, on in enumerate(bits) if on)


def _pairs(values: dict) -> dict:
    """{name: (coarse, fine)} → samna-shaped {name: {coarse_value, fine_value}}, sorted by name."""
    return {name: {"coarse_value": int(c), "fine_value": int(f)} for name, (c, f) in sorted(values.items())}


def core_parameters(parameters: ParameterSet) -> dict:
    """Every core parameter spikearm knows, as the chip gets it: the set's pairs, (0, 0) (its
    generator's floor) for the rest."""
    return _pairs({name: (parameters.values[name].coarse, parameters.values[name].fine)
                   if name in parameters.values else (0, 0) for name in biases.PARAMETERS})


def empty_chip() -> dict:
    """A chip with nothing on it: every neuron's slots empty and latches off, core parameters at (0, 0)."""
    return {**{m: _pairs(SHARED_PARAMETERS) for m in SHARED_PARAMETER_MAPS},
            "cores": [{"parameters": core_parameters(ParameterSet()),
                       "neurons": [{"latches": [], "synapses": [], "destinations": []}
                                   for _ in range(limits.NEURONS_PER_CORE)]}
                      for _ in range(limits.CORES_PER_CHIP)]}


def export(placement: Placement) -> dict:
    """The full configuration of a placed network (JSON-ready)."""
    t, board = placement.table, placement.board
    n = t.n_neurons
    chips = [empty_chip() for _ in range(board.chips)]
    for logical, physical in placement.physical_core.items():
        params = core_parameters(placement.network.core_parameters[logical])
        for core in physical:
            chips[core // limits.CORES_PER_CHIP]["cores"][core % limits.CORES_PER_CHIP]["parameters"] = params

    def neuron(i):
        c = int(placement.core_of[i])
        chip_core = chips[c // limits.CORES_PER_CHIP]["cores"][c % limits.CORES_PER_CHIP]
        return chip_core["neurons"][int(placement.slot_of[i])]

    for i in range(n):
        neuron(i)["latches"] = [name for name, on in zip(MODELLED_LATCHES, t.latches[i]) if on]
    for e in range(len(t.post)):  # CAM in table order = CAM order per neuron; a row is `repeat` entries
        entry = {"dendrite": DENDRITE_NAMES[t.dendrite[e]], "weight": _bits(int(t.weight_mask[e]), limits.WEIGHT_BITS),
                 "tag": int(placement.entry_tag[e]), "precise_delay": bool(t.precise_delay[e]),
                 "mismatched_delay": bool(t.mismatched_delay[e]), "stp": False}
        neuron(t.post[e])["synapses"].extend(dict(entry) for _ in range(int(t.repeat[e])))
    monitor = placement.monitor_tag
    outputs, names = {}, np.empty(n, object)
    for name, sl in t.neuron_slices.items():
        names[sl] = name
    for i in range(n):
        chip = int(placement.core_of[i] // limits.CORES_PER_CHIP)
        for target_chip, mask, tag in placement.destinations[i]:
            x, y = hops(chip, target_chip)
            neuron(i)["destinations"].append({"core": _bits(mask, limits.CORES_PER_CHIP), "x_hop": x, "y_hop": y,
                                              "tag": tag})
        if monitor is not None:
            neuron(i)["destinations"].append(_monitor_destination(int(monitor[i])))
        outputs[str(i)] = {"population": names[i], "index": i - t.neuron_slices[names[i]].start, "chip": chip,
                           "core": int(placement.core_of[i] % limits.CORES_PER_CHIP),
                           "neuron": int(placement.slot_of[i]),
                           "monitor_tag": None if monitor is None else int(monitor[i])}
    inputs = {}
    for name, sl in t.input_slices.items():
        for k in range(sl.stop - sl.start):
            ch = sl.start + k
            routes = []
            for chip, mask, tag in placement.destinations[n + ch]:
                x, y = hops(HOST_CHIP, chip)
                routes.append({"core": _bits(mask, limits.CORES_PER_CHIP), "x_hop": x, "y_hop": y, "tag": tag})
            inputs[str(ch)] = {"population": name, "index": k, "destinations": routes}
    return {"format": FORMAT, "version": VERSION, "chips": chips,
            "spikearm": {"board": {"chips": board.chips, "monitor": board.monitor},
                         "populations": {"neurons": {k: [v.start, v.stop] for k, v in t.neuron_slices.items()},
                                         "inputs": {k: [v.start, v.stop] for k, v in t.input_slices.items()}},
                         "inputs": inputs, "outputs": outputs}}


def _monitor_destination(tag: int) -> dict:
    return {"core": [True] * limits.CORES_PER_CHIP, "x_hop": MONITOR_HOP[0], "y_hop": MONITOR_HOP[1], "tag": tag}


def export_network(network, board: Board = Board(), pinned=None) -> dict:
    """Place and export in one call."""
    return export(place(network, board, pinned))


# --- checks: every field, every limit, before anything reaches a chip ---------------------------


def _fail(where, what):
    raise ValueError(f"configuration {where}: {what}")


def _object(value, where, fields):
    """`value` must be a dict with exactly `fields`."""
    if not isinstance(value, dict):
        _fail(where, f"is {type(value).__name__}, expected an object with fields {', '.join(fields)}")
    missing = [f for f in fields if f not in value]
    if missing:
        _fail(where, f"field {missing[0]!r} is missing (truncated or not a spikearm configuration: export it again)")
    unknown = sorted(set(value) - set(fields))
    if unknown:
        _fail(where, f"unknown field {unknown[0]!r}; the fields are {', '.join(fields)}")


def _int(value, where, lo, hi):
    if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
        _fail(where, f"{value!r} is outside {lo}..{hi}")


def _bool(value, where):
    if not isinstance(value, bool):
        _fail(where, f"{value!r} must be true or false")


def _bools(value, where, n):
    if not isinstance(value, list) or len(value) != n:
        _fail(where, f"{value!r} must be a list of {n} booleans")
    for k, b in enumerate(value):
        _bool(b, f"{where}[{k}]")


def _list(value, where, lo, hi, what):
    if not isinstance(value, list):
        _fail(where, f"is {type(value).__name__}, expected a list of {what}")
    if not lo <= len(value) <= hi:
        _fail(where, f"{len(value)} {what}; {'exactly ' + str(lo) if lo == hi else f'{lo}..{hi}'} allowed")


def _parameter_map(value, where, known):
    if not isinstance(value, dict):
        _fail(where, f"is {type(value).__name__}, expected {{NAME: {{coarse_value, fine_value}}}}")
    for name, p in value.items():
        if name not in known:
            _fail(where, f"unknown parameter {name!r}; known: {', '.join(sorted(known))}")
        _object(p, f"{where}.{name}", ("coarse_value", "fine_value"))
        _int(p["coarse_value"], f"{where}.{name}.coarse_value", limits.COARSE_MIN, limits.COARSE_MAX)
        _int(p["fine_value"], f"{where}.{name}.fine_value", limits.FINE_MIN, limits.FINE_MAX)


def _tag(value, where):
    _int(value, where, 0, limits.N_TAGS - 1)
    if value == RESERVED_TAG:
        _fail(where, f"{RESERVED_TAG} is reserved (kept unused, as the authors' scripts keep it): "
                     f"use a tag in {RESERVED_TAG + 1}..{limits.N_TAGS - 1} (spikearm export never uses it)")


def _destination(d, where):
    _object(d, where, ("core", "x_hop", "y_hop", "tag"))
    _bools(d["core"], f"{where}.core", limits.CORES_PER_CHIP)
    if not any(d["core"]):
        _fail(f"{where}.core", "names no target core: an unused destination is left out of the list")
    for hop in ("x_hop", "y_hop"):
        _int(d[hop], f"{where}.{hop}", limits.HOP_MIN, limits.HOP_MAX)
    _tag(d["tag"], f"{where}.tag")


def _synapse(s, where):
    _object(s, where, tuple(CLEARED_SYNAPSE))
    if s["dendrite"] not in DENDRITE_NAMES:
        _fail(f"{where}.dendrite", f"{s['dendrite']!r} is not one of {', '.join(DENDRITE_NAMES)} "
                                    f"(an unused slot is left out of the list)")
    _bools(s["weight"], f"{where}.weight", limits.WEIGHT_BITS)
    _tag(s["tag"], f"{where}.tag")
    for flag in ("precise_delay", "mismatched_delay", "stp"):
        _bool(s[flag], f"{where}.{flag}")
    if s["stp"]:
        _fail(f"{where}.stp", "true: spikearm does not model short-term plasticity, so the chip would "
                              "not do what the model shows; set it false")


def _neuron(nrn, where):
    _object(nrn, where, ("latches", "synapses", "destinations"))
    if not isinstance(nrn["latches"], list) or any(name not in CHIP_LATCHES for name in nrn["latches"]):
        _fail(f"{where}.latches", f"{nrn['latches']!r} must list latches switched on, from {', '.join(CHIP_LATCHES)}")
    _list(nrn["synapses"], f"{where}.synapses", 0, limits.CAM_ENTRIES_PER_NEURON, "CAM entries")
    for k, s in enumerate(nrn["synapses"]):
        _synapse(s, f"{where}.synapses[{k}]")
    _list(nrn["destinations"], f"{where}.destinations", 0, limits.SRAM_DESTINATIONS_PER_NEURON, "SRAM destinations")
    for k, d in enumerate(nrn["destinations"]):
        _destination(d, f"{where}.destinations[{k}]")


def _chips(chips):
    _list(chips, "chips", 1, limits.MAX_CHIPS, "chips")
    for c, chip in enumerate(chips):
        _object(chip, f"chips[{c}]", (*SHARED_PARAMETER_MAPS, "cores"))
        for m in SHARED_PARAMETER_MAPS:
            _parameter_map(chip[m], f"chips[{c}].{m}", SHARED_PARAMETERS)
        _list(chip["cores"], f"chips[{c}].cores", limits.CORES_PER_CHIP, limits.CORES_PER_CHIP, "cores")
        for k, core in enumerate(chip["cores"]):
            where = f"chips[{c}].cores[{k}]"
            _object(core, where, ("parameters", "neurons"))
            _parameter_map(core["parameters"], f"{where}.parameters", biases.PARAMETERS)
            _list(core["neurons"], f"{where}.neurons", limits.NEURONS_PER_CORE, limits.NEURONS_PER_CORE, "neurons")
            for i, nrn in enumerate(core["neurons"]):
                _neuron(nrn, f"{where}.neurons[{i}]")
        _reserved(chip["cores"][RESERVED_CORE]["neurons"][RESERVED_NEURON],
                  f"chips[{c}].cores[{RESERVED_CORE}].neurons[{RESERVED_NEURON}]")


def _reserved(nrn, where):
    """The reserved neuron: nothing on it."""
    for field in ("latches", "synapses", "destinations"):
        if nrn[field]:
            _fail(f"{where}.{field}", f"{nrn[field]!r} but neuron {RESERVED_NEURON} of core {RESERVED_CORE} is "
                                      f"reserved (kept unused, as the authors' scripts keep it): leave it [] and "
                                      f"use another neuron (spikearm export never uses it)")


def _ranges(value, where, total):
    if not isinstance(value, dict):
        _fail(where, "must map population names to [start, stop]")
    for name, r in value.items():
        if not (isinstance(r, list) and len(r) == 2 and all(isinstance(v, int) and not isinstance(v, bool) for v in r)
                and 0 <= r[0] < r[1] <= total):
            _fail(f"{where}.{name}", f"{r!r} must be [start, stop] with 0 ≤ start < stop ≤ {total}")


def _spikearm(meta, n_chips):
    _object(meta, "spikearm", ("board", "populations", "inputs", "outputs"))
    _object(meta["board"], "spikearm.board", ("chips", "monitor"))
    if meta["board"]["chips"] != n_chips:
        _fail("spikearm.board.chips", f"{meta['board']['chips']!r} but the file holds {n_chips} chip(s)")
    _bool(meta["board"]["monitor"], "spikearm.board.monitor")
    _object(meta["populations"], "spikearm.populations", ("neurons", "inputs"))
    for kind in ("outputs", "inputs"):
        if not isinstance(meta[kind], dict) or list(meta[kind]) != [str(i) for i in range(len(meta[kind]))]:
            _fail(f"spikearm.{kind}", "must be keyed by consecutive ids \"0\", \"1\", …")
    _ranges(meta["populations"]["neurons"], "spikearm.populations.neurons", len(meta["outputs"]))
    _ranges(meta["populations"]["inputs"], "spikearm.populations.inputs", len(meta["inputs"]))
    tags, places = {}, {}
    for key, o in meta["outputs"].items():
        _output(o, f"spikearm.outputs.{key}", n_chips, meta["board"]["monitor"], tags, places)
    for key, o in meta["inputs"].items():
        _input(o, f"spikearm.inputs.{key}", n_chips)


def _output(o, where, n_chips, monitor, tags, places):
    """One output: on the board, not on the reserved neuron nor on another output's, its monitor tag unique."""
    _object(o, where, ("population", "index", "chip", "core", "neuron", "monitor_tag"))
    if monitor:
        _int(o["monitor_tag"], f"{where}.monitor_tag", RESERVED_TAG + 1, limits.N_TAGS - 1)
        if tags.setdefault(o["monitor_tag"], where) != where:
            _fail(f"{where}.monitor_tag", f"{o['monitor_tag']} is also the monitor tag of {tags[o['monitor_tag']]}; "
                                          f"each must be unique")
    elif o["monitor_tag"] is not None:
        _fail(f"{where}.monitor_tag", f"{o['monitor_tag']!r} but spikearm.board.monitor is false (must be null)")
    _int(o["chip"], f"{where}.chip", 0, n_chips - 1)
    _int(o["core"], f"{where}.core", 0, limits.CORES_PER_CHIP - 1)
    _int(o["neuron"], f"{where}.neuron", 0, limits.NEURONS_PER_CORE - 1)
    if (o["core"], o["neuron"]) == (RESERVED_CORE, RESERVED_NEURON):
        _fail(where, f"neuron {RESERVED_NEURON} of core {RESERVED_CORE} is reserved (kept unused)")
    at = (o["chip"], o["core"], o["neuron"])
    if places.setdefault(at, where) != where:
        _fail(where, f"chip {at[0]} core {at[1]} neuron {at[2]} is also {places[at]}")


def _input(o, where, n_chips):
    """One input channel: its routes, one per target chip, staying on the chip line."""
    _object(o, where, ("population", "index", "destinations"))
    _list(o["destinations"], f"{where}.destinations", 0, n_chips, "routes (one per target chip)")
    for k, d in enumerate(o["destinations"]):
        _destination(d, f"{where}.destinations[{k}]")
        if not (0 <= d["x_hop"] + HOST_CHIP < n_chips and d["y_hop"] == 0):
            _fail(f"{where}.destinations[{k}]", f"hops ({d['x_hop']}, {d['y_hop']}) lead off the "
                                                f"{n_chips}-chip line (x_hop 0..{n_chips - 1}, y_hop 0)")


def check(config: dict) -> None:
    """Every field and every hardware limit of a configuration; the first broken one raises a
    ValueError naming the field, its value and the limit."""
    if not isinstance(config, dict):
        _fail("file", "is not a JSON object")
    _object(config, "file", ("format", "version", "chips", "spikearm"))
    if config["format"] != FORMAT or config["version"] != VERSION:
        _fail("header", f"format {config['format']!r} version {config['version']!r}; expected "
                        f"{FORMAT!r} version {VERSION} (export it again with spikearm export)")
    _chips(config["chips"])
    _spikearm(config["spikearm"], len(config["chips"]))


# --- files ---------------------------------------------------------------------------------------


def write(path, config: dict, format: str = "spikearm") -> None:
    """Check `config` and write it whole (or not at all) as `format`: "spikearm" or "samna"."""
    if format not in FORMATS:
        raise ValueError(f"configuration format {format!r} is unknown; use one of {', '.join(FORMATS)}")
    check(config)
    doc = config if format == "spikearm" else samna_json.dumps(config)
    with atomic_path(path) as tmp:  # samna's file is large (68 slots × 1024 neurons per chip): compact
        tmp.write_text((json.dumps(doc, indent=1) if format == "spikearm" else json.dumps(doc, separators=(",", ":")))
                       + "\n")


def read(path) -> dict:
    """A configuration file of either format, checked."""
    try:
        doc = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ValueError(f"configuration {path}: no such file") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"configuration {path}: not valid JSON at line {err.lineno} column {err.colno} "
                         f"({err.msg}; a truncated file?): export it again") from None
    samna = isinstance(doc, dict) and samna_json.ROOT in doc
    config = {"format": FORMAT, "version": VERSION, **samna_json.loads(doc)} if samna else doc
    check(config)
    return config


# --- the chip table a configuration programs -----------------------------------------------------


def _sources(meta: dict, chips: list, loc: np.ndarray) -> dict:
    """(chip, core, tag) → the source id (neuron `i` at `loc[i]` = (chip, core, slot), or input
    channel n + k) whose SRAM destination reaches that core with that tag; monitoring ones skipped."""
    n, source_at = len(loc), {}

    def route(source, from_chip, d, where):
        if (d["x_hop"], d["y_hop"]) == MONITOR_HOP:
            return
        target = from_chip + d["x_hop"]
        if d["y_hop"] != 0 or not 0 <= target < len(chips):
            _fail(where, f"hops ({d['x_hop']}, {d['y_hop']}) lead off the {len(chips)}-chip line")
        for k in range(limits.CORES_PER_CHIP):
            if d["core"][k]:
                if source_at.setdefault((target, k, d["tag"]), source) != source:
                    _fail(where, f"tag {d['tag']} on chip {target} core {k} is sent by two sources")

    for i in range(n):
        chip, core, slot = (int(v) for v in loc[i])
        for k, d in enumerate(chips[chip]["cores"][core]["neurons"][slot]["destinations"]):
            route(i, chip, d, f"chips[{chip}].cores[{core}].neurons[{slot}].destinations[{k}]")
    for key, inp in meta["inputs"].items():
        for k, d in enumerate(inp["destinations"]):
            route(n + int(key), HOST_CHIP, d, f"spikearm.inputs.{key}.destinations[{k}]")
    return source_at


def layout(config: dict) -> Layout:
    """The neuron ids and input channels of each population of a configuration (its maps' keys)."""
    meta = config["spikearm"]
    slices = lambda d: MappingProxyType({k: slice(*v) for k, v in d.items()})  # noqa: E731
    return Layout(len(meta["outputs"]), len(meta["inputs"]), slices(meta["populations"]["neurons"]),
                  slices(meta["populations"]["inputs"]))


def table(config: dict) -> ChipTable:
    """The chip table a configuration programs (biases, CAM, SRAM), for building the simulator from it.

    Neuron ids follow the output map; each CAM entry's source is found by routing: the neuron or
    input channel whose destination reaches that core with that tag."""
    check(config)
    meta, chips = config["spikearm"], config["chips"]
    n = len(meta["outputs"])
    loc = np.zeros((n, 3), np.int64)
    for key, o in meta["outputs"].items():
        loc[int(key)] = (o["chip"], o["core"], o["neuron"])
    source_at = _sources(meta, chips, loc)
    core_params = {}
    latch = np.zeros((n, len(MODELLED_LATCHES)), bool)
    entries = []
    for i in range(n):
        chip, core, slot = (int(v) for v in loc[i])
        c = chips[chip]["cores"][core]
        latch[i] = [name in c["neurons"][slot]["latches"] for name in MODELLED_LATCHES]
        gcore = chip * limits.CORES_PER_CHIP + core
        if gcore not in core_params:
            core_params[gcore] = ParameterSet({k: (v["coarse_value"], v["fine_value"])
                                               for k, v in c["parameters"].items()})
        for k, s in enumerate(c["neurons"][slot]["synapses"]):
            if (chip, core, s["tag"]) not in source_at:
                _fail(f"chips[{chip}].cores[{core}].neurons[{slot}].synapses[{k}].tag",
                      f"{s['tag']} is sent by no neuron or input")
            entries.append((i, source_at[(chip, core, s["tag"])], DENDRITE_NAMES.index(s["dendrite"]),
                            _mask(s["weight"]), bool(s["precise_delay"]), bool(s["mismatched_delay"])))
    names = layout(config)
    return ChipTable(names.neuron_slices, names.input_slices, loc[:, 0] * limits.CORES_PER_CHIP + loc[:, 1],
                     MappingProxyType(core_params), latches=latch, **cam_columns(entries))
