"""A sweep case on the simulator: the hardware protocol's bursts, read-out and gap."""

from ..chip.settings import Protocol
from ..dynapse2.build import ChipArrays
from ..engine import InputSpikes, Simulator, SpikeRecord
from ..engine.inputs import burst


def case_inputs(chip: ChipArrays, active: dict, start_s: float, protocol: Protocol) -> InputSpikes:
    """Bursts at `start_s` on `{virtual population: index}` (None = inactive)."""
    spikes = InputSpikes.empty()
    for population, index in active.items():
        if index is not None:
            channel = int(chip.channels(population)[index])
            spikes = spikes + burst(channel, start_s, protocol.burst_spikes, protocol.burst_interval_s)
    return spikes


def run_case(sim: Simulator, active: dict, protocol: Protocol) -> tuple:
    """One case from the simulator's current time: bursts, read-out and gap → (record, inputs)."""
    inputs = case_inputs(sim.chip, active, sim.time_s, protocol)
    return sim.run(protocol.case_s, inputs), inputs


def population_counts(record: SpikeRecord, chip: ChipArrays, population: str) -> list:
    """Spikes per neuron of `population` in `record`."""
    return [int(c) for c in record.counts(chip.n_neurons)[chip.ids(population)]]


def last_spike_ms(record: SpikeRecord, ids, onset_s: float):
    """Time from `onset_s` to the last spike of `ids` (ms), or None without spikes."""
    sel = record.of(ids)
    return None if sel.times_s.size == 0 else float((sel.times_s[-1] - onset_s) * 1e3)
