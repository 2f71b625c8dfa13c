"""A network as a NIR graph (the `nir` package, the neuromorphic exchange format), from its LIF form
(platforms.lif): times in s, currents in A.

Nodes: each input population an `Input`; each neuron population a `LIF` (its name); each
dendrite a population receives on an `LI` (`POP.DENDRITE`, the DPI: its τ, r = τ so an event's
weight is the current's jump) feeding the LIF; each projection a `Linear` (`SRC>POP.DENDRITE`,
weight[post, pre] in A, inhibition < 0), through a `Delay` where the synapses have one; each
population's spikes an `Output` (`POP.out`). FEATURES says what each DYNAP-SE2 feature becomes.
"""

import numpy as np

from ..dynapse2 import limits
from ..io import atomic_path
from . import lif

FEATURES = {
    "AdExp-I&F neuron (DPI membrane)": "LIF: its linear regime, same rheobase (rest = reset = -I_gain)",
    "AMPA, NMDA dendrites": "LI nodes of their time constants, excitatory weights",
    "GABA dendrite": "LI node, inhibitory (negative) weights",
    "SHUNT dendrite": "LI node, inhibitory weights scaled by I_thr / I_gain (its size at threshold)",
    "NMDA gate": "dropped: NMDA is ungated",
    "CAM entries, weight masks, base weights": "the weight of each synapse: their summed jump (A)",
    "synaptic delays": "Delay nodes",
    "refractory period, adaptation": "dropped (NIR's LIF has neither)",
    "device mismatch": "the exported instance's (nominal unless a seed and CV are given)",
}


def _runtime():
    try:
        import nir
    except ImportError:
        raise RuntimeError("NIR export needs the `nir` package: pip install nir") from None
    return nir


def graph(network, seed=0, mismatch_cv=0.0):
    """`network` (a spec) as a nir.NIRGraph of its chip instance (`seed`, `mismatch_cv`: nominal by default)."""
    nir = _runtime()
    net = lif.lif_network(network, seed, mismatch_cv)
    nodes, edges = {}, []
    for name, n in net.inputs.items():
        nodes[name] = nir.Input(input_type={"input": np.array([n])})
    for g in net.groups:
        nodes[g.name] = nir.LIF(tau=g.tau_mem_s, r=g.r, v_leak=g.v_rest_A, v_threshold=g.threshold_A,
                                v_reset=g.v_rest_A)
        nodes[f"{g.name}.out"] = nir.Output(output_type={"output": np.array([g.size])})
        edges.append((g.name, f"{g.name}.out"))
    for p in net.projections:
        g = net.group(p.target)
        dendrite = f"{p.target}.{p.dendrite}"
        if dendrite not in nodes:
            tau = g.tau_syn_s[limits.DENDRITES.index(p.dendrite)]
            nodes[dendrite] = nir.LI(tau=tau, r=tau.copy(), v_leak=np.zeros(g.size))
            edges.append((dendrite, p.target))
        linear = f"{p.source}>{dendrite}"
        nodes[linear] = nir.Linear(weight=p.weight_A)
        edges.append((p.source, linear))
        if p.delay_s > 0:
            nodes[f"{linear}.delay"] = nir.Delay(delay=np.full(g.size, p.delay_s))
            edges += [(linear, f"{linear}.delay"), (f"{linear}.delay", dendrite)]
        else:
            edges.append((linear, dendrite))
    metadata = {"source": "spikearm", "units": "time s, current A", "seed": seed, "mismatch_cv": mismatch_cv,
                "lost": list(lif.LOST)}
    return nir.NIRGraph(nodes=nodes, edges=edges, metadata=metadata)


def write(path, network, seed=0, mismatch_cv=0.0):
    """Write `network`'s NIR graph to `path` (HDF5, nir.write); returns the graph."""
    g = graph(network, seed, mismatch_cv)
    with atomic_path(path) as tmp:
        _runtime().write(str(tmp), g)
    return g
