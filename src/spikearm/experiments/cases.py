"""Sweep cases on a chip (chip.interface: the model, a board): the hardware protocol's bursts,
read-out and gap, one case after another."""

import numpy as np

from ..chip.interface import Chip
from ..chip.settings import Protocol, on_grid
from ..dynapse2.build import Layout
from ..engine import InputSpikes, SpikeRecord
from ..engine.inputs import burst


def case_inputs(chip: Layout, active: dict, start_s: float, protocol: Protocol) -> InputSpikes:
    """Bursts at `start_s` on `{virtual population: index}` (None = inactive)."""
    spikes = InputSpikes.empty()
    for population, index in active.items():
        if index is not None:
            channel = int(chip.channels(population)[index])
            spikes = spikes + burst(channel, start_s, protocol.burst_spikes, protocol.burst_interval_s)
    return spikes


class Cases:
    """Cases on `chip`, each from the end of the one before or, on a board, a fixed pause after it
    (its answer received, the next case's inputs sent a lead ahead: `margin_us` + 2 `lead_us`, later
    only if the host is late); cases start on the `dt_s` grid of the chip's clock, times count from
    the first case's start (s)."""

    def __init__(self, chip: Chip, protocol: Protocol, dt_s: float):
        self.chip, self.protocol, self.dt_s = chip, protocol, dt_s
        self._origin_us = self._end_us = None
        self._late = (np.zeros(0, np.int64), np.zeros(0, np.int64))  # received, stamped after the last case

    def run(self, active: dict) -> tuple:
        """One case of bursts on `{virtual population: index}` → (record, inputs, start s)."""
        chip = self.chip
        grid_us = int(round(self.dt_s * 1e6))
        start_us = on_grid(chip.now_us() + chip.lead_us, grid_us)
        if self._origin_us is None:
            self._origin_us = start_us
        if self._end_us is not None:  # a fixed pause after the previous case (none on the model): the same in every run
            start_us = max(start_us, self._end_us + on_grid(chip.margin_us + 2 * chip.lead_us, grid_us))
        self._end_us = start_us + int(round(self.protocol.case_s * 1e6))
        start_s, stop_s = (start_us - self._origin_us) * 1e-6, (self._end_us - self._origin_us) * 1e-6
        inputs = case_inputs(chip.layout, active, start_s, self.protocol)
        chip.send(inputs.channels, self._origin_us + np.rint(inputs.times_s * 1e6).astype(np.int64))
        chip.wait_until(self._end_us)
        times_us, ids = (np.concatenate(pair) for pair in zip(self._late, chip.receive()))
        now = times_us < self._end_us
        self._late = (times_us[~now], ids[~now])
        steps = np.rint((times_us[now] - self._origin_us) * 1e-6 / self.dt_s).astype(np.int32)
        return SpikeRecord(steps, ids[now], self.dt_s, start_s, stop_s), inputs, start_s


def population_counts(record: SpikeRecord, chip: Layout, population: str) -> list:
    """Spikes per neuron of `population` in `record`."""
    return [int(c) for c in record.counts(chip.n_neurons)[chip.ids(population)]]


def last_spike_ms(record: SpikeRecord, ids, onset_s: float):
    """Time from `onset_s` to the last spike of `ids` (ms, to the µs: a board's clock), or None without spikes."""
    sel = record.of(ids)
    return None if sel.times_s.size == 0 else round(float((sel.times_s[-1] - onset_s) * 1e3), 3)
