"""Two platforms as one chip, bridged by the host's AER link: a joint's network on one (the
DYNAP-SE2 model) and its trajectory memory on another (a PyNN platform, platforms.pynn_memory) —
the paper's "fully neuromorphic system", the memory deployed on another platform feeding the
interpolator.

The bridge forwards events only, both ways, in packets of SLICE_US (neither side runs ahead of the
other by more): the events of one slice arrive together one slice after it ends. It carries the
joint's `signal` spikes to the memory's `signal`, and each memory relay spike (reference,
reference_down, reference_stop; cell c) to the joint's reference input of cell c as the burst the
DYNAP-SE2 network takes a reference in (`burst_spikes` coincident events). The host's robot bursts
clock the memory's relays as they are sent, and reach the joint one slice later than they would
across the bridge — in the packet of the memory's answer (0.9–1.3 ms after the burst: the next
slice), as the comparator wants the reference and the robot's position together. The host sends
the robot's position and the cue, and nothing else.
"""

from types import MappingProxyType

import numpy as np

from ..dynapse2.build import Layout
from ..network import memory as memory_network

SLICE_US = 1000
"""The bridge's time slice (µs): events cross it in packets, those of one slice arriving together one
slice after it ends; neither side runs ahead of the other by more."""


class BridgedChip:
    """`joint_chip` (its network's reference inputs fed by the memory) and `memory_chip` (a
    network.memory's populations and inputs) behind one chip interface: the joint's neurons, then
    the memory's; the joint's inputs less the references, plus the memory's `cue`. The host sends
    the robot's first position `cue_lead_s` after the cue."""

    lead_us, margin_us = 0, 0

    def __init__(self, joint_chip, memory_chip, burst_spikes: int, cue_lead_s: float):
        jl, ml = joint_chip.layout, memory_chip.layout
        self.joint, self.memory, self.burst_spikes, self.cue_lead_s = joint_chip, memory_chip, burst_spikes, cue_lead_s
        self.name = f"{joint_chip.name} + memory on {memory_chip.name}"
        inputs = {k: s for k, s in jl.input_slices.items() if k not in memory_network.RELAYS}
        inputs["cue"] = slice(jl.n_inputs, jl.n_inputs + 1)
        n = jl.n_neurons
        neurons = {**jl.neuron_slices, **{k: slice(n + s.start, n + s.stop) for k, s in ml.neuron_slices.items()}}
        self.layout = Layout(n + ml.n_neurons, jl.n_inputs + 1, MappingProxyType(neurons), MappingProxyType(inputs))
        self._to_memory = dict(zip(jl.channels("robot_fine").tolist(), ml.channels("robot_fine").tolist()))
        self._to_memory[jl.n_inputs] = int(ml.channels("cue")[0])
        self._to_joint = np.full(ml.n_neurons, -1, np.int64)  # memory neuron → the joint's reference channel
        for name in memory_network.RELAYS:
            self._to_joint[ml.ids(name)] = jl.channels(name)
        self._signal = np.zeros(jl.n_neurons, bool)
        self._signal[jl.ids("signal")] = True
        self._memory_signal = int(ml.channels("signal")[0])
        self._now_us, self._got = 0, []

    def apply(self, config: dict) -> None:
        raise ValueError("a bridged chip is built from its two networks, not from one configuration")

    def send(self, channels, times_us) -> None:
        channels, times_us = np.asarray(channels, np.int64), np.asarray(times_us, np.int64)
        mine = channels < self.joint.layout.n_inputs
        self.joint.send(channels[mine], _packet_us(times_us[mine]) + SLICE_US)
        forward = np.array([c in self._to_memory for c in channels.tolist()], bool)
        self.memory.send([self._to_memory[c] for c in channels[forward].tolist()], times_us[forward])

    def now_us(self) -> int:
        return self._now_us

    def wait_until(self, t_us: int) -> None:
        while self._now_us < t_us:
            end_us = min((self._now_us // SLICE_US + 1) * SLICE_US, t_us)  # slices on the packets' grid
            self.memory.wait_until(end_us)
            m_us, m_ids = self.memory.receive()
            self._got.append((m_us, m_ids + self.joint.layout.n_neurons))
            to = self._to_joint[m_ids]
            self.joint.send(np.repeat(to[to >= 0], self.burst_spikes),
                            np.repeat(_packet_us(m_us[to >= 0]), self.burst_spikes))
            self.joint.wait_until(end_us)
            j_us, j_ids = self.joint.receive()
            self._got.append((j_us, j_ids))
            signal = self._signal[j_ids]
            self.memory.send(np.full(signal.sum(), self._memory_signal), _packet_us(j_us[signal]))
            self._now_us = end_us

    def receive(self) -> tuple:
        """Both sides' spikes since the last call, in time order."""
        got, self._got = self._got, []
        t_us = np.concatenate([t for t, _ in got] or [np.zeros(0, np.int64)])
        ids = np.concatenate([i for _, i in got] or [np.zeros(0, np.int64)])
        order = np.argsort(t_us, kind="stable")
        return t_us[order], ids[order]

    def close(self) -> None:
        for chip in (self.joint, self.memory):
            chip.close()


def _packet_us(times_us) -> np.ndarray:
    """When events sent at `times_us` arrive across the bridge: one slice after the end of theirs."""
    return (np.asarray(times_us, np.int64) // SLICE_US + 2) * SLICE_US
