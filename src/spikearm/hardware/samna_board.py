"""Drive a real DYNAP-SE2 board through samna: open it, apply a configuration, send stimuli, read spikes.

The call sequence is the one of the INI DYNAP-SE2 library the paper's authors run their board
with: `board.get_model()`, `model.reset`, `model.get_configuration()`, whole CAM / SRAM lists
assigned per neuron, `model.apply_configuration`, stimuli with
`board.input_interface_write_events(0, events)` closed by an end marker, output with
`board.read_events()` until the marker comes back. samna (SynSense's runtime) is imported
lazily, here only: its PyPI package is a stub, so without the real runtime every function that
needs it fails with one clear message.
"""

import time
from pathlib import Path

from .configuration import check, empty_chip
from .samna_model import (
    CHIP_LATCHES,
    CORE_MONITOR_OFF,
    END_MARKER,
    END_MARKER_COPIES,
    INPUT_INTERFACE,
    MONITOR_HOP,
    PROBE,
    SHARED_PARAMETER_MAPS,
    all_slots,
)

INSTALL_HINT = ("samna, SynSense's DYNAP-SE2 runtime, is not importable here (its PyPI package is only a stub); "
                "install the real runtime from SynSense on the machine the board is plugged into")
BOARD_NAME = "DYNAP-SE2"
"""What samna's device type name of a DYNAP-SE2 board contains."""
SETTLE_S = 1.0
"""Wait after a reset and after applying a configuration (the INI library waits 1 s)."""
LEAD_US = 100_000
"""Stimuli start this long after the FPGA's current time (µs)."""


def runtime(samna=None):
    """samna's module: `samna` when given (a virtual board's, chip.virtual), else the installed runtime."""
    if samna is not None:
        return samna
    try:
        import samna  # noqa: PLC0415
        samna.dynapse2  # the stub has no device API
    except (ImportError, AttributeError) as err:
        raise RuntimeError(f"{INSTALL_HINT} ({type(err).__name__}: {err})") from None
    return samna


def find_boards(samna=None) -> list:
    """The DYNAP-SE2 boards samna sees (device infos)."""
    return [d for d in runtime(samna).device.get_all_devices() if BOARD_NAME in d.device_type_name.upper()]


def open_board(bitfile, index: int = 0, samna=None):
    """Open board `index` of `find_boards()` and load the FPGA `bitfile` (SynSense's Dynapse2Stack.bit)."""
    if not Path(bitfile).is_file():
        raise ValueError(f"FPGA bitfile {bitfile}: no such file (SynSense ships Dynapse2Stack.bit with samna)")
    boards = find_boards(samna)
    if not 0 <= index < len(boards):
        raise RuntimeError(f"no DYNAP-SE2 board #{index}: samna sees {len(boards)} (plugged in? udev rules?)")
    board = runtime(samna).device.open_device(boards[index])
    if not board.configure_opal_kelly(str(bitfile)):
        raise RuntimeError(f"the board did not accept the FPGA bitfile {bitfile}")
    board.reset_fpga()
    return board


def _parameters(target, values: dict) -> None:
    for name, p in values.items():
        target[name].coarse_value = p["coarse_value"]
        target[name].fine_value = p["fine_value"]


def _slot_objects(dynapse2, neuron: dict) -> tuple:
    """samna objects of a neuron's 64 CAM and 4 SRAM slots (unused ones cleared)."""
    synapses, destinations = all_slots(neuron)
    syn_objects = []
    for s in synapses:
        syn = dynapse2.Dynapse2Synapse()
        syn.dendrite = getattr(dynapse2.Dendrite, s["dendrite"])
        syn.weight, syn.tag, syn.stp = list(s["weight"]), s["tag"], s["stp"]
        syn.precise_delay, syn.mismatched_delay = s["precise_delay"], s["mismatched_delay"]
        syn_objects.append(syn)
    return syn_objects, [_destination(dynapse2, d) for d in destinations]


def _destination(dynapse2, d: dict):
    dst = dynapse2.Dynapse2Destination()
    dst.core, dst.x_hop, dst.y_hop, dst.tag = list(d["core"]), d["x_hop"], d["y_hop"], d["tag"]
    return dst


def apply(config: dict, board, settle_s: float = SETTLE_S, samna=None) -> None:
    """Program an open board with `config`: every chip of the board is reset and written, the
    configuration's chips with their parameters and every neuron's latches, 64 CAM and 4 SRAM
    slots, the board's other chips cleared (`empty_chip`: no entry, no latch), no core monitoring.
    Parameters are set on the board's own objects (samna's map keeps the ones spikearm does not
    set). Everything is checked and built before the board is touched."""
    check(config)
    dynapse2 = runtime(samna).dynapse2
    n_board = board.get_number_of_chips()
    if n_board < len(config["chips"]):
        raise ValueError(f"configuration has {len(config['chips'])} chips but the board has {n_board}; "
                         f"export it for this board (spikearm export --chips N)")
    chips = config["chips"] + [empty_chip() for _ in range(n_board - len(config["chips"]))]
    slots = [[[_slot_objects(dynapse2, n) for n in core["neurons"]] for core in chip["cores"]] for chip in chips]
    model = board.get_model()
    model.reset(dynapse2.ResetType.PowerCycle, (1 << n_board) - 1)
    time.sleep(settle_s)
    cfg = model.get_configuration()
    for c, chip in enumerate(chips):
        for m in SHARED_PARAMETER_MAPS:
            _parameters(getattr(cfg.chips[c], m), chip[m])
        for k, core in enumerate(chip["cores"]):
            target = cfg.chips[c].cores[k]
            _parameters(target.parameters, core["parameters"])
            for name, value in CORE_MONITOR_OFF.items():
                setattr(target, name, value)
            for i, nrn in enumerate(core["neurons"]):
                neuron = target.neurons[i]
                for name in CHIP_LATCHES:
                    setattr(neuron, name, name in nrn["latches"])
                neuron.synapses, neuron.destinations = slots[c][k][i]
    model.apply_configuration(cfg)
    time.sleep(settle_s)


def _event(dynapse2, destination: dict, timestamp_us: int):
    ev = dynapse2.NormalGridEvent()
    ev.event = _destination(dynapse2, destination)
    ev.timestamp = int(timestamp_us)
    return ev


def input_events(config: dict, channels, times_us, samna=None) -> list:
    """NormalGridEvents of input spikes (channel k at times_us[k], µs), each to every chip and
    core its channel reaches."""
    dynapse2 = runtime(samna).dynapse2
    return [_event(dynapse2, d, t) for ch, t in zip(channels, times_us)
            for d in config["spikearm"]["inputs"][str(int(ch))]["destinations"]]


def _is(ev, control) -> bool:
    """Whether a read event is the echo of control event `control` (not a monitored spike: y_hop ≠ 0)."""
    return ev.event.y_hop != MONITOR_HOP[1] and ev.event.tag == control["tag"]


def _read_until(board, destination, timeout_s) -> list:
    """Events read from the board until one with `destination`'s tag and hops comes back."""
    events, deadline = [], time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for ev in board.read_events():
            if _is(ev, destination):
                return events
            events.append(ev)
    raise TimeoutError(f"the board sent no event with tag {destination['tag']} back within {timeout_s} s: "
                       f"is it configured (open_board) and its FPGA running?")


def send_probe(board, samna=None) -> None:
    """Ask the FPGA for its time: the probe event comes back stamped with it (`is_probe`)."""
    board.input_interface_write_events(INPUT_INTERFACE, [_event(runtime(samna).dynapse2, PROBE, 0)])


def send_marker(board, timestamp_us: int, samna=None) -> None:
    """An end marker stamped `timestamp_us`: it comes back once the FPGA has played everything before it."""
    board.input_interface_write_events(INPUT_INTERFACE, [_event(runtime(samna).dynapse2, END_MARKER, timestamp_us)])


def is_marker(ev) -> bool:
    """Whether a read event is an end marker's echo."""
    return _is(ev, END_MARKER)


def is_probe(ev) -> bool:
    """Whether a read event is a time probe's echo (its timestamp: the FPGA's time, µs)."""
    return _is(ev, PROBE)


def fpga_time_us(board, timeout_s: float = 20.0, samna=None, keep=None) -> int:
    """The FPGA's current time (µs), read by bouncing a probe event off it; the other events read
    meanwhile are appended to `keep` (a list) or dropped."""
    send_probe(board, samna)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        events = board.read_events()
        probes = [ev for ev in events if is_probe(ev)]
        if keep is not None:
            keep += [ev for ev in events if not is_probe(ev)]
        if probes:
            return int(probes[-1].timestamp)
    raise TimeoutError(f"the board did not answer the time probe within {timeout_s} s")


def run(board, config: dict, channels, times_us, listen_us: int, timeout_s: float = 60.0) -> list:
    """Send input spikes (times µs from now) to an applied board, end them with the marker
    `listen_us` after the last one, and return the stimulus and what was monitored until the
    marker came back: [(time µs from the start, population, index)] in time order."""
    dynapse2 = runtime().dynapse2
    start = fpga_time_us(board) + LEAD_US
    stamps = [start + int(t) for t in times_us]
    marker = _event(dynapse2, END_MARKER, max(stamps, default=start) + int(listen_us))
    board.input_interface_write_events(INPUT_INTERFACE, input_events(config, channels, stamps)
                                       + [marker] * END_MARKER_COPIES)
    sent = [(t, *_input_key(config, ch)) for ch, t in zip(channels, stamps)]
    got = output_spikes(config, _read_until(board, END_MARKER, timeout_s))
    return [(t - start, pop, index) for t, pop, index in sorted(sent + got, key=lambda s: s[0])]


def _input_key(config, channel) -> tuple:
    inp = config["spikearm"]["inputs"][str(int(channel))]
    return inp["population"], inp["index"]


def monitored(config: dict, events) -> tuple:
    """Monitored events (y_hop 0) → (times µs, the configuration's neuron ids), in time order;
    other events are skipped."""
    by_tag = {o["monitor_tag"]: int(key) for key, o in config["spikearm"]["outputs"].items()
              if o["monitor_tag"] is not None}
    spikes = []
    for ev in events:
        d = ev.event  # a copy in samna: read once
        if d.y_hop == MONITOR_HOP[1] and d.tag in by_tag:
            spikes.append((int(ev.timestamp), by_tag[d.tag]))
    spikes.sort()
    return [t for t, _ in spikes], [i for _, i in spikes]


def close_board(board, samna=None) -> None:
    """Give an opened board back to samna."""
    runtime(samna).device.close_device(board)


def output_spikes(config: dict, events) -> list:
    """Monitored events (y_hop 0) → [(time µs, population, index)] in time order by the
    configuration's output map; other events are skipped."""
    outputs = config["spikearm"]["outputs"]
    return [(t, outputs[str(i)]["population"], outputs[str(i)]["index"]) for t, i in zip(*monitored(config, events))]
