"""A virtual DYNAP-SE2 board: the part of samna's device API spikearm calls, answered by the chip
model in wall-clock time, with a board's transport.

It is programmed only through samna's object model (`hardware.samna_objects`, the rules the
tests' stand-in of samna follows): `get_model().apply_configuration(cfg)` reads the chips' CAM,
SRAM, latches and core parameters from `cfg` — never spikearm's own export tables — and builds the
chip instance they program. Input events are `NormalGridEvent`s routed by their hops, core mask
and tag; a neuron's spike reaches the host when one of its SRAM destinations is the monitor
(hardware.samna_model.MONITOR_HOP), with that destination's tag.

The chip runs on its own, as a board's does: a thread steps the model up to the FPGA's clock every
`transfer_us` (the compiled model releases the GIL), so the host's calls cost what a board's do.
Transport: every event takes `latency_us` each way; the host reads events in transfers, one every
`transfer_us`; timestamps are FPGA µs. An input event is held until its timestamp; one stamped in
the past (earlier than it reaches the board) is played when it arrives — the FPGA cannot play it
earlier. Control events (hops leading off the chip line, e.g. the time probe and the end marker)
come back when played, a probe (timestamp 0) stamped with the FPGA's time.

Its mismatch is frozen by `seed`, drawn over its neurons in monitor-tag order (then chip, core,
slot): programmed with spikearm's export of a network, it is the chip instance `from_spec` makes
of that network with the same seed, CV and calibration.
"""

import heapq
import itertools
import math
import threading
import time
from types import MappingProxyType, SimpleNamespace

import numpy as np

from ..dynapse2 import biases, limits, mismatch
from ..dynapse2.build import from_table
from ..dynapse2.calibration import CALIBRATION
from ..dynapse2.table import MODELLED_LATCHES, ChipTable, cam_columns
from ..engine import InputSpikes, Simulator
from ..engine.simulator import DEFAULT_DT_S
from ..hardware import samna_objects as S
from ..hardware.placement import HOST_CHIP
from ..hardware.samna_model import MONITOR_HOP
from ..network.spec import ParameterSet
from .settings import on_grid

LATENCY_US = 1000
"""Transport latency each way (µs): host → chip and chip → host."""
TRANSFER_US = 1000
"""The host receives the board's events in transfers this far apart (µs)."""


def _weight_mask(bits) -> int:
    return sum(1 << k for k, on in enumerate(bits) if on)


def _used(nrn) -> tuple:
    """A neuron's used CAM slots and SRAM destinations (samna's cleared ones left out), and its modelled latches."""
    synapses = [s for s in nrn._synapses if s.dendrite != S.Dendrite.none]  # read, not copied: 64 a neuron
    destinations = [d for d in nrn._destinations if any(d.core)]
    return synapses, destinations, [getattr(nrn, name) for name in MODELLED_LATCHES]


class Programmed:
    """What a samna configuration programs, as the chip model takes it: the chip table of the
    neurons in use (a CAM slot, a destination or a latch), input channels per (chip, core, tag)
    that no neuron sends, and each neuron's monitor tag (−1: not monitored)."""

    def __init__(self, cfg):
        self.n_chips = len(cfg.chips)
        found = []
        for c, chip in enumerate(cfg.chips):
            for k, core in enumerate(chip.cores):
                for s, nrn in enumerate(core.neurons):
                    synapses, destinations, latch = _used(nrn)
                    if synapses or destinations or any(latch):
                        monitor = [d.tag for d in destinations if (d.x_hop, d.y_hop) == MONITOR_HOP]
                        found.append((monitor[0] if monitor else limits.N_TAGS, c, k, s, synapses, destinations,
                                      latch))
        found.sort(key=lambda f: f[:4])
        self.monitor_tag = np.array([f[0] if f[0] < limits.N_TAGS else -1 for f in found], np.int64)
        self.core_of = np.array([f[1] * limits.CORES_PER_CHIP + f[2] for f in found], np.int64)
        self.core_parameters = {int(g): self._parameters(cfg, int(g)) for g in set(self.core_of.tolist())}
        senders = {}
        for i, f in enumerate(found):
            for d in f[5]:
                for key in self.route(f[1], d):
                    senders.setdefault(key, []).append(i)
        self.channel_of = {}
        self.table = self._table(found, senders)

    @staticmethod
    def _parameters(cfg, core: int) -> ParameterSet:
        params = cfg.chips[core // limits.CORES_PER_CHIP].cores[core % limits.CORES_PER_CHIP].parameters
        return ParameterSet({name: (p.coarse_value, p.fine_value) for name, p in params.items()
                             if name in biases.PARAMETERS})

    def route(self, from_chip: int, destination) -> list:
        """The (chip, core, tag) an event with `destination` reaches from `from_chip` ([] off the chip line)."""
        chip = from_chip + destination.x_hop
        if destination.y_hop != 0 or not 0 <= chip < self.n_chips:
            return []
        return [(chip, k, destination.tag) for k, on in enumerate(destination.core) if on]

    def _table(self, found, senders) -> ChipTable:
        n, entries = len(found), []
        for i, (_, c, k, _, synapses, _, _) in enumerate(found):
            for s in synapses:
                key = (c, k, s.tag)
                if key not in senders:
                    self.channel_of.setdefault(key, len(self.channel_of))
                pres = senders.get(key) or [n + self.channel_of[key]]
                entries += [(i, pre, limits.DENDRITES.index(s.dendrite.name.upper()), _weight_mask(s.weight),
                             s.precise_delay, s.mismatched_delay) for pre in pres]
        latch = np.array([f[6] for f in found], bool).reshape(n, len(MODELLED_LATCHES))
        return ChipTable(MappingProxyType({"neurons": slice(0, n)}),
                         MappingProxyType({"events": slice(0, len(self.channel_of))}), self.core_of,
                         MappingProxyType(self.core_parameters), latches=latch, **cam_columns(entries))


class VirtualBoard:
    """samna's DYNAP-SE2 device (`samna.device.open_device(...)`) with the chip model inside: one
    mismatched chip instance (`seed`, `mismatch_cv`), stepped with `dt_s` up to the wall clock
    whenever it is called; `n_chips` chips, `latency_us` each way, `transfer_us` between reads."""

    def __init__(self, seed=0, mismatch_cv=mismatch.DEFAULT_CV, calibration=CALIBRATION, dt_s=DEFAULT_DT_S,
                 n_chips=1, latency_us=LATENCY_US, transfer_us=TRANSFER_US):
        mismatch.check_cv(mismatch_cv)
        for name, v in (("latency_us", latency_us), ("transfer_us", transfer_us)):
            if not isinstance(v, int) or v < 0 or (name == "transfer_us" and v < 1):
                raise ValueError(f"virtual board {name} = {v!r} must be an integer number of µs ≥ "
                                 f"{1 if name == 'transfer_us' else 0}")
        if not isinstance(n_chips, int) or not 1 <= n_chips <= limits.MAX_CHIPS:
            raise ValueError(f"virtual board n_chips = {n_chips!r} must be 1..{limits.MAX_CHIPS}")
        self.seed, self.mismatch_cv, self.calibration, self.dt_s = seed, mismatch_cv, calibration, dt_s
        self.n_chips, self.latency_us, self.transfer_us = n_chips, latency_us, transfer_us
        self._t0, self._model = time.monotonic(), S.Dynapse2Model(self)
        self._programmed, self._sim, self._origin_us = None, None, 0
        self._inputs, self._outputs, self._order = [], [], itertools.count()  # heaps of (µs, n, event)
        self._lock, self._closed, self._thread, self._monitors = threading.Lock(), threading.Event(), None, {}
        self.stopped = False
        """True: the board answers nothing more (a board unplugged; tests of the safe stop)."""

    def close(self) -> None:
        """Stop the board's chip (samna's `close_device`)."""
        self._closed.set()
        if self._thread is not None:
            self._thread.join()

    def _run(self) -> None:
        while not self._closed.wait(self.transfer_us * 1e-6):
            self._advance(self.time_us())

    # --- samna's device API ------------------------------------------------------------------------

    def get_model(self):
        return self._model

    def get_number_of_chips(self) -> int:
        return self.n_chips

    def get_device_type_name(self) -> str:
        return "DYNAP-SE2 virtual"

    def configure_opal_kelly(self, bitfile) -> bool:
        return True

    def reset_fpga(self) -> None:
        with self._lock:
            self._inputs, self._outputs = [], []

    def input_interface_write_events(self, interface, events) -> None:
        S._int(interface, 0, 0)
        if not isinstance(events, list) or not all(isinstance(e, S.NormalGridEvent) for e in events):
            raise TypeError("incompatible value: a list of NormalGridEvent")
        if self.stopped:
            return
        arrival = self.time_us() + self.latency_us
        with self._lock:
            for e in events:
                heapq.heappush(self._inputs, (max(e.timestamp, arrival), next(self._order), e.event))

    def read_events(self) -> list:
        if self.stopped:
            return []
        now = self.time_us()
        readable = now - now % self.transfer_us  # the last transfer's time
        out = []
        with self._lock:
            while self._outputs and self._outputs[0][0] <= readable:
                out.append(heapq.heappop(self._outputs)[2])
        return out

    # --- samna_objects.Dynapse2Model's hooks ---------------------------------------------------------

    def configuration_applied(self, cfg) -> None:
        programmed = Programmed(cfg)
        sim = Simulator(from_table(programmed.table, self.seed, self.mismatch_cv, self.calibration), self.dt_s)
        with self._lock:  # steps on the FPGA clock's dt grid, from its next multiple
            self._programmed, self._sim = programmed, sim
            self._origin_us = on_grid(self.time_us(), int(round(self.dt_s * 1e6)))
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="virtual DYNAP-SE2", daemon=True)
            self._thread.start()

    def chips_reset(self, reset_type, chip_mask) -> None:
        with self._lock:
            self._programmed = self._sim = None

    # --- the board's clock and what it plays ------------------------------------------------------

    def time_us(self) -> int:
        """The FPGA's time (µs since the board was opened)."""
        return int((time.monotonic() - self._t0) * 1e6)

    def _out(self, t_us: int, event) -> None:
        """An event leaving the chips at `t_us`: readable with the first transfer after its latency (lock held)."""
        due = t_us + self.latency_us
        heapq.heappush(self._outputs, (-(-due // self.transfer_us) * self.transfer_us, next(self._order), event))

    def _echo(self, t_us: int, destination) -> None:
        self._out(t_us, S.NormalGridEvent.made(destination, t_us))

    def _monitor(self, tag: int):
        """The destination a monitored neuron's spike carries (one object per tag: events share it)."""
        if tag not in self._monitors:
            d = S.Dynapse2Destination()
            d.core, d.x_hop, d.y_hop, d.tag = [True] * limits.CORES_PER_CHIP, *MONITOR_HOP, tag
            self._monitors[tag] = d
        return self._monitors[tag]

    def _advance(self, now_us: int) -> None:
        """Step the chip model up to `now_us`, playing every input due before then; control events
        echoed with the spikes stepped (one push: none reaches the host before the spikes it follows)."""
        with self._lock:
            sim, programmed, origin_us = self._sim, self._programmed, self._origin_us
            steps, end_us = 0, now_us
            if sim is not None:
                done = round(sim.time_s / self.dt_s)
                steps = math.floor((now_us - origin_us) * 1e-6 / self.dt_s + 1e-9) - done
                end_us = origin_us + (done + max(steps, 0)) * self.dt_s * 1e6
            played, control = [], []
            while self._inputs and self._inputs[0][0] < end_us:
                t_us, _, destination = heapq.heappop(self._inputs)
                if destination.y_hop != 0 or not 0 <= HOST_CHIP + destination.x_hop < self.n_chips:
                    control.append((t_us, destination))  # off the chip line: a control event, back to the host
                elif programmed is not None and t_us >= origin_us:
                    played += [(t_us, programmed.channel_of[k]) for k in programmed.route(HOST_CHIP, destination)
                               if k in programmed.channel_of]
        spikes = []
        if steps > 0:
            times = np.array([(t - origin_us) * 1e-6 for t, _ in played])
            rec = sim.run(steps * self.dt_s, InputSpikes(times, np.array([c for _, c in played], np.int64)))
            tags = programmed.monitor_tag[rec.ids]
            spikes = [(origin_us + int(round(step * self.dt_s * 1e6)), self._monitor(tag))
                      for step, tag in zip(rec.steps[tags >= 0].tolist(), tags[tags >= 0].tolist())]
        with self._lock:
            for t_us, destination in spikes + control:
                self._echo(t_us, destination)


def module(boards) -> SimpleNamespace:
    """A `samna` namespace whose device API lists and opens `boards` (VirtualBoards)."""
    infos = [SimpleNamespace(device_type_name="DYNAP-SE2 virtual", serial_number=f"virtual-{k}", board=b)
             for k, b in enumerate(boards)]
    device = SimpleNamespace(get_all_devices=lambda: list(infos), open_device=lambda info: info.board,
                             close_device=lambda board: board.close())
    return S.module(device)
