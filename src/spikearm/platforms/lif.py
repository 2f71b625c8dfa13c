"""A network as leaky integrate-and-fire neurons with exponential current synapses: the form the
other platforms take (platforms.nir_graph, platforms.pynn), read off one instance of the chip
model (nominal by default: CV 0; placing the network on a board, its limits checked, is the caller's).

The DYNAP-SE2 membrane is a DPI: τ (1 + I_g/I_mem) dI_mem/dt = −I_mem (1 + I_shunt/I_leak) +
(I_g/I_leak)(I_in − I_leak), floored at I_0. Above I_g it is linear, and the LIF kept here is that
regime with the same rheobase: v (A) with τ dv/dt = (v_rest − v) + r I_in, v_rest = −I_g (also the
reset: the DPI's rest and reset are both I_0), r = I_g/I_leak, threshold the spike threshold —
so v reaches threshold on the input that takes the DPI there, I_in = I_leak (1 + I_thr/I_g). Each
dendrite's DPI is an exponential current with its τ and its event jump (A). What the LIF loses
(LOST): the DPI's growth below I_g and its floor at I_0, the NMDA gate (NMDA is a plain
excitatory current), SHUNT's division (an inhibitory current of the size it has at threshold),
the refractory period in NIR (PyNN keeps it), and mismatch unless an instance is asked for.
"""

from dataclasses import dataclass

import numpy as np

from ..dynapse2 import limits
from ..dynapse2.build import from_table
from ..dynapse2.table import table

SIGN = {"AMPA": 1.0, "NMDA": 1.0, "GABA": -1.0, "SHUNT": -1.0}
"""Each dendrite's current into the LIF: excitatory or inhibitory."""
LOST = ("the DPI membrane's slow growth below its gain current and its floor at I_0 (the LIF is its "
        "linear regime, same rheobase)",
        "the NMDA voltage gate: NMDA is an ungated excitatory current",
        "SHUNT's division of the membrane: an inhibitory current of the size it has at threshold",
        "spike-frequency adaptation and the refractory period's reset hold (NIR only; PyNN keeps tau_refrac)",
        "device mismatch, unless a mismatched instance is exported")
"""What the LIF form does not keep of the chip model."""


@dataclass(frozen=True)
class Group:
    """Neurons of one population: per neuron τ_mem (s), r (A/A), rest = reset (A), threshold (A),
    refractory period (s), and per dendrite τ (s), `tau_syn_s[d]`, in limits.DENDRITES order."""

    name: str
    size: int
    tau_mem_s: np.ndarray
    r: np.ndarray
    v_rest_A: np.ndarray
    threshold_A: np.ndarray
    refractory_s: np.ndarray
    tau_syn_s: np.ndarray


@dataclass(frozen=True)
class Projection:
    """The synapses of `source` → `target` on one dendrite: `weight_A[post, pre]` the jump of the
    target's current per event (A, signed: inhibition < 0; SHUNT scaled to its size at threshold),
    all with `delay_s`."""

    source: str
    target: str
    dendrite: str
    weight_A: np.ndarray
    delay_s: float


@dataclass(frozen=True)
class LIFNetwork:
    """Inputs (virtual population → channels), neuron groups and projections, from one chip instance
    (`layout`: its neuron ids and input channels per population)."""

    inputs: dict
    groups: tuple
    projections: tuple
    layout: object

    def group(self, name) -> Group:
        return next(g for g in self.groups if g.name == name)


def _owner(ids, slices):
    """Per id: (population, index within it), from population → slice of ids."""
    names = sorted(slices, key=lambda n: slices[n].start)
    starts = np.array([slices[n].start for n in names])
    k = np.searchsorted(starts, ids, side="right") - 1
    return np.array(names, object)[k], ids - starts[k]


def lif_network(network, seed=0, mismatch_cv=0.0) -> LIFNetwork:
    """`network` (a spec) as a LIFNetwork, from its chip instance (`seed`, `mismatch_cv`: nominal by
    default). Synapses of one source, target and dendrite with different delays keep their mean."""
    chip = from_table(table(network), seed, mismatch_cv)
    groups = []
    for name, s in chip.neuron_slices.items():
        gain, leak = chip.gain_A[s].astype(float), chip.leak_A[s].astype(float)
        groups.append(Group(name, s.stop - s.start, chip.tau_mem_s[s].astype(float), gain / leak, -gain,
                            chip.threshold_A[s].astype(float), chip.refractory_s[s].astype(float),
                            chip.synapse_tau_s[:, s].astype(float)))
    shunt_scale = chip.threshold_A.astype(float) / chip.gain_A  # by neuron id
    pre = np.repeat(np.arange(len(chip.syn_ptr) - 1), np.diff(chip.syn_ptr))
    sources = {**dict(chip.neuron_slices),
               **{n: slice(s.start + chip.n_neurons, s.stop + chip.n_neurons) for n, s in chip.input_slices.items()}}
    src_name, src_index = _owner(pre, sources)
    dst_name, dst_index = _owner(chip.syn_post.astype(np.int64), dict(chip.neuron_slices))
    projections = []
    for key in sorted(set(zip(src_name, dst_name, chip.syn_dendrite.tolist()))):
        src, dst, d = key
        sel = (src_name == src) & (dst_name == dst) & (chip.syn_dendrite == d)
        dendrite = limits.DENDRITES[d]
        jump = chip.syn_jump_A[sel].astype(float) * SIGN[dendrite]
        if dendrite == "SHUNT":
            jump = jump * shunt_scale[chip.syn_post[sel]]
        w = np.zeros((sources[dst].stop - sources[dst].start, sources[src].stop - sources[src].start))
        np.add.at(w, (dst_index[sel], src_index[sel]), jump)
        projections.append(Projection(src, dst, dendrite, w, float(chip.syn_delay_s[sel].mean())))
    inputs = {n: s.stop - s.start for n, s in chip.input_slices.items()}
    return LIFNetwork(inputs, tuple(groups), tuple(projections), chip)
