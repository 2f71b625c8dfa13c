"""Redundant units: a population of n neurons becomes n·k, each unit's k copies wired all-to-all
to the next stage's copies at 1/k of the synapse's strength, so every copy is driven by the
average of the copies before it and one deviant neuron moves the next stage by 1/k only."""

from dataclasses import replace

import numpy as np

from .spec import Connection, Network, Population
from .trims import lowest_bits

REDUNDANCIES = (1, 2, 4)
"""Copies per unit a network can take: a synapse's strength (CAM entries × weight bits, 16 or 4 in
spikearm's networks) then divides exactly among the copies before it."""


def check_redundancy(k) -> int:
    """`k` if it is one of REDUNDANCIES, else a one-line error."""
    if isinstance(k, bool) or k not in REDUNDANCIES:
        raise ValueError(f"redundancy {k!r}: use one of {', '.join(map(str, REDUNDANCIES))} copies per unit "
                         f"(a synapse's strength must divide exactly among the copies)")
    return k


def _weaker(c: Connection, k: int) -> Connection:
    """`c` at 1/k of its strength: fewer CAM entries where they divide (the CAM's room is the
    limit: fit_cam spreads them again where it has more), else fewer weight bits."""
    bits = bin(c.weight_mask).count("1")
    if c.repeat % k == 0:
        return replace(c, repeat=c.repeat // k)
    if bits % k == 0:
        return replace(c, weight_mask=lowest_bits(c.weight_mask, bits // k))
    raise ValueError(f"connection {c.source}→{c.target}: {c.repeat} entries × {bits} weight bits do not "
                     f"divide among {k} copies; use a redundancy that divides both")


def _copies(pairs: np.ndarray, k_pre: int, k_post: int) -> np.ndarray:
    """Every (pre copy, post copy) of each unit pair: unit i's copies are i·k … i·k + k − 1."""
    a, b = np.meshgrid(np.arange(k_pre), np.arange(k_post), indexing="ij")
    pre = pairs[:, :1] * k_pre + a.ravel()[None, :]
    post = pairs[:, 1:] * k_post + b.ravel()[None, :]
    return np.stack([pre.ravel(), post.ravel()], axis=1)


def redundant(network: Network, k: int, names) -> Network:
    """`network` with each population in `names` (neurons, not inputs) made of k copies per unit."""
    check_redundancy(k)
    names = set(names)
    for name in names:
        if network.population(name).virtual:
            raise ValueError(f"population {name!r} is an input: only neurons can be made redundant")
    if k == 1:
        return network
    pops = [replace(p, size=p.size * k) if p.name in names else p for p in network.populations]
    conns = []
    for c in network.connections:
        k_pre, k_post = (k if c.source in names else 1), (k if c.target in names else 1)
        c = replace(c, pairs=_copies(c.pairs, k_pre, k_post))
        conns.append(_weaker(c, k) if k_pre > 1 else c)
    return Network(pops, conns, network.core_parameters)


def voted(network: Network, k: int, names, outputs, core: int, repeat: int) -> Network:
    """`names` made of k copies (`redundant`), and each population of `outputs` (among `names`)
    read out by a vote: its copies are `NAME_and`, and `NAME`, one neuron per unit on `core`, gets
    full-strength AMPA synapses of `repeat` entries from every copy of its unit, so it answers to
    several copies' spikes at once, not to one stray spike; what the output drove, its vote drives."""
    if k == 1:
        return network
    split = lambda n: f"{n}_and" if n in outputs else n  # noqa: E731
    pops = [replace(p, name=split(p.name)) for p in network.populations]
    pops += [Population(p.name, p.size, core) for p in network.populations if p.name in outputs]
    conns = [replace(c, target=split(c.target)) for c in network.connections]
    net = redundant(Network(pops, conns, network.core_parameters), k, [split(n) for n in names])
    votes = [Connection(f"{o}_and", o, "AMPA", _copies(np.stack([np.arange(p.size)] * 2, 1), k, 1), repeat=repeat)
             for o in outputs for p in [network.population(o)]]
    return Network(net.populations, [*net.connections, *votes], net.core_parameters)
