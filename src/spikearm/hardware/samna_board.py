"""Apply an exported configuration to a real DYNAP-SE2 board through samna, and stream events.

samna (SynSense's runtime) is imported lazily, here only: its PyPI package is a stub, so on a
machine without the real runtime every function fails with one clear message.
"""

from .configuration import DENDRITE_NAMES, check

INSTALL_HINT = ("samna, SynSense's DYNAP-SE2 runtime, is not importable here (its PyPI package is only a stub); "
                "install the real runtime from SynSense on the machine the board is plugged into")


def _samna():
    try:
        import samna  # noqa: PLC0415
        samna.dynapse2  # the stub has no device API
    except (ImportError, AttributeError) as err:
        raise RuntimeError(f"{INSTALL_HINT} ({type(err).__name__}: {err})") from None
    return samna


def apply(config: dict, device_index: int = 0):
    """Program the board: biases, CAM and SRAM of every neuron. Returns the opened samna device."""
    check(config)
    samna = _samna()
    devices = samna.device.get_unopened_devices()
    if device_index >= len(devices):
        raise RuntimeError(f"no DYNAP-SE2 board #{device_index}: samna sees {len(devices)} unopened device(s)")
    board = samna.device.open_device(devices[device_index])
    model = board.get_model()
    cfg = model.get_configuration()
    dendrite = {name: getattr(samna.dynapse2.Dendrite, name) for name in DENDRITE_NAMES}
    for c, chip in enumerate(config["chips"]):
        for k, core in enumerate(chip["cores"]):
            target = cfg.chips[c].cores[k]
            for name, p in core["parameters"].items():
                target.parameters[name].coarse_value = p["coarse_value"]
                target.parameters[name].fine_value = p["fine_value"]
            for i, nrn in enumerate(core["neurons"]):
                for slot, s in enumerate(nrn["synapses"]):
                    syn = target.neurons[i].synapses[slot]
                    syn.dendrite, syn.weight, syn.tag = dendrite[s["dendrite"]], s["weight"], s["tag"]
                    syn.precise_delay, syn.mismatched_delay, syn.stp = s["precise_delay"], s["mismatched_delay"], s["stp"]
                for slot, d in enumerate(nrn["destinations"]):
                    dst = target.neurons[i].destinations[slot]
                    dst.core, dst.x_hop, dst.y_hop, dst.tag = d["core"], d["x_hop"], d["y_hop"], d["tag"]
    model.apply_configuration(cfg)
    return board


def input_events(config: dict, channels, times_us):
    """NormalGridEvents for input spikes: channel k at times_us[k], routed by the configuration's input map."""
    samna = _samna()
    events = []
    for ch, t in zip(channels, times_us):
        for d in config["spikearm"]["inputs"][str(int(ch))]["destinations"]:
            ev = samna.dynapse2.NormalGridEvent()
            ev.event.core, ev.event.x_hop, ev.event.y_hop, ev.event.tag = d["core"], d["x_hop"], d["y_hop"], d["tag"]
            ev.timestamp = int(t)
            events.append(ev)
    return events


def output_spikes(config: dict, events) -> list:
    """Monitored output events → [(time µs, population, index)], by the configuration's output map."""
    by_tag = {o["monitor_tag"]: (o["population"], o["index"])
              for o in config["spikearm"]["outputs"].values() if o["monitor_tag"] is not None}
    out = []
    for ev in events:
        tag = getattr(getattr(ev, "event", ev), "tag", None)
        if tag in by_tag:
            out.append((int(ev.timestamp), *by_tag[tag]))
    return out


def stream(board, config: dict, channels, times_us, listen_s: float):
    """Send input spikes to an applied board and collect its output spikes for `listen_s`."""
    import time

    samna = _samna()
    source = samna.graph.source_to(board.get_model_sink_node())
    sink = samna.graph.sink_from(board.get_model_source_node())
    source.write(input_events(config, channels, times_us))
    time.sleep(listen_s)
    return output_spikes(config, sink.get_events())
