"""Per-neuron synapse strengths set through the CAM entries' weight masks, as a chip calibration
sets them (experiments.calibrate_chip).

A synapse of E CAM entries, each selecting b of its core's four (equal) base weights, has strength
E·b weight bits. `trimmed` gives each target neuron's synapse its own number of bits, 0..4·E, on the
same E entries — so the synapse keeps its CAM slots, and a chip instance its mismatch draws.
"""

from dataclasses import replace

import numpy as np

from ..dynapse2 import limits
from .spec import Network

ALL_WEIGHTS = 2**limits.WEIGHT_BITS - 1
"""The weight mask selecting every one of a core's base weights."""


def lowest_bits(mask: int, k: int) -> int:
    """The lowest `k` set bits of the weight mask `mask`."""
    bits = [b for b in range(limits.WEIGHT_BITS) if (mask >> b) & 1][:k]
    return sum(1 << b for b in bits)


def bits_of(connection) -> int:
    """The strength of each of `connection`'s synapses, in weight bits (entries × bits per entry)."""
    return connection.repeat * bin(connection.weight_mask).count("1")


def find(network, source, target, dendrite):
    """The one connection `source` → `target` on `dendrite`, or a clear error."""
    found = [c for c in network.connections if (c.source, c.target, c.dendrite) == (source, target, dendrite)]
    if len(found) != 1:
        raise ValueError(f"the network has {len(found)} {dendrite} connections {source}→{target}; "
                         f"a trim needs exactly one")
    return found[0]


def check_bits(bits, n, entries, what) -> tuple:
    """`bits` as a tuple of `n` integers in 0..WEIGHT_BITS·entries, or a clear error naming `what`."""
    most = limits.WEIGHT_BITS * entries
    values = tuple(bits)
    if len(values) != n or not all(isinstance(b, (int, np.integer)) and not isinstance(b, bool) and 0 <= b <= most
                                   for b in values):
        raise ValueError(f"{what}: {list(values)!r} must be {n} integers in 0..{most} (weight bits of "
                         f"{entries} CAM entries × {limits.WEIGHT_BITS} base weights)")
    return tuple(int(b) for b in values)


def trimmed(network, source, target, dendrite, bits) -> Network:
    """`network` with the synapse `source` → `target[i]` (on `dendrite`) of `bits[i]` weight bits
    for each target neuron i, on the connection's own CAM entries."""
    c = find(network, source, target, dendrite)
    bits = check_bits(bits, network.population(target).size, c.repeat, f"{source}→{target} {dendrite} bits")
    parts = []
    for i, b in enumerate(bits):
        pairs = c.pairs[c.pairs[:, 1] == i]
        if not len(pairs):
            continue
        per_entry, extra = divmod(b, c.repeat)
        if extra:
            parts.append(replace(c, pairs=pairs, weight_mask=lowest_bits(ALL_WEIGHTS, per_entry + 1), repeat=extra))
        parts.append(replace(c, pairs=pairs, weight_mask=lowest_bits(ALL_WEIGHTS, per_entry), repeat=c.repeat - extra))
    k = network.connections.index(c)
    return replace(network, connections=network.connections[:k] + tuple(parts) + network.connections[k + 1:])
