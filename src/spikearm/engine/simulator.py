"""Simulator: holds a built chip instance's state and advances it in time with the compiled kernel."""

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..dynapse2 import limits
from ..dynapse2.build import ChipArrays
from .inputs import InputSpikes
from .kernel import BLOCK, Events, Net, Probe, Spikes, State, run_steps

DEFAULT_DT_S = 25e-6
"""Default time step: halving it changes the experiments' spike counts by < 5 % (tested)."""


@dataclass(frozen=True, eq=False)
class SpikeRecord:
    """Spikes of one run: neuron `ids[k]` fired at `steps[k] · dt_s` (s), sorted by time; optional
    state traces. Spikes are kept as int32 steps (8 bytes a spike with the id); `times_s` is
    computed on first use."""

    steps: np.ndarray
    ids: np.ndarray
    dt_s: float
    start_s: float
    stop_s: float
    trace_ids: np.ndarray | None = None
    trace_t_s: np.ndarray | None = None
    imem_A: np.ndarray | None = None  # (steps, len(trace_ids))
    synapse_A: np.ndarray | None = None  # (steps, 4, len(trace_ids))

    @cached_property
    def times_s(self) -> np.ndarray:
        """Spike times (s)."""
        return self.steps * self.dt_s

    def counts(self, n_neurons: int) -> np.ndarray:
        """Spike count per neuron id (length n_neurons)."""
        return np.bincount(self.ids, minlength=n_neurons)

    def _keep(self, keep, start_s, stop_s) -> "SpikeRecord":
        return SpikeRecord(self.steps[keep], self.ids[keep], self.dt_s, start_s, stop_s)

    def of(self, ids) -> "SpikeRecord":
        """Only the spikes of neurons in `ids`."""
        return self._keep(np.isin(self.ids, np.asarray(ids)), self.start_s, self.stop_s)

    def window(self, start_s: float, stop_s: float) -> "SpikeRecord":
        """Only the spikes in [start_s, stop_s)."""
        return self._keep((self.times_s >= start_s) & (self.times_s < stop_s), start_s, stop_s)

    @staticmethod
    def join(records) -> "SpikeRecord":
        """Consecutive records of one simulator as one."""
        return SpikeRecord(np.concatenate([r.steps for r in records]), np.concatenate([r.ids for r in records]),
                           records[0].dt_s, records[0].start_s, records[-1].stop_s)


def synapse_steps(chip: ChipArrays, dt_s: float, syn_decay: np.ndarray) -> tuple:
    """Per synapse: (delay in steps, pulse in steps ≥ 1, current added in each pulse step (A)).

    A pulse charges the DPI for its width: τ dI/dt = −I + I_p, which per step is I ← I·decay +
    I_p·(1 − decay). I_p is set so that the pulse, over its whole steps, brings the synapse's jump
    ΔI (build.py): a pulse shorter than a step is one jump in the step it arrives."""
    delay = np.rint(chip.syn_delay_s.astype(float) / dt_s).astype(np.int64)
    width = chip.pulse_s.astype(float)[chip.syn_post]
    with np.errstate(invalid="ignore"):
        pulse = np.where(np.isfinite(width), np.maximum(np.rint(width / dt_s), 1), 1).astype(np.int64)
    decay = syn_decay[chip.syn_dendrite, chip.syn_post].astype(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        share = np.where(decay < 1.0, (1.0 - decay) / (1.0 - decay ** pulse), 1.0 / pulse)
    return delay, pulse, (chip.syn_jump_A.astype(float) * share).astype(np.float32)


class Simulator:
    """Steps one chip instance; state persists across `run` calls until `reset`."""

    def __init__(self, chip: ChipArrays, dt_s: float = DEFAULT_DT_S):
        if not (isinstance(dt_s, (int, float)) and np.isfinite(dt_s) and 0 < dt_s <= 1e-3):
            raise ValueError(f"time step {dt_s!r} s is out of range: use 0 < dt_s ≤ 1e-3 (default {DEFAULT_DT_S})")
        self.chip, self.dt_s = chip, float(dt_s)
        n = chip.n_neurons
        f32 = np.float32
        with np.errstate(divide="ignore", over="ignore"):
            self._syn_decay = np.exp(-self.dt_s / chip.synapse_tau_s.astype(float)).astype(f32)
            self._ahp_decay = np.exp(-self.dt_s / chip.ahp_tau_s.astype(float)).astype(f32)
        self._refr_steps = np.rint(chip.refractory_s.astype(float) / self.dt_s).astype(np.int64)
        self._syn_delay, self._syn_pulse, self._syn_step_jump = synapse_steps(chip, self.dt_s, self._syn_decay)
        ring = 1 << int(np.ceil(np.log2((self._syn_delay + self._syn_pulse).max(initial=1))))
        self.state = State(
            imem=np.zeros(n, f32), syn=np.zeros((4, n), f32), ahp=np.zeros(n, f32), refr_left=np.zeros(n, np.int64),
            pending=np.zeros((ring, 4, n), f32), spiked=np.zeros(n, np.int64), n_spiked=np.zeros(1, np.int64),
            is_awake=np.zeros(n, bool), woken=np.zeros(n, np.int64), n_woken=np.zeros(1, np.int64),
            block_awake=np.zeros(-(-n // BLOCK), np.int64),
            n_awake=np.zeros(1, np.int64), asleep_at=np.zeros(n, np.int64), due=np.zeros(n, np.int64),
            lane_id=np.zeros(n, np.int64), lane_steps=np.zeros(n, np.int64))
        self.net = Net(
            leak=chip.leak_A, gain=chip.gain_A, thr=chip.threshold_A, dc=chip.dc_A, tau_mem=chip.tau_mem_s,
            refr_steps=self._refr_steps, nmda_thr=chip.nmda_threshold_A, syn_decay=self._syn_decay,
            ahp_decay=self._ahp_decay, ahp_jump=chip.ahp_jump_A, syn_ptr=chip.syn_ptr, syn_post=chip.syn_post,
            syn_dend=chip.syn_dendrite, syn_jump=self._syn_step_jump, syn_delay=self._syn_delay,
            syn_pulse=self._syn_pulse)
        self._capacity = max(4096, 8 * n)
        self.reset()

    @property
    def time_s(self) -> float:
        return self._step * self.dt_s

    def reset(self) -> None:
        """Back to rest at t = 0: membranes at I_0, synapses empty, every neuron awake for the first step."""
        for a in self.state:
            a[...] = 0
        self.state.imem[...] = limits.I0_A
        self.state.is_awake[...] = True
        self.state.block_awake[...] = np.bincount(np.arange(self.chip.n_neurons) // BLOCK)
        self.state.n_awake[0] = self.chip.n_neurons
        self.state.due[...] = -1
        self._step = 0

    def _events(self, duration_s: float, inputs: InputSpikes | None) -> tuple:
        """(steps to run, kernel events) of a run of `duration_s` with `inputs`, both checked."""
        if not (np.isfinite(duration_s) and duration_s >= 0):
            raise ValueError(f"duration {duration_s!r} s must be finite and ≥ 0")
        chip = self.chip
        inputs = inputs or InputSpikes.empty()
        if inputs.times_s.size:
            if inputs.times_s[0] < self.time_s - 1e-12:
                raise ValueError(f"input spike at {inputs.times_s[0]:.6f} s is before the simulator's "
                                 f"current time {self.time_s:.6f} s; shift the inputs or reset()")
            bad = (inputs.channels < 0) | (inputs.channels >= chip.n_inputs)
            if bad.any():
                raise ValueError(f"input channel {inputs.channels[bad][0]} does not exist: "
                                 f"this network has {chip.n_inputs} input channels (0..{chip.n_inputs - 1})")
        return int(round(duration_s / self.dt_s)), Events(
            np.floor(inputs.times_s / self.dt_s + 1e-6).astype(np.int64), inputs.channels.astype(np.int64),
            np.zeros(1, np.int64))

    def _chunks(self, n_steps: int, events: Events, probe: Probe, grow: bool):
        """Advance `n_steps`, yielding the spikes as (steps stamped at their end, ids) chunk by chunk;
        `grow` doubles the chunk size whenever a chunk fills (fewer, larger chunks)."""
        done = 0
        while done < n_steps:
            out = Spikes(np.empty(self._capacity, np.int32), np.empty(self._capacity, np.int32),
                                np.zeros(1, np.int64))
            k = run_steps(self._step, n_steps - done, self.dt_s, limits.I0_A, self.net, self.state, events,
                                 out, Probe(probe.ids, probe.imem[done:], probe.syn[done:]))
            done += k
            self._step += k
            if grow and done < n_steps and out.n[0] + self.chip.n_neurons > self._capacity:
                self._capacity *= 2
            yield out.step[: out.n[0]] + 1, out.id[: out.n[0]].copy()  # a spike of step s is stamped at its end

    def count_spikes(self, duration_s: float, inputs: InputSpikes | None = None) -> np.ndarray:
        """Advance `duration_s` as `run` does, keeping only each neuron's spike count (memory O(neurons))."""
        n_steps, events = self._events(duration_s, inputs)
        counts = np.zeros(self.chip.n_neurons, np.int64)
        no_probe = Probe(np.zeros(0, np.int64), np.zeros((0, 0), np.float32), np.zeros((0, 4, 0), np.float32))
        for _, ids in self._chunks(n_steps, events, no_probe, grow=False):
            counts += np.bincount(ids, minlength=self.chip.n_neurons)
        return counts

    def run(self, duration_s: float, inputs: InputSpikes | None = None, trace_ids=None) -> SpikeRecord:
        """Advance `duration_s`; `inputs` are absolute times ≥ the current time."""
        start = self.time_s
        n_steps, events = self._events(duration_s, inputs)
        rec_ids = np.asarray([] if trace_ids is None else trace_ids, dtype=np.int64)
        rec_imem = np.zeros((n_steps if rec_ids.size else 0, rec_ids.size), np.float32)
        rec_syn = np.zeros((n_steps if rec_ids.size else 0, 4, rec_ids.size), np.float32)
        chunks = list(self._chunks(n_steps, events, Probe(rec_ids, rec_imem, rec_syn), grow=True))
        total = sum(len(ids) for _, ids in chunks)
        steps, ids, k = np.empty(total, np.int32), np.empty(total, np.int32), 0
        while chunks:  # fill the record chunk by chunk, freeing each (long runs hold many spikes)
            step_chunk, id_chunk = chunks.pop(0)
            steps[k:k + len(id_chunk)] = step_chunk
            ids[k:k + len(id_chunk)] = id_chunk
            k += len(id_chunk)
        trace_t = (start + self.dt_s * (1 + np.arange(n_steps))) if rec_ids.size else None
        return SpikeRecord(steps, ids, self.dt_s, start, self.time_s,
                           rec_ids if rec_ids.size else None, trace_t,
                           rec_imem if rec_ids.size else None, rec_syn if rec_ids.size else None)
