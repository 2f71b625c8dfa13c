"""samna's own JSON of a configuration (cereal, what `Dynapse2Configuration.to_json` writes and
`from_json` reads), and back.

Cereal's shapes: the object under "value0"; samna's fields in camelCase; fixed-size arrays
(cores, neurons, the 64 synapses, the 4 destinations, weight and core masks) as objects
{"value0": …, "value1": …}; the chips (a vector) as a list; parameter maps as lists of
{"key": name, "value": parameter}; the dendrite as samna's integer enum. Fields spikearm does
not program (the DVS interface, the bio-amplifiers, the sADC and core monitors, the parameters'
addresses and cookies) are written at neutral values (off, 0, empty), and a file is read only
with those values: anything else would not be applied, so it is refused. spikearm's own maps
(inputs, outputs) follow under "spikearm", after "value0".
"""

import copy
import json

from ..dynapse2 import limits
from .samna_model import (
    CHIP_LATCHES,
    CLEARED_DESTINATION,
    CLEARED_SYNAPSE,
    CORE_MONITOR_OFF,
    DENDRITE_CODES,
    PARAMETER_TYPE_CODES,
    SHARED_PARAMETER_MAPS,
    all_slots,
)

ROOT = "value0"


def camel(name: str) -> str:
    """samna's JSON key of a field: snake_case → camelCase, a leading underscore kept."""
    lead = len(name) - len(name.lstrip("_"))
    head, *rest = name[lead:].split("_")
    return name[:lead] + head + "".join(w.title() for w in rest)


MODELLED = None
"""Marks a samna field spikearm programs: its value comes from the configuration."""


def _off(names) -> dict:
    return {name: False for name in names}


def _vec2() -> dict:
    return {"x": 0, "y": 0}


PARAMETER_FIELDS = {"type": MODELLED, "coarseValue": MODELLED, "fineValue": MODELLED, "_address": 0, "_cookie": 0,
                    "_initialType": MODELLED, "_switchableType": False}
CORE_FIELDS = {"neurons": MODELLED, **{camel(n): v for n, v in CORE_MONITOR_OFF.items()}, "parameters": MODELLED,
               "sadcEnables": _off(("SoifMem", "SoifRefectory", "SoadDpi", "SocaDpi", "DeamEdpi", "DeamIdpi",
                                    "DenmEdpi", "DenmIdpi", "DegaIdpi", "DescIdpi", "SyW42", "SyW21", "SohoSogain",
                                    "SohoDegain")),
               "enableSyawStdbufAn": False, "enablePulseExtenderMonitor1": False, "enablePulseExtenderMonitor2": False,
               "_id": MODELLED, "_cookie": 0}
CHIP_FIELDS = {"cores": MODELLED, "globalParameters": [], "sharedParameters01": MODELLED,
               "sharedParameters23": MODELLED, "sadcGroupParameters01": {}, "sadcGroupParameters23": {},
               "sadcEnables": _off(("NccfExtinViGroup0Pg1", "NccfCalRefbiasVGroup1Pg1", "NccfCalRefbiasVGroup2Pg1",
                                    "NccfExtinViGroup2Pg1", "NccfExtinViGroup0Pg0", "NccfCalRefbiasVGroup1Pg0",
                                    "NccfCalRefbiasVGroup2Pg0", "NccfExtinViGroup2Pg0")),
               "dvsIf": {"dropEvents": False, "dvsMode": 0, "offEvents": False, "onEvents": False,
                         "poolingShift": _vec2(), "copyEvents": False, "copyHop": _vec2(),
                         "davisReqAckBugfixDelay_ns": 0, "origin": _vec2(), "max": _vec2(), "pixelDestinations": {},
                         "filter": []},
               "bioamps": {"commonParameters": [], "channelParameters": {}, "paramGen2Powerdown": False, "gain": 0,
                           "separateParameters": False,
                           **_off(f"monitorChannel{c}" for c in ("Thuc", "Thdc", "Qfruc", "Oruc", "Osuc", "Oauc")),
                           "route": {}},
               "enablePg0ReferenceMonitor": False, "enablePg1ReferenceMonitor": False, "paramGen0Powerdown": False,
               "paramGen1Powerdown": False}
"""samna's fields of a parameter, a core and a chip (JSON keys), in samna's order: MODELLED, or
the neutral value spikearm writes for a setting it does not model and the only one it reads."""
CODE_DENDRITES = {code: name for name, code in DENDRITE_CODES.items()}


def _array(items) -> dict:
    return {f"value{k}": v for k, v in enumerate(items)}


def _fields(fields: dict, modelled: dict) -> dict:
    """An object with samna's `fields` in order: `modelled`'s values, neutral values for the rest."""
    return {f: modelled[f] if neutral is MODELLED else copy.deepcopy(neutral) for f, neutral in fields.items()}


def _parameters(values: dict) -> list:
    return [{"key": name, "value": _fields(PARAMETER_FIELDS, {
        "type": ord(name[-1]), "coarseValue": p["coarse_value"], "fineValue": p["fine_value"],
        "_initialType": PARAMETER_TYPE_CODES[name[-1]]})} for name, p in values.items()]


def _destination(d: dict) -> dict:
    return {"core": _array(d["core"]), "xHop": d["x_hop"], "yHop": d["y_hop"], "tag": d["tag"]}


def _synapse(s: dict) -> dict:
    return {"dendrite": DENDRITE_CODES[s["dendrite"]], "stp": s["stp"], "weight": _array(s["weight"]),
            "preciseDelay": s["precise_delay"], "mismatchedDelay": s["mismatched_delay"], "tag": s["tag"]}


def _neuron(nrn: dict) -> dict:
    synapses, destinations = all_slots(nrn)
    return {"synapses": _array([_synapse(s) for s in synapses]),
            "destinations": _array([_destination(d) for d in destinations]),
            **{camel(name): name in nrn["latches"] for name in CHIP_LATCHES}}


def _core(core: dict, index: int) -> dict:
    return _fields(CORE_FIELDS, {"neurons": _array([_neuron(n) for n in core["neurons"]]),
                                 "parameters": _parameters(core["parameters"]), "_id": index})


def _chip(chip: dict) -> dict:
    return _fields(CHIP_FIELDS, {"cores": _array([_core(c, k) for k, c in enumerate(chip["cores"])]),
                                 **{camel(m): _parameters(chip[m]) for m in SHARED_PARAMETER_MAPS}})


def dumps(config: dict) -> dict:
    """samna's JSON document of a (checked) configuration, spikearm's maps after it."""
    return {ROOT: {"chips": [_chip(c) for c in config["chips"]]}, "spikearm": config["spikearm"]}


# --- reading ---------------------------------------------------------------------------------------


def _fail(where, what):
    raise ValueError(f"samna configuration {where}: {what}")


def _get(obj, where, key):
    if not isinstance(obj, dict):
        _fail(where, f"is {type(obj).__name__}, expected an object")
    if key not in obj:
        _fail(where, f"field {key!r} is missing (truncated, or not written by spikearm export --format samna)")
    return obj[key]


def _only(obj, where, keys):
    if not isinstance(obj, dict):
        _fail(where, f"is {type(obj).__name__}, expected an object with fields {', '.join(keys)}")
    unknown = sorted(set(obj) - set(keys))
    if unknown:
        _fail(where, f"unknown field {unknown[0]!r}; samna's fields here are {', '.join(keys)}")


def _same(a, b) -> bool:
    """Equal as JSON values (true is not 1)."""
    if isinstance(b, list):
        return isinstance(a, list) and len(a) == len(b) and all(map(_same, a, b))
    return type(a) is type(b) and a == b


def _show(value) -> str:
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _expect(value, where, expected, why):
    """`value` must be `expected` (an object: field by field, naming the first that differs)."""
    if isinstance(expected, dict) and expected:
        _fields_as(value, where, expected, why)
    elif not _same(value, expected):
        _fail(where, f"found {_show(value)}; spikearm accepts only {_show(expected)} here ({why})")


def _fields_as(obj, where, fields: dict, why="it does not model this setting, so it would not be applied") -> None:
    """`obj` has exactly samna's `fields`, the ones not MODELLED at their neutral value."""
    _only(obj, where, tuple(fields))
    for f, neutral in fields.items():
        value = _get(obj, where, f)
        if neutral is not MODELLED:
            _expect(value, f"{where}.{f}", neutral, why)


def _items(obj, where, n):
    """A cereal fixed-size array of exactly `n` items."""
    keys = [f"value{k}" for k in range(n)]
    if not isinstance(obj, dict) or list(obj) != keys:
        _fail(where, f"must hold exactly {n} items value0..value{n - 1}")
    return [obj[k] for k in keys]


def _read_parameters(entries, where) -> dict:
    if not isinstance(entries, list):
        _fail(where, "must be a list of {key, value} parameter entries")
    out, entry = {}, {}
    for k, e in enumerate(entries):
        _only(e, f"{where}[{k}]", ("key", "value"))
        name, value = _get(e, f"{where}[{k}]", "key"), _get(e, f"{where}[{k}]", "value")
        if not isinstance(name, str) or name[-1:] not in PARAMETER_TYPE_CODES:
            _fail(f"{where}[{k}].key", f"{name!r} is not a DYNAP-SE2 parameter name (NAME_N or NAME_P)")
        if name in entry:
            _fail(f"{where}[{k}]", f"{name} is also entry {entry[name]}; samna's map holds each parameter once")
        entry[name] = k
        w = f"{where}.{name}"
        _fields_as(value, w, PARAMETER_FIELDS)
        for f, code in (("type", ord(name[-1])), ("_initialType", PARAMETER_TYPE_CODES[name[-1]])):
            _expect(value[f], f"{w}.{f}", code, f"{name} is {name[-1]}-type")
        out[name] = {"coarse_value": value["coarseValue"], "fine_value": value["fineValue"]}
    return out


def _read_destination(d, where) -> dict:
    _only(d, where, ("core", "xHop", "yHop", "tag"))
    return {"core": _items(_get(d, where, "core"), f"{where}.core", limits.CORES_PER_CHIP),
            "x_hop": _get(d, where, "xHop"), "y_hop": _get(d, where, "yHop"), "tag": _get(d, where, "tag")}


def _read_synapse(s, where) -> dict:
    _only(s, where, ("dendrite", "stp", "weight", "preciseDelay", "mismatchedDelay", "tag"))
    code = _get(s, where, "dendrite")
    if type(code) is not int or code not in CODE_DENDRITES:  # not false, not 0.0: samna writes the enum's integer
        known = ", ".join(f"{n} {c}" for n, c in DENDRITE_CODES.items())
        _fail(f"{where}.dendrite", f"{code!r} is not a samna Dendrite ({known})")
    return {"dendrite": CODE_DENDRITES[code], "weight": _items(_get(s, where, "weight"), f"{where}.weight",
                                                               limits.WEIGHT_BITS),
            "tag": _get(s, where, "tag"), "precise_delay": _get(s, where, "preciseDelay"),
            "mismatched_delay": _get(s, where, "mismatchedDelay"), "stp": _get(s, where, "stp")}


def _used(slots, cleared, key, where, what, unused) -> list:
    """The slots in use: all before the first unused one (`key` as in `cleared`; `unused` says so
    in the file's terms). An unused slot must be cleared entirely, and every slot after it unused:
    spikearm fills slots from 0."""
    n_used = next((k for k, s in enumerate(slots) if _same(s[key], cleared[key])), len(slots))
    for k in range(n_used, len(slots)):
        if not _same(slots[k][key], cleared[key]):
            _fail(f"{where}[{k}]", f"{what} slot {k} is in use after unused slot {n_used}: spikearm fills slots from 0")
        for f, value in cleared.items():
            _expect(slots[k][f], f"{where}[{k}].{camel(f)}", value,
                    f"the slot is unused ({unused}): every field cleared")
    return slots[:n_used]


def _read_neuron(nrn, where) -> dict:
    _only(nrn, where, ("synapses", "destinations", *(camel(n) for n in CHIP_LATCHES)))
    synapses = [_read_synapse(s, f"{where}.synapses[{k}]") for k, s in
                enumerate(_items(_get(nrn, where, "synapses"), f"{where}.synapses", limits.CAM_ENTRIES_PER_NEURON))]
    destinations = [_read_destination(d, f"{where}.destinations[{k}]") for k, d in enumerate(
        _items(_get(nrn, where, "destinations"), f"{where}.destinations", limits.SRAM_DESTINATIONS_PER_NEURON))]
    latches = []
    for name in CHIP_LATCHES:
        on = _get(nrn, where, camel(name))
        if not isinstance(on, bool):
            _fail(f"{where}.{camel(name)}", f"{on!r} must be true or false")
        if on:
            latches.append(name)
    return {"latches": latches,
            "synapses": _used(synapses, CLEARED_SYNAPSE, "dendrite", f"{where}.synapses", "CAM",
                              f"dendrite {DENDRITE_CODES['none']}, none"),
            "destinations": _used(destinations, CLEARED_DESTINATION, "core", f"{where}.destinations", "SRAM",
                                  "no target core")}


def _read_chip(chip, where) -> dict:
    _fields_as(chip, where, CHIP_FIELDS)
    cores = []
    for k, core in enumerate(_items(chip["cores"], f"{where}.cores", limits.CORES_PER_CHIP)):
        w = f"{where}.cores[{k}]"
        _fields_as(core, w, CORE_FIELDS)
        _expect(core["_id"], f"{w}._id", k, "a core's _id is its index")
        neurons = _items(core["neurons"], f"{w}.neurons", limits.NEURONS_PER_CORE)
        cores.append({"parameters": _read_parameters(core["parameters"], f"{w}.parameters"),
                      "neurons": [_read_neuron(n, f"{w}.neurons[{i}]") for i, n in enumerate(neurons)]})
    return {**{m: _read_parameters(chip[camel(m)], f"{where}.{camel(m)}") for m in SHARED_PARAMETER_MAPS},
            "cores": cores}


def loads(doc: dict) -> dict:
    """The chips and spikearm maps of a samna JSON document written by `dumps` (check them before use).
    Anything spikearm would not apply as written is refused, never dropped."""
    _only(doc, "file", (ROOT, "spikearm"))
    root = _get(doc, "file", ROOT)
    _only(root, ROOT, ("chips",))
    chips = _get(root, ROOT, "chips")
    if not isinstance(chips, list):
        _fail(f"{ROOT}.chips", "must be a list of chips")
    return {"chips": [_read_chip(c, f"{ROOT}.chips[{k}]") for k, c in enumerate(chips)],
            "spikearm": _get(doc, "file", "spikearm")}
