"""One interface to any chip the host talks to: the chip model, a DYNAP-SE2 board through samna,
or the virtual board (chip.virtual) through the same samna calls.

A `Chip` is programmed with a configuration (`apply`), takes input events on channels at FPGA
timestamps (`send`, µs), gives the monitored output events with their timestamps (`receive`: µs
and the configuration's neuron ids), tells its clock (`now_us`), lets time pass (`wait_until`)
and is closed (`close`). Everything above it — sweeps, the closed loop's coupling — makes its
decisions from those events alone.
"""

import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..dynapse2.build import Layout
from ..engine import InputSpikes, Simulator
from ..hardware import configuration, samna_board
from ..hardware.placement import Board, place
from ..platforms import pynn
from .instance import from_configuration
from .settings import RunSettings
from .virtual import VirtualBoard, module

KINDS = ("model", "virtual", "dynapse2", "pynn")
"""What `--chip` names: the chip model, the virtual board, a real board (dynapse2[:INDEX]), the
network's PyNN model on a PyNN backend (pynn:nest, pynn:spinnaker; platforms.pynn)."""
RECEIVE_MARGIN_US = 5_000
"""A board's marker round trip, about (µs): the latency both ways and a transfer."""
LEAD_US = 20_000
"""Input events to a board are stamped at least this far ahead of its clock (µs)."""
PROBE_EVERY_S = 0.5
"""How often a board's clock is probed while it runs (s)."""
MARKER_POLL_S = 2e-4
"""How often the host reads a board while it waits for a marker (s)."""
SILENT_S = 2.0
"""A board whose end marker has not come back for this long has stopped answering (s)."""


class BoardSilent(RuntimeError):
    """The board stopped answering (an end marker did not come back)."""


class Chip(Protocol):
    name: str
    lead_us: int  # input events are stamped at least this far ahead of now_us()
    margin_us: int  # wait_until(t) returns about this long after t: the chip's events stamped before t are in
    layout: Layout  # the programmed network's neuron ids and input channels per population

    def apply(self, config: dict) -> None: ...
    def send(self, channels, times_us) -> None: ...
    def receive(self) -> tuple: ...  # (times µs, neuron ids) of the monitored events since the last call
    def now_us(self) -> int: ...
    def wait_until(self, t_us: int) -> None: ...
    def close(self) -> None: ...


class ModelChip:
    """The chip model behind the interface, stepped as fast as it goes: time passes only in
    `wait_until`. An input stamped before the model's time is played at once."""

    name, lead_us, margin_us = "model", 0, 0

    def __init__(self, settings: RunSettings = RunSettings(), sim: Simulator | None = None):
        self.settings, self.sim = settings, sim
        self._queued, self._got = [], []

    @classmethod
    def of(cls, network, settings: RunSettings = RunSettings()) -> "ModelChip":
        """The model of `network` itself (from its spec: `settings.simulator`)."""
        return cls(settings, settings.simulator(network))

    @property
    def layout(self) -> Layout:
        return self.sim.chip

    def apply(self, config: dict) -> None:
        s = self.settings
        self.sim = Simulator(from_configuration(config, s.seed, s.mismatch_cv, s.calibration), s.dt_s)
        self._queued, self._got = [], []

    def send(self, channels, times_us) -> None:
        self._queued += zip(np.asarray(times_us, np.int64).tolist(), np.asarray(channels, np.int64).tolist())

    def now_us(self) -> int:
        return int(round(self.sim.time_s * 1e6))

    def _step_to(self, t_us: int) -> None:
        steps = int(np.floor(t_us * 1e-6 / self.sim.dt_s + 1e-9)) - int(round(self.sim.time_s / self.sim.dt_s))
        if steps <= 0:
            return
        end_us = int(round((self.sim.time_s + steps * self.sim.dt_s) * 1e6))  # an event stamped then waits
        due = sorted(e for e in self._queued if e[0] < end_us)
        self._queued = [e for e in self._queued if e[0] >= end_us]
        times = np.maximum(np.array([t for t, _ in due], float) * 1e-6, self.sim.time_s)
        rec = self.sim.run(steps * self.sim.dt_s, InputSpikes(times, np.array([c for _, c in due], np.int64)))
        self._got.append((np.rint(rec.steps * self.sim.dt_s * 1e6).astype(np.int64), rec.ids.astype(np.int64)))

    def wait_until(self, t_us: int) -> None:
        self._step_to(t_us)

    def receive(self) -> tuple:
        got, self._got = self._got, []
        if not got:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        return np.concatenate([t for t, _ in got]), np.concatenate([i for _, i in got])

    def close(self) -> None:
        self._queued = []


class SamnaChip:
    """A DYNAP-SE2 board — real, or a `chip.virtual.VirtualBoard` — through samna's device API with
    `hardware.samna_board`'s calls; `samna` is its module (None: the installed runtime)."""

    lead_us, margin_us = LEAD_US, RECEIVE_MARGIN_US

    def __init__(self, board, samna=None, name="dynapse2", settle_s=samna_board.SETTLE_S):
        self.board, self.samna, self.name, self.settle_s = board, samna, name, settle_s
        self.config, self.layout, self._kept = None, None, []
        self._offset_us, self._probe_sent, self._probe_back = 0, None, time.monotonic()

    def apply(self, config: dict) -> None:
        samna_board.apply(config, self.board, self.settle_s, self.samna)
        self.config, self.layout = config, configuration.layout(config)
        self._probe_sent = time.monotonic()
        self._sync(samna_board.fpga_time_us(self.board, samna=self.samna, keep=self._kept))

    def _sync(self, fpga_us: int) -> None:
        """The clock from a probe's echo: stamped when it reached the FPGA, a latency after it was
        sent — so the estimate runs ahead of the FPGA by that latency, never behind (a probe read
        late would otherwise set it back)."""
        self._offset_us = fpga_us - int(self._probe_sent * 1e6)
        self._probe_sent, self._probe_back = None, time.monotonic()

    def now_us(self) -> int:
        return int(time.monotonic() * 1e6) + self._offset_us

    def send(self, channels, times_us) -> None:
        events = samna_board.input_events(self.config, channels, times_us, self.samna)
        if events:
            self.board.input_interface_write_events(samna_board.INPUT_INTERFACE, events)

    def wait_until(self, t_us: int) -> None:
        """Once the board's clock has passed `t_us`, an end marker stamped `t_us` sent and read back:
        every event the board made before `t_us` is then in (kept for `receive`)."""
        time.sleep(max(0.0, (t_us - self.now_us()) * 1e-6))
        samna_board.send_marker(self.board, t_us, self.samna)
        deadline = time.monotonic() + SILENT_S
        while time.monotonic() < deadline:
            back = False
            for ev in self.board.read_events():
                if samna_board.is_marker(ev) and ev.timestamp >= t_us:
                    back = True
                else:
                    self._kept.append(ev)
            if back:
                return
            time.sleep(MARKER_POLL_S)
        raise BoardSilent(f"the board stopped answering: an end marker did not come back within {SILENT_S:g} s "
                          f"(unplugged, or its FPGA stopped?)")

    def receive(self) -> tuple:
        """The monitored events read since the last call; the clock probed every PROBE_EVERY_S."""
        events, self._kept = self._kept + self.board.read_events(), []
        for ev in events:
            if samna_board.is_probe(ev) and self._probe_sent is not None:
                self._sync(int(ev.timestamp))
        now = time.monotonic()
        if self._probe_sent is None and now - self._probe_back >= PROBE_EVERY_S:
            samna_board.send_probe(self.board, self.samna)
            self._probe_sent = now
        times_us, ids = samna_board.monitored(self.config, events)
        return np.array(times_us, np.int64), np.array(ids, np.int64)

    def close(self) -> None:
        samna_board.close_board(self.board, self.samna)


@dataclass(frozen=True)
class Target:
    """Which chip a command runs on: `kind` in KINDS, a board's `index`, its FPGA `bitfile`; for
    `pynn`, the PyNN `backend` and the mapping `preset` (platforms.pynn.PRESETS)."""

    kind: str = "model"
    index: int = 0
    bitfile: str | None = None
    backend: str | None = None
    preset: str = "derived"

    @classmethod
    def parse(cls, text: str, bitfile=None, option="--chip") -> "Target":
        """`model`, `virtual`, `dynapse2`, `dynapse2:INDEX` or `pynn:BACKEND`, as `option` gave it."""
        kind, _, index = str(text).partition(":")
        ok = index in pynn.BACKENDS if kind == "pynn" else kind in KINDS and (
            not index or (kind == "dynapse2" and index.isdigit()))
        if not ok:
            raise ValueError(f"{option} {text!r}: use model, virtual, dynapse2, dynapse2:INDEX (a board's number "
                             f"in `spikearm board list`) or pynn:{' or pynn:'.join(pynn.BACKENDS)}")
        if bitfile is not None and kind != "dynapse2":
            raise ValueError(f"--bitfile {bitfile} loads a real board's FPGA: it goes with --chip dynapse2, not "
                             f"--chip {kind}; drop it")
        if kind == "pynn":
            return cls(kind, backend=index)
        return cls(kind, int(index or 0), bitfile)

    def check_dynapse2(self, what: str) -> None:
        """Refuse a PyNN platform for `what`, which measures a DYNAP-SE2 (model, virtual or board)."""
        if self.kind == "pynn":
            raise ValueError(f"{what} measures a DYNAP-SE2's own mismatched units; --chip pynn:{self.backend} is a "
                             f"digital platform without them: use --chip model, virtual or dynapse2")


def open_chip(target: Target, settings: RunSettings = RunSettings(), n_chips: int = 1):
    """An unprogrammed chip of `target` (the virtual board with `settings`' instance)."""
    if target.kind == "model":
        return ModelChip(settings)
    if target.kind == "virtual":
        board = VirtualBoard(settings.seed, settings.mismatch_cv, settings.calibration, settings.dt_s, n_chips)
        return SamnaChip(board, module([board]), "virtual", settle_s=0.0)
    samna_board.runtime()  # without samna, say so first
    if target.bitfile is None:
        raise ValueError("--chip dynapse2 needs --bitfile PATH: the FPGA bitfile SynSense ships with samna "
                         "(Dynapse2Stack.bit)")
    return SamnaChip(samna_board.open_board(target.bitfile, target.index), name=f"dynapse2:{target.index}")


def program(network, settings: RunSettings = RunSettings(), target: Target = Target(), n_chips: int = 1):
    """A chip of `target` programmed with `network` (its biases overridden by `settings.biases`): the
    model from the spec itself, a board with the network's export (placed on `n_chips` chips)."""
    if target.kind == "model":
        return ModelChip.of(network, settings)
    if target.kind == "pynn":
        if settings.ideal_chip:
            raise ValueError("--ideal-chip simulates beyond the DYNAP-SE2's limits: it runs on --chip model only")
        network = settings.biased(network)
        place(network, Board(n_chips))  # what runs on PyNN is what a board would hold
        return pynn.chip(network, target.backend, target.preset, settings.seed, settings.mismatch_cv, settings.dt_s)
    if settings.ideal_chip:
        raise ValueError("--ideal-chip simulates beyond the chip: it runs on --chip model only")
    chip = open_chip(target, settings, n_chips)
    chip.apply(configuration.export_network(settings.biased(network), Board(n_chips)))
    return chip
