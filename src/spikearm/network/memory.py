"""A spiking sequence memory on the DYNAP-SE2 model: a chain of point populations that holds one
trajectory point at a time and steps to the next on each `signal` spike (docs/memory.md). Two
designs (DESIGNS) of how a point starts; `gated` below, `ignition` at `ignition_memory`.

Point k is a population of `neurons` neurons, `mem[k·n .. (k+1)·n)`, all on the memory core:
- `hold`: all-to-all AMPA (τ ≈ 30 ms) inside the point keeps it firing once started, at the rate
  its refractory period (≈ 16 ms) caps;
- `next`: point k → point k+1 through NMDA, strong but voltage-gated (`DENM_NMREV_N`): it passes
  only into a membrane already above the gate, so alone it does nothing, however strong;
- `signal` (AMPA, every point, through `signal_relay`, which answers one or two comparator
  spikes with one: its own GABA quenches it): lifts every membrane above the NMDA gate, far below threshold
  alone; where `next` waits behind the gate (point k+1 of the active k) the neuron fires — an AND;
- `inhibit`: point k+1 shuts point k (GABA); `block`: point k holds point k+2 (GABA, τ ≈ 20 ms)
  so that the signal that starts k+1 cannot also start k+2 through k+1;
- `cue` (a host input burst; stray cue events do not) starts point 0; point k drives the
  reference relay of its point (`reference`, `reference_down` or `reference_stop`, cell c): the
  neurons that stand where the host's reference inputs stood.
"""

import json
from dataclasses import dataclass, field, replace

import numpy as np

from ..dynapse2 import limits
from ..io import write_json
from . import parameters
from .spec import Connection, Network, Population, all_to_all, compose
from .topologies import DIRECTION_INPUTS, WTA_CORE, check_positions

MEMORY_CORE = limits.CORES_PER_CHIP
"""The memory's (logical) core: the first of the chip after its joint's, whose network uses all four
(interpolator 0, comparators 1 and 2, input relays 3); placement packs memories onto shared cores."""
NEURONS_PER_POINT = 8
MODE_RELAYS = {1: DIRECTION_INPUTS["up"], -1: DIRECTION_INPUTS["down"], 0: DIRECTION_INPUTS["stop"]}
"""The reference relay a point drives, by its mode (+1 ahead up, −1 ahead down, 0 stop)."""
RELAYS = tuple(MODE_RELAYS[m] for m in sorted(MODE_RELAYS))
ROLES = ("hold", "next", "inhibit", "block", "relay")
"""The learned connections (hebbian_synapses), besides the fixed cue and signal ones."""

SYNAPSES = {"cue": ("AMPA", 0b0100, 1), "hold": ("AMPA", 0b0100, 2), "next": ("NMDA", 0b0001, 2),
            "inhibit": ("GABA", 0b1000, 1), "block": ("GABA", 0b0100, 1), "signal": ("AMPA", 0b0010, 4),
            "relay": ("NMDA", 0b0100, 2), "clock": ("AMPA", 0b0010, 1), "quench": ("GABA", 0b1000, 4),
            "trigger": ("AMPA", 0b1000, 1)}
"""Per role of a synapse: dendrite, weight mask, CAM entries. The core's base weights are W0 the
gated priming's, W1 the signal's, W2 the hold's (and the block's and the cue's), W3 a full one. The
cue's one W2 entry makes point 0 need several coincident cue events (docs/memory.md): the host's
burst of CUE_SPIKES starts it, a stray event does not."""

DESIGNS = ("gated", "ignition")
"""How a point starts: `gated`, through the NMDA gate of its own neurons (one neuron's noise event
can start it); `ignition`, when a population of start gates fires together (ignition_memory)."""
START_NEURONS = 16
"""Start gates per point of the `ignition` design."""
START_CORE = MEMORY_CORE + 1
"""The start gates' (logical) core: the memory chip's second."""
IGNITION_SYNAPSES = {"next": ("NMDA", 0b0100, 4), "kick": ("AMPA", 0b0010, 5), "ignite": ("AMPA", 0b0010, 2),
                     "hand_over": ("GABA", 0b1000, 2)}
"""The `ignition` design's own synapses (dendrite, weight mask, CAM entries): every neuron of point k
→ every start gate of point k+1 (`next`, NMDA, delayed ≈ 10 ms), `signal` → every start gate
(`kick`), a point's start gates → its neurons (`ignite`), a point's start gates → the next point's,
one to one (`hand_over`, GABA)."""
START_CORE_PARAMETERS = parameters.RELAY_CORE.with_values(
    SOIF_LEAK_N=(3, 50),  # a leaky membrane: the signal's kick opens the NMDA gate for a few ms only
    DENM_NMREV_N=(0, 4), DENM_EGAIN_P=(5, 200),  # NMDA gate ≈ 1.2 pA, above the resting membrane
    SYAM_W1_P=(5, 110),  # the kick: opens a primed gate, fires no unprimed one
    DEGA_ITAU_P=(1, 118), DEGA_IGAIN_P=(1, 180),  # hand-over GABA τ ≈ 10 ms
    SYPD_DLY0_P=(1, 200),  # `next` arrives ≈ 10 ms late: a point just started primes no gate the kick still holds open
)
"""The start gates' core: the input relay core's set (parameters.RELAY_CORE), less leaky, with the
design's NMDA gate, kick weight, hand-over GABA and delay (docs/memory.md, "The ignition design")."""

MEMORY_CORE_PARAMETERS = parameters.WTA_CORE.with_values(
    SOIF_REFR_N=(1, 60),  # refractory ≈ 16 ms: an active point fires ≤ ~60 Hz
    DEAM_ETAU_P=(1, 38),  # AMPA τ ≈ 30 ms: holds a point between its spikes
    DENM_ETAU_P=(1, 40), DENM_EGAIN_P=(3, 100), DENM_NMREV_N=(0, 10),  # NMDA gate ≈ 3.0 pA
    DEGA_ITAU_P=(1, 59), DEGA_IGAIN_P=(1, 180),  # GABA τ ≈ 20 ms
    SYAM_W0_P=(4, 40), SYAM_W1_P=(3, 150), SYAM_W2_P=(3, 220),
)
"""The memory core's biases: the WTA core's, with the memory's synapses. The signal weight W1 is
in the middle (geometric) of the range that steps exactly one point at CV 0: 45..130 of coarse 3."""
RELAY_CORE = WTA_CORE
"""The relays sit on the joint's WTA core: its fast refractory period lets them answer a robot
burst with a burst (the comparator's AND wants the reference's and the robot's at once)."""
RELAY_CORE_PARAMETERS = parameters.WTA_CORE.with_values(DENM_NMREV_N=(0, 2), DENM_EGAIN_P=(5, 60),
                                                       SYAM_W1_P=(4, 30), SYAM_W2_P=(5, 247))
"""The WTA core's set with an NMDA gate: the shifted WTA uses no NMDA, the relays' gated input does."""
RELAY_SOURCES = 2
"""Neurons of each point that drive its relay (CAM: a relay may serve half the points)."""
CUE_SPIKES = 10
"""The cue is one host burst, as the hardware protocol's."""
CUE_LEAD_S = 0.02
"""The host sends the robot's first position this long after the cue: point 0 fires its first
spike within 15 ms of the burst (median 10 ms, 40 instances at CV 0.2), and its relay answers only
a burst that comes while it is active."""
IGNITION_CUE_LEAD_S = 0.04
"""The same for the `ignition` design: its point 1's start gates are primed by point 0 only ≈ 10 ms
(the delay on `next`) after point 0 starts; with the gated design's lead the comparator's first
answer comes before they are, and the memory lags a point (J1 0, 3, 1, 2 at CV 0 reached 0, 0, 3, 1)."""


def cue_lead_s(memories) -> float:
    """How long after the cue the host sends the robot's first position to `memories` (s)."""
    return max(IGNITION_CUE_LEAD_S if m.design == "ignition" else CUE_LEAD_S for m in memories)


def check_points(points, coarse):
    """`points` as a tuple of coarse cells, or a one-line error."""
    check_positions(coarse, "coarse positions")
    pts = tuple(points)
    if not pts:
        raise ValueError("the trajectory to learn is empty; give at least one point, e.g. 0,3,1,2")
    for p in pts:
        if not isinstance(p, (int, np.integer)) or isinstance(p, bool) or not 0 <= p < coarse:
            raise ValueError(f"trajectory point {p!r} is not a coarse cell 0..{coarse - 1}; give cell indices")
    return tuple(int(p) for p in pts)


def capacity(neurons=NEURONS_PER_POINT, design="gated") -> int:
    """Points one memory holds: a memory core's neurons less the signal relay, `neurons` per point
    (the reference relays sit on the WTA core); `ignition`: also its start core's, START_NEURONS per
    point after the first."""
    points = (limits.NEURONS_PER_CORE - 1) // neurons
    return min(points, limits.NEURONS_PER_CORE // START_NEURONS + 1) if design == "ignition" else points


def check_size(n_points, neurons, design="gated"):
    if design not in DESIGNS:
        raise ValueError(f"memory design {design!r}: use {' or '.join(DESIGNS)}")
    if not isinstance(neurons, int) or isinstance(neurons, bool) or neurons < 2:
        raise ValueError(f"neurons per point {neurons!r} must be an integer ≥ 2 (a point holds itself by recurrence)")
    if design == "ignition" and n_points < 2:
        raise ValueError("an ignition memory starts each point after the first from its start gates: give at least "
                         "two points")
    k_max = capacity(neurons, design)
    if n_points > k_max:
        why = (f"{START_NEURONS} start gates a point after the first on one core" if design == "ignition" else
               f"{neurons} neurons a point on one core")
        raise ValueError(f"{n_points} points do not fit a memory of the {design} design ({why} of "
                         f"{limits.NEURONS_PER_CORE} neurons): at most {k_max} points; use fewer points"
                         + ("" if design == "ignition" else " or neurons per point"))


def hebbian_synapses(points, modes, coarse, neurons=NEURONS_PER_POINT) -> dict:
    """One-shot Hebbian learning from one presentation of the trajectory `points` (coarse cells)
    with `modes` (+1/−1/0 per point, JointTask.modes). During the demonstration point k's neurons
    and its relay (mode, cell) are active in step k; a binary synapse (a CAM entry) is written
    from pre to post where both were active in one step (`hold`, `relay`), pre one step before
    post (`next`), and — anti-Hebbian, inhibitory — post one step before pre (`inhibit`) and pre
    two steps before post (`block`). Returns role → (pre, post) pairs (post indexes the relays as
    mode·C + cell for `relay`)."""
    pts = check_points(points, coarse)
    if len(modes) != len(pts) or any(m not in MODE_RELAYS for m in modes):
        raise ValueError(f"modes {list(modes)} must give +1, -1 or 0 for each of the {len(pts)} points")
    check_size(len(pts), neurons)
    x = np.kron(np.eye(len(pts), dtype=np.int64), np.ones((1, neurons), np.int64))  # (steps, neurons)
    r = np.zeros((len(pts), len(RELAYS) * coarse), np.int64)
    r[np.arange(len(pts)), [RELAYS.index(MODE_RELAYS[m]) * coarse + c for c, m in zip(pts, modes)]] = 1
    hold = x.T @ x
    np.fill_diagonal(hold, 0)
    drivers = x * (np.arange(x.shape[1]) % neurons < RELAY_SOURCES)
    weights = {"hold": hold, "next": x[:-1].T @ x[1:], "inhibit": x[1:].T @ x[:-1], "block": x[:-2].T @ x[2:],
               "relay": drivers.T @ r}
    return {role: np.argwhere(w > 0) for role, w in weights.items()}


RULE = ("one-shot Hebbian: one presentation, binary CAM entries between co-active (hold, relay), "
        "successive (next) and, inhibitory, reversed (inhibit) and second-next (block) point populations")
"""Why not triplet STDP (the authors' on DYNAP-SE1 learning hardware): DYNAP-SE2 has no on-chip
learning, the host writes the CAM, and a CAM entry is present or not — so the rule's outcome is
binary anyway, and one presentation of a trajectory suffices to write it."""
KIND = "spikearm.memory"
"""A memory file's `kind`."""
LEARN = "spikearm memory learn"
"""The command that writes a memory file."""


@dataclass(frozen=True)
class Memory:
    """A learned trajectory memory of one joint: its points (coarse cells) and modes, the cells
    it was learned for, neurons per point, the learned synapses (role → (pre, post) pairs), where
    the demonstration came from, the joint's name and range (deg). loop.task makes one from a
    JointTask (learn_memory) and the JointTask it recalls (memory_task)."""

    points: tuple
    modes: tuple
    coarse: int
    fine: int
    neurons: int = NEURONS_PER_POINT
    synapses: dict = field(default_factory=dict)
    source: str = "points"
    joint: str = "J1"
    range_deg: tuple = None
    design: str = "gated"

    def network(self) -> Network:
        build = ignition_memory if self.design == "ignition" else sequence_memory
        return build(self.synapses, len(self.points), self.coarse, self.fine, self.neurons)

    def to_dict(self) -> dict:
        return {"kind": KIND, "joint": self.joint, "range_deg": list(self.range_deg), "points": list(self.points),
                "modes": list(self.modes),
                "coarse": self.coarse, "fine": self.fine, "neurons_per_point": self.neurons, "design": self.design,
                "rule": RULE, "source": self.source,
                "synapses": {role: np.asarray(p).tolist() for role, p in self.synapses.items()}}

    def save(self, path) -> None:
        write_json(path, self.to_dict())

    @staticmethod
    def load(path) -> "Memory":
        try:
            with open(path) as f:
                d = json.load(f)
        except FileNotFoundError:
            raise ValueError(f"memory file {str(path)!r} does not exist; make one with `{LEARN}`") from None
        except json.JSONDecodeError as err:
            raise ValueError(f"memory file {str(path)!r} is not JSON ({err.msg}); make one with `{LEARN}`") from None
        if not isinstance(d, dict) or d.get("kind") != KIND:
            raise ValueError(f"{path}: not a spikearm memory (kind {KIND!r}); make one with `{LEARN}`")
        try:
            syn = {role: np.asarray(d["synapses"][role], np.int64).reshape(-1, 2) for role in ROLES}
            design = d.get("design", "gated")  # files before the ignition design
            check_size(len(d["points"]), int(d["neurons_per_point"]), design)
            return Memory(tuple(d["points"]), tuple(d["modes"]), int(d["coarse"]), int(d["fine"]),
                          int(d["neurons_per_point"]), syn, d["source"], d["joint"], tuple(d["range_deg"]), design)
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"{path}: a damaged memory file ({err}); learn it again with `{LEARN}`") from None


def _conn(role, source, target, pairs, table=None, **kw):
    dendrite, mask, repeat = (table or SYNAPSES)[role]
    return Connection(source, target, dendrite, pairs, weight_mask=mask, repeat=repeat, **kw)


def relay_pairs(synapses, coarse) -> dict:
    """The learned `relay` synapses by reference relay: name → (memory neuron, cell) pairs (maybe none)."""
    relay = np.asarray(synapses["relay"]).reshape(-1, 2)
    return {name: np.stack([relay[mine, 0], relay[mine, 1] % coarse], 1)
            for k, name in enumerate(RELAYS) for mine in [relay[:, 1] // coarse == k]}


def _relays(synapses, coarse, fine) -> list:
    """The reference relays' connections: each point's `relay` synapses and the robot bursts' clock."""
    conns = []
    for name, pairs in relay_pairs(synapses, coarse).items():
        if len(pairs):
            conns.append(_conn("relay", "mem", name, pairs))
        conns.append(_conn("clock", "robot_fine", name, all_to_all(fine, coarse)))
    return conns


def _populations(n_points, coarse, fine, neurons, core, relay_core, own) -> list:
    """Populations both designs have — cue, signal, robot_fine (virtual), mem — then the design's
    `own`, then the reference relays."""
    return ([Population("cue", 1, virtual=True), Population("signal", 1, virtual=True),
             Population("robot_fine", fine, virtual=True), Population("mem", n_points * neurons, core), *own]
            + [Population(name, coarse, relay_core) for name in RELAYS])


def sequence_memory(synapses, n_points, coarse, fine, neurons=NEURONS_PER_POINT, *, core=MEMORY_CORE,
                    core_parameters=MEMORY_CORE_PARAMETERS, relay_core=RELAY_CORE,
                    relay_parameters=RELAY_CORE_PARAMETERS):
    """The `gated` memory network of `n_points` learned `synapses` (hebbian_synapses): inputs `cue[1]`,
    `signal[1]` and `robot_fine[fine]` (virtual), the population `mem` (points × neurons) on `core` and the
    three reference relays of `coarse` cells on `relay_core`. A relay fires when a robot burst
    (`clock`, any fine cell) opens the NMDA gate its active point's `relay` synapses wait behind."""
    check_size(n_points, neurons)
    n = n_points * neurons
    pops = _populations(n_points, coarse, fine, neurons, core, relay_core, [Population("signal_relay", 1, core)])
    conns = [_conn("cue", "cue", "mem", np.stack([np.zeros(neurons, np.int64), np.arange(neurons)], 1)),
             _conn("trigger", "signal", "signal_relay", [[0, 0]]),
             _conn("quench", "signal_relay", "signal_relay", [[0, 0]]),
             _conn("signal", "signal_relay", "mem", all_to_all(1, n))]
    conns += [_conn(role, "mem", "mem", synapses[role]) for role in ROLES[:-1] if len(synapses[role])]
    return Network(pops, conns + _relays(synapses, coarse, fine), {core: core_parameters, relay_core: relay_parameters})


def ignition_memory(synapses, n_points, coarse, fine, neurons=NEURONS_PER_POINT):
    """The `ignition` memory network of `n_points` learned `synapses`: `sequence_memory`'s points, hold,
    inhibit and relays, but a point k+1 starts when its START_NEURONS start gates (`start`, on
    START_CORE; gate j of point k+1 is start[(k)·START_NEURONS + j]) fire together. A start gate fires
    when the signal's kick opens the NMDA gate its point's predecessor waits behind (`next`, from the
    learned successions); one gate's spikes do not start a point, most of its gates' do — so one noise
    event on a memory neuron, or one stray signal event, starts none (docs/memory.md)."""
    check_size(n_points, neurons, "ignition")
    g = START_NEURONS
    pops = _populations(n_points, coarse, fine, neurons, MEMORY_CORE, RELAY_CORE,
                        [Population("start", (n_points - 1) * g, START_CORE)])
    succession = np.unique(np.asarray(synapses["next"]).reshape(-1, 2) // neurons, axis=0)  # (point k, point k+1)
    gates = lambda b: (b - 1) * g + np.arange(g)  # noqa: E731 (the start gates of point b ≥ 1)
    cells = lambda a: a * neurons + np.arange(neurons)  # noqa: E731 (the neurons of point a)
    nxt = [(i, s) for a, b in succession for i in cells(a) for s in gates(b)]
    ignite = [(s, i) for b in range(1, n_points) for s in gates(b) for i in cells(b)]
    hand = [(s, t) for a, b in succession if a >= 1 for s, t in zip(gates(a), gates(b))]
    conns = [_conn("cue", "cue", "mem", np.stack([np.zeros(neurons, np.int64), np.arange(neurons)], 1)),
             _conn("kick", "signal", "start", all_to_all(1, (n_points - 1) * g), IGNITION_SYNAPSES),
             _conn("next", "mem", "start", nxt, IGNITION_SYNAPSES, precise_delay=True),
             _conn("ignite", "start", "mem", ignite, IGNITION_SYNAPSES)]
    if hand:
        conns.append(_conn("hand_over", "start", "start", hand, IGNITION_SYNAPSES))
    conns += [_conn(role, "mem", "mem", synapses[role]) for role in ("hold", "inhibit") if len(synapses[role])]
    return Network(pops, conns + _relays(synapses, coarse, fine),
                   {MEMORY_CORE: MEMORY_CORE_PARAMETERS, RELAY_CORE: RELAY_CORE_PARAMETERS,
                    START_CORE: START_CORE_PARAMETERS})


def attach(joint, memory) -> Network:
    """A joint's network (network.topologies.joint_network) with `memory` driving its reference inputs: the
    memory's relays take the place of the joint's virtual `reference*` inputs, the joint's relays of
    those (which need a host burst's coincident events) move to the WTA core, where the memory
    relays' bursts drive them spike by spike, and the memory's `signal` input is the joint's
    `signal` neuron."""
    taken = set(RELAYS) | {"signal", "robot_fine"}
    fed = {c.target for c in joint.connections if c.source in RELAYS}  # the joint's input relays
    pops = [replace(p, core=RELAY_CORE) if p.name in fed else p for p in joint.populations if p.name not in RELAYS]
    pops += [p for p in memory.populations if p.name not in ("signal", "robot_fine")]
    missing = taken - {p.name for p in joint.populations}
    if missing:
        raise ValueError(f"the joint's network has no {', '.join(sorted(missing))}: a memory drives the "
                         f"bidirectional interpolator of a closed-loop joint (network.topologies.joint_network)")
    return Network(pops, joint.connections + memory.connections,
                   {**joint.core_parameters, **memory.core_parameters})


def with_memories(joint_networks, memory_networks) -> Network:
    """Joints' networks each with its memory attached (`attach`), `jK.` names: joint k on logical
    chip 2k, its memory on chip 2k + 1 (placement packs them onto a board)."""
    nets = [attach(j, m) for j, m in zip(joint_networks, memory_networks)]
    if len(nets) > 1:
        return compose({f"j{k}": net for k, net in enumerate(nets)}, 2 * limits.CORES_PER_CHIP)
    return nets[0]
