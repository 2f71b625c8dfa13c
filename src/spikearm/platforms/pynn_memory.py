"""The trajectory memory (network.memory) as a PyNN model of its own, for a digital platform (NEST,
SpiNNaker): the same learned synapses (`Memory.synapses`), the same populations and inputs, but
LIF neurons with one exponential current receptor per role instead of the DYNAP-SE2's NMDA gate,
which a LIF does not have (platforms.lif.LOST).

Each LIF: τ_m 10 ms, C 1 nF (1 nA held 10 ms moves v by 10 mV), rest and reset −65 mV, threshold
−50 mV. The design rests on sums below and above a 15 mV threshold, which a platform without
mismatch keeps exactly:
- `hold` (τ 20 ms; one round of a point's 7 other neurons' spikes: +21 mV) keeps a started point
  firing at ≈ 150 Hz, the rate its 5 ms refractory period allows;
- `next` primes point k+1 from the active point k (τ 20 ms; +7.4 mV held, below threshold);
- `signal` → `signal_relay` (one relay spike for one or a few comparator spikes: its refractory
  period is 20 ms) → every memory neuron (τ 1 ms, +10.4 mV): the primed point k+1 crosses
  (17.8 mV), every other stays below (10.4 mV) — an AND;
- `inhibit` (point k+1 → k) shuts the old point, `block` (k → k+2) holds the second next while the
  step happens; `cue` (10 coincident events, +31 mV; one stray event +3 mV) starts point 0;
- a relay (mode, cell) is primed by two neurons of its point (`relay`, τ 20 ms, ≈ +7 mV: a point's
  neurons fire in step, every ≈ 8 ms, and the long τ smooths their volleys) and fires on a robot
  burst (`clock`: the burst's 10 coincident events on its fine cell, +10 mV) 0.9–1.0 ms after it:
  one spike per burst while its point is active (primed 60 ms after the point starts, 95 %; forgotten —
  2 % of the prime — 75 ms after it ends, before the host's next burst: bursts go ≥ 80 ms apart).
"""

from types import MappingProxyType

import numpy as np

from ..dynapse2.build import Layout
from ..network import memory as memory_network
from ..network.spec import all_to_all
from . import pynn

CELL = {"tau_m": 10.0, "cm": 1.0, "v_rest": -65.0, "v_reset": -65.0, "v_thresh": -50.0}
"""Every neuron's LIF (ms, nF, mV)."""
REFRACTORY_MS = {"mem": 5.0, "signal_relay": 20.0, "relay": 5.0}
RECEPTOR_TAU_MS = {"hold": 20.0, "prime": 20.0, "gate": 20.0, "kick": 1.0, "inhibit": 20.0}
"""Each receptor's current time constant (ms)."""
SYNAPSES = {"cue": ("kick", 4.0), "trigger": ("kick", 26.0), "signal": ("kick", 13.5), "hold": ("hold", 0.6),
            "next": ("prime", 0.03), "inhibit": ("inhibit", -2.0), "block": ("inhibit", -0.1),
            "relay": ("gate", 0.135), "clock": ("kick", 1.3)}
"""Per role: receptor and weight (nA; < 0 inhibitory)."""
DELAY_MS = TIMESTEP_MS = 0.1
CUE_LEAD_S = 0.06
"""The host sends the robot's first position this long after the cue: point 0's relay is primed
(three times its gate's τ)."""


def layout(memory) -> Layout:
    """The memory's neuron ids (mem, signal_relay, the three relays) and input channels (cue,
    signal, robot_fine)."""
    n, c = len(memory.points) * memory.neurons, memory.coarse
    sizes = {"mem": n, "signal_relay": 1, **{name: c for name in memory_network.RELAYS}}
    bounds = np.cumsum([0, *sizes.values()])
    inputs = {"cue": 1, "signal": 1, "robot_fine": memory.fine}
    in_bounds = np.cumsum([0, *inputs.values()])
    return Layout(int(bounds[-1]), int(in_bounds[-1]),
                  MappingProxyType({k: slice(int(a), int(b)) for k, a, b in zip(sizes, bounds, bounds[1:])}),
                  MappingProxyType({k: slice(int(a), int(b)) for k, a, b in zip(inputs, in_bounds, in_bounds[1:])}))


def model(memory) -> dict:
    """`memory` (network.memory.Memory) as a PyNN model description (platforms.pynn_build's JSON)."""
    n, c, f = len(memory.points) * memory.neurons, memory.coarse, memory.fine
    pops = [_population("mem", n, ("hold", "prime", "kick", "inhibit"), "mem"),
            _population("signal_relay", 1, ("kick",), "signal_relay")]
    pops += [_population(name, c, ("gate", "kick"), "relay") for name in memory_network.RELAYS]
    every = np.arange(n)
    projections = [_projection("cue", "cue", "mem", np.zeros(memory.neurons, int), np.arange(memory.neurons)),
                   _projection("trigger", "signal", "signal_relay", [0], [0]),
                   _projection("signal", "signal_relay", "mem", np.zeros(n, int), every)]
    for role in ("hold", "next", "inhibit", "block"):
        pairs = np.asarray(memory.synapses[role]).reshape(-1, 2)
        if len(pairs):
            projections.append(_projection(role, "mem", "mem", pairs[:, 0], pairs[:, 1]))
    clock = all_to_all(f, c)
    for name, pairs in memory_network.relay_pairs(memory.synapses, c).items():
        if len(pairs):
            projections.append(_projection("relay", "mem", name, pairs[:, 0], pairs[:, 1]))
        projections.append(_projection("clock", "robot_fine", name, clock[:, 0], clock[:, 1]))
    return {"kind": "spikearm.pynn", "preset": "memory", "timestep_ms": TIMESTEP_MS,
            "lost": ["the DYNAP-SE2 memory's NMDA gate: a point's start is a sum of currents below and above "
                     "threshold instead (platforms.pynn_memory)", "device mismatch"],
            "inputs": [{"name": k, "size": s.stop - s.start} for k, s in layout(memory).input_slices.items()],
            "populations": pops, "projections": projections}


def _population(name, size, receptors, kind) -> dict:
    return {"name": name, "size": size, "cell": "LIF", "receptors": {r: RECEPTOR_TAU_MS[r] for r in receptors},
            "parameters": {**CELL, "tau_refrac": REFRACTORY_MS[kind]}}


def _projection(role, source, target, pre, post) -> dict:
    receptor, weight_nA = SYNAPSES[role]
    pre, post = np.asarray(pre, np.int64), np.asarray(post, np.int64)
    return {"source": source, "target": target, "receptor": receptor, "pre": pre.tolist(), "post": post.tolist(),
            "weight_nA": [weight_nA] * len(pre), "delay_ms": DELAY_MS}


def chip(memory, backend="nest") -> pynn.PyNNChip:
    """`memory`'s PyNN model on `backend` behind the host's chip interface."""
    return pynn.PyNNChip.of(model(memory), layout(memory), backend)
