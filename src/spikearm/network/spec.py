"""Declarative, frozen network descriptions: populations, connections, per-core parameter sets.

A spec holds no simulation state. Indices inside a population are 0-based; a population lives
on one core (global core index = chip * 4 + core). Hardware capacity (neurons per core, CAM,
SRAM, tags, chips per board) is checked where a network is placed or built
(`hardware.placement.place`, `chip.instance.from_spec`), not here.
"""

from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Mapping

import numpy as np

from ..dynapse2 import biases, limits

DENDRITES = limits.DENDRITES


def _name_ok(name: str, what: str) -> None:
    if not isinstance(name, str) or not name or any(c.isspace() for c in name):
        raise ValueError(f"{what} name {name!r} must be a non-empty string without spaces")


@dataclass(frozen=True)
class Population:
    """`size` neurons on global core `core`; `virtual` populations are external inputs."""

    name: str
    size: int
    core: int = 0
    virtual: bool = False

    def __post_init__(self):
        _name_ok(self.name, "population")
        if not isinstance(self.size, int) or self.size < 1:
            raise ValueError(f"population {self.name!r}: size {self.size!r} must be an integer ≥ 1")
        if not isinstance(self.core, int) or self.core < 0:
            raise ValueError(
                f"population {self.name!r}: core {self.core!r} must be an integer ≥ 0 "
                f"(global core index = chip * {limits.CORES_PER_CHIP} + core)"
            )


def _frozen_pairs(pairs) -> np.ndarray:
    arr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Connection:
    """Synapses from `source[pre]` to `target[post]` for each (pre, post) row of `pairs`.

    `weight_mask` is the 4-bit CAM mask selecting the core's base weights W0..W3 (bit k → Wk);
    `repeat` is the number of identical CAM entries per synapse.
    """

    source: str
    target: str
    dendrite: str
    pairs: np.ndarray
    weight_mask: int = 0b1111
    repeat: int = 1
    precise_delay: bool = False
    mismatched_delay: bool = False

    def __post_init__(self):
        object.__setattr__(self, "pairs", _frozen_pairs(self.pairs))
        if self.dendrite not in DENDRITES:
            raise ValueError(
                f"connection {self.source}→{self.target}: unknown dendrite {self.dendrite!r}; "
                f"use one of {', '.join(DENDRITES)}"
            )
        if not isinstance(self.weight_mask, int) or not 0 <= self.weight_mask < 2**limits.WEIGHT_BITS:
            raise ValueError(
                f"connection {self.source}→{self.target}: weight mask {self.weight_mask!r} must be "
                f"a {limits.WEIGHT_BITS}-bit integer 0..{2**limits.WEIGHT_BITS - 1} (e.g. 0b1111)"
            )
        if not isinstance(self.repeat, int) or not 1 <= self.repeat <= limits.CAM_ENTRIES_PER_NEURON:
            raise ValueError(
                f"connection {self.source}→{self.target}: repeat {self.repeat!r} must be in "
                f"1..{limits.CAM_ENTRIES_PER_NEURON} (each repeat takes one CAM entry)"
            )

    @property
    def dendrite_index(self) -> int:
        return DENDRITES.index(self.dendrite)


def one_to_one(n: int, shift: int = 0) -> np.ndarray:
    """Pairs (i, i + shift) for i in 0..n-1, dropping targets outside 0..n-1."""
    i = np.arange(n)
    j = i + shift
    keep = (j >= 0) & (j < n)
    return np.stack([i[keep], j[keep]], axis=1)


def all_to_all(n_pre: int, n_post: int, exclude_self: bool = False) -> np.ndarray:
    """Every (pre, post) pair; with `exclude_self`, not (i, i)."""
    pre, post = np.meshgrid(np.arange(n_pre), np.arange(n_post), indexing="ij")
    pairs = np.stack([pre.ravel(), post.ravel()], axis=1)
    return pairs[pairs[:, 0] != pairs[:, 1]] if exclude_self else pairs


UNSET = biases.BiasPair(0, 0)
"""What an unset parameter is on the chip (and in the export)."""


@dataclass(frozen=True)
class ParameterSet:
    """One core's bias settings: chip parameter name → BiasPair. An unset parameter is (0, 0), as
    the export writes it: its generator's leakage floor."""

    values: Mapping[str, biases.BiasPair] = field(default_factory=dict)

    def __post_init__(self):
        checked = {}
        for name, pair in dict(self.values).items():
            biases.check_name(name)
            if not isinstance(pair, biases.BiasPair):
                if not (isinstance(pair, (tuple, list)) and len(pair) == 2):
                    raise ValueError(f"parameter {name}: {pair!r} must be a (coarse, fine) pair")
                try:
                    pair = biases.BiasPair(*pair)
                except ValueError as err:
                    raise ValueError(f"parameter {name}: {err}") from None
            checked[name] = pair
        object.__setattr__(self, "values", MappingProxyType(checked))

    def with_values(self, **changes) -> "ParameterSet":
        """A copy with some parameters changed, e.g. `DENM_EGAIN_P=(4, 80)`."""
        return ParameterSet({**self.values, **changes})

    def current_A(self, name: str) -> float:
        """The current (A) the parameter delivers (an unset one: the floor of (0, 0))."""
        return biases.current_A(name, self.values.get(name, UNSET))

    def is_on(self, name: str) -> bool:
        """True when the set gives the parameter a fine value above 0 (a circuit it is meant to drive)."""
        biases.check_name(name)
        return self.values.get(name, UNSET).fine > 0


@dataclass(frozen=True, eq=False)
class Network:
    """A whole network: populations, connections and the parameter set of each used core."""

    populations: tuple
    connections: tuple
    core_parameters: Mapping[int, ParameterSet]

    def __post_init__(self):
        object.__setattr__(self, "populations", tuple(self.populations))
        object.__setattr__(self, "connections", tuple(self.connections))
        object.__setattr__(self, "core_parameters", MappingProxyType(dict(self.core_parameters)))
        by_name = {}
        for p in self.populations:
            if p.name in by_name:
                raise ValueError(f"population name {p.name!r} is used twice; names must be unique")
            by_name[p.name] = p
        for p in self.populations:
            if not p.virtual and p.core not in self.core_parameters:
                raise ValueError(
                    f"population {p.name!r} is on core {p.core}, which has no parameter set; "
                    f"give core_parameters[{p.core}]"
                )
        for c in self.connections:
            for role, name in (("source", c.source), ("target", c.target)):
                if name not in by_name:
                    raise ValueError(f"connection {role} {name!r} is not a population of this network")
            if by_name[c.target].virtual:
                raise ValueError(f"connection target {c.target!r} is a virtual (input) population")
            src, tgt = by_name[c.source], by_name[c.target]
            if len(c.pairs) and (c.pairs[:, 0].min() < 0 or c.pairs[:, 0].max() >= src.size
                                 or c.pairs[:, 1].min() < 0 or c.pairs[:, 1].max() >= tgt.size):
                raise ValueError(
                    f"connection {c.source}→{c.target}: a pair index is outside the populations' "
                    f"sizes ({src.size}, {tgt.size})"
                )

    def population(self, name: str) -> Population:
        for p in self.populations:
            if p.name == name:
                return p
        raise KeyError(f"no population named {name!r}; this network has: "
                       f"{', '.join(p.name for p in self.populations)}")

    @property
    def neurons(self) -> tuple:
        """Non-virtual populations, in order."""
        return tuple(p for p in self.populations if not p.virtual)

    @property
    def inputs(self) -> tuple:
        """Virtual populations, in order."""
        return tuple(p for p in self.populations if p.virtual)

    @property
    def n_neurons(self) -> int:
        return sum(p.size for p in self.neurons)


def compose(parts: Mapping[str, Network], core_stride: int | None = None) -> Network:
    """Several networks side by side, names prefixed `key.`; part k's cores shifted by k·stride.

    The default stride is the number of cores the largest part spans, so parts never share a core.
    """
    parts = dict(parts)
    if not parts:
        raise ValueError("compose needs at least one network")
    if core_stride is None:
        core_stride = max(max(n.core_parameters, default=0) + 1 for n in parts.values())
    pops, conns, params = [], [], {}
    for k, (prefix, net) in enumerate(parts.items()):
        _name_ok(prefix, "part")
        shift = k * core_stride
        pops += [replace(p, name=f"{prefix}.{p.name}", core=p.core + shift) for p in net.populations]
        conns += [replace(c, source=f"{prefix}.{c.source}", target=f"{prefix}.{c.target}") for c in net.connections]
        params.update({core + shift: ps for core, ps in net.core_parameters.items()})
    return Network(pops, conns, params)


def with_biases(network: Network, biases) -> Network:
    """`network` with some per-core biases changed: `biases` maps (core, parameter name) to a
    (coarse, fine) pair."""
    params = dict(network.core_parameters)
    for (core, name), pair in dict(biases).items():
        if core not in params:
            raise ValueError(f"bias {name} on core {core}: this network uses cores "
                             f"{', '.join(map(str, sorted(params)))}; pick one of them")
        try:
            params[core] = params[core].with_values(**{name: pair})
        except ValueError as err:
            raise ValueError(f"bias on core {core}: {err}") from None
    return replace(network, core_parameters=params)
