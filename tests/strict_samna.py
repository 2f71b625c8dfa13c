"""The tests' stand-in of samna: the package's strict object model (`hardware.samna_objects`, the
same rules the virtual board follows) and a board that records what it was given — every applied
configuration (as plain data) and every event batch written — and plays canned spikes."""

from types import SimpleNamespace

from spikearm.hardware.samna_model import CHIP_LATCHES as LATCHES  # noqa: F401
from spikearm.hardware.samna_objects import (  # noqa: F401
    CORE_PARAMETERS,
    Dendrite,
    Dynapse2Configuration,
    Dynapse2Destination,
    Dynapse2Model,
    NormalGridEvent,
    _int,
    snapshot,
)
from spikearm.hardware.samna_objects import module as _module


class Dynapse2Interface:
    """A board whose FPGA echoes events sent off the chips (control events and monitor copies) and
    plays `spikes` (a list of (tag, time µs after the first input event)) as monitored neurons."""

    __slots__ = ("n_chips", "calls", "spikes", "_model", "_pending", "time_us", "bitfile")

    def __init__(self, n_chips=1, spikes=(), time_us=5_000_000):
        self.n_chips, self.calls, self.spikes, self.time_us, self.bitfile = n_chips, [], list(spikes), time_us, None
        self._model, self._pending = Dynapse2Model(self), []

    def configuration_applied(self, cfg):
        self.calls.append(("apply_configuration", snapshot(cfg)))

    def chips_reset(self, reset_type, chip_mask):
        self.calls.append(("reset", reset_type.name, chip_mask))

    def get_model(self):
        self.calls.append(("get_model",))
        return self._model

    def get_number_of_chips(self):
        return self.n_chips

    def get_device_type_name(self):
        return "DYNAP-SE2 Stack"

    def configure_opal_kelly(self, bitfile):
        self.bitfile = bitfile
        self.calls.append(("configure_opal_kelly", bitfile))
        return True

    def reset_fpga(self):
        self.calls.append(("reset_fpga",))

    def input_interface_write_events(self, interface, events):
        _int(interface, 0, 0)
        if not isinstance(events, list) or not all(isinstance(e, NormalGridEvent) for e in events):
            raise TypeError("incompatible value: a list of NormalGridEvent")
        sent = [(e.event.tag, list(e.event.core), e.event.x_hop, e.event.y_hop, e.timestamp) for e in events]
        self.calls.append(("input_interface_write_events", interface, sent))
        inputs = [e for e in events if (e.event.x_hop, e.event.y_hop) != (-1, -1)]
        first = min((e.timestamp for e in inputs), default=self.time_us)
        played = []
        for tag, t in self.spikes if inputs else ():
            ev = NormalGridEvent()
            dst = Dynapse2Destination()
            dst.core, dst.x_hop, dst.tag = [True] * 4, -7, tag
            ev.event, ev.timestamp = dst, first + t
            played.append(ev)
        echoed = [e for e in events if e.event.x_hop == -7 or e.event.y_hop == -1]
        for e in echoed:
            if e.timestamp == 0:  # a probe: the FPGA stamps it with its time
                e.timestamp = self.time_us
        self._pending += sorted(played + echoed, key=lambda e: e.timestamp)

    def read_events(self):
        out, self._pending = self._pending[:64], self._pending[64:]
        return out


class DeviceInfo:
    __slots__ = ("device_type_name", "serial_number", "board")

    def __init__(self, board):
        self.device_type_name, self.serial_number, self.board = "DYNAP-SE2 Stack", "SE2-TEST", board


def module(boards=()) -> SimpleNamespace:
    """A `samna` module with `dynapse2` and `device`; `device.get_all_devices()` lists `boards`."""
    infos = [DeviceInfo(b) for b in boards]
    return _module(SimpleNamespace(get_all_devices=lambda: list(infos), open_device=lambda info: info.board,
                                   close_device=lambda board: None))
