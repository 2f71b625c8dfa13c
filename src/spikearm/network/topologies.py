"""Builders of the paper's networks (the authors' DYNAP-SE2 topology). Each returns a spec."""

import math
from dataclasses import replace

import numpy as np

from ..dynapse2 import limits
from ..dynapse2.table import table
from . import parameters
from .redundancy import check_redundancy, voted
from .spec import Connection, Network, Population, all_to_all, compose, one_to_one
from .trims import bits_of, find, lowest_bits, trimmed

REPEAT = parameters.ENTRIES
"""CAM entries of a full-strength synapse at the fewest (every weight bit set); `fit_cam` spreads it
over more where the CAM has room. The authors used parameters.AUTHORS_REPEAT with their biases."""
SPREAD = (4, 2, 1)
"""A synapse's entries × m and its weight mask's bits ÷ m, largest first: the core's four base
weights are equal, so its strength stays and its mismatch averages over m times more entries."""


def fit_cam(network):
    """`network` with each connection spread over as many CAM entries as each of its target
    neurons has room for (SPREAD); where even the fewest do not fit, placement refuses it."""
    chip = table(network)
    base = chip.cam_entries()
    room = np.ones(chip.n_neurons, np.int64)  # per neuron, the largest m all its synapses can take
    for m in SPREAD[::-1]:
        room[base * m <= limits.CAM_ENTRIES_PER_NEURON] = m
    conns = []
    for c in network.connections:
        targets = c.pairs[:, 1] + chip.neuron_slices[c.target].start
        bits = bin(c.weight_mask).count("1")
        m = next(m for m in SPREAD if bits % m == 0 and (not len(targets) or room[targets].min() >= m))
        conns.append(replace(c, repeat=c.repeat * m, weight_mask=lowest_bits(c.weight_mask, bits // m)))
    return Network(network.populations, conns, network.core_parameters)

BOUNDARIES = ("wrap", "clamp")
WTA_CORE, FINE_CORE, COMPARATOR_CORE = 0, 1, 2
"""The authors' core layout."""
RELAY_CORE = 3
"""The closed loop's input relays (its outer ring), on the chip's fourth core."""


def check_positions(n, what="positions"):
    if not isinstance(n, int) or isinstance(n, bool) or n < 2:
        raise ValueError(f"{what} = {n!r}: need an integer ≥ 2 (one one-hot neuron per position)")


def check_offset(positions, offset, boundary):
    if boundary not in BOUNDARIES:
        raise ValueError(f"boundary {boundary!r} is unknown; use one of {', '.join(BOUNDARIES)}")
    if not isinstance(offset, int) or isinstance(offset, bool):
        raise ValueError(f"offset {offset!r} must be an integer number of positions")
    limit = positions - 1 if boundary == "wrap" else positions - 2
    if abs(offset) > limit:
        fix = ("a wrapping ring repeats itself after N positions" if boundary == "wrap"
               else "with clamping a larger shift sends every input to the end position")
        raise ValueError(
            f"offset {offset} does not fit {positions} positions with boundary={boundary}: "
            f"|offset| must be ≤ {limit} ({fix}); use a smaller offset or more positions"
        )


def shift_targets(positions, offset, boundary):
    """The inner-ring index each outer-ring index drives: (i + offset) mod N, or clamped."""
    i = np.arange(positions) + offset
    return i % positions if boundary == "wrap" else np.clip(i, 0, positions - 1)


def shifted_wta(positions, offset=1, boundary="wrap", *, core=WTA_CORE,
                core_parameters=parameters.WTA_CORE, repeat=None, reference="reference"):
    """Shifted winner-take-all: `reference[i]` → `outR[i]` → `inR[shift(i)]`, inR all-to-all SHUNT.

    `repeat`: CAM entries per synapse; None spreads REPEAT over the CAM's room (`fit_cam`)."""
    check_positions(positions)
    check_offset(positions, offset, boundary)
    pops, conns = _wta_parts(positions, offset, boundary, core, repeat or REPEAT, reference)
    return _entries(Network([Population(reference, positions, virtual=True), *pops], conns, {core: core_parameters}),
                    repeat)


def _entries(network, repeat):
    """The network as built (a given `repeat`) or spread over the CAM's room (None)."""
    return fit_cam(network) if repeat is None else network


def _wta_parts(positions, offset, boundary, core, repeat, reference, rings=None, outer_core=None):
    """Outer ring → one inner WTA ring, inR all-to-all SHUNT (the outer ring on `outer_core` if given).

    Without `rings`: `reference[i]` → `outR[i]` → `inR[shift(i)]`. With `rings` = {input: shift}
    (several reference inputs): one outer ring, `input[i]` → `outR[shift(i)]` → `inR[same]`, so an
    inner neuron's CAM holds one excitatory synapse whatever the number of inputs."""
    same = one_to_one(positions)
    outer = lambda shift: np.stack([np.arange(positions), shift_targets(positions, shift, boundary)], 1)  # noqa: E731
    if rings is None:
        conns = [Connection(reference, "outR", "AMPA", same, repeat=repeat),
                 Connection("outR", "inR", "AMPA", outer(offset), repeat=repeat)]
    else:
        conns = [Connection(source, "outR", "AMPA", outer(shift), repeat=repeat) for source, shift in rings.items()]
        conns.append(Connection("outR", "inR", "AMPA", same, repeat=repeat))
    pops = [Population("outR", positions, core if outer_core is None else outer_core),
            Population("inR", positions, core)]
    conns.append(Connection("inR", "inR", "SHUNT", all_to_all(positions, positions, exclude_self=True), repeat=repeat))
    return pops, conns


def _and_unit(names, a, b, a_to_inh, b_to_inh, pairs_a, pairs_b, n, core, repeat):
    """AND units out[i] = a ∧ b: two relays (NMDA) and a local inhibitor (GABA + SHUNT kick).

    `names` = (relay of a, relay of b, local inhibitor, output), each a population of `n`.
    """
    relay_a, relay_b, inh, out = names
    pops = [Population(name, n, core) for name in names]
    same = one_to_one(n)
    conns = [
        Connection(a, relay_a, "NMDA", pairs_a, repeat=repeat),
        Connection(a, inh, a_to_inh, pairs_a, repeat=repeat),
        Connection(b, relay_b, "NMDA", pairs_b, repeat=repeat),
        Connection(b, inh, b_to_inh, pairs_b, repeat=repeat),
        Connection(relay_a, out, "NMDA", same, repeat=repeat),
        Connection(relay_b, out, "NMDA", same, repeat=repeat),
        Connection(inh, out, "GABA", same, repeat=repeat, precise_delay=True),
        _kick(inh, out, same, repeat),
    ]
    return pops, conns


def _kick(inh, out, pairs, repeat):
    """The AND's SHUNT onset kick: the authors' `repeat` entries × 0b0001; with the deployed sets
    (comparator SHUNT gain as the authors', parameters.COMPARATOR_SHUNT) ENTRIES full entries."""
    if repeat == REPEAT:
        return Connection(inh, out, "SHUNT", pairs, repeat=REPEAT)
    return Connection(inh, out, "SHUNT", pairs, weight_mask=0b0001, repeat=repeat)


def _coarse_parts(positions, core, repeat, robot, reference, robot_to_inhibitor):
    same = one_to_one(positions)
    return _and_unit(("cmprobp", "cmprefp", "linh", "cmpout"), robot, reference, robot_to_inhibitor, "AMPA",
                     same, same, positions, core, repeat)


def comparator(positions, *, core=COMPARATOR_CORE, core_parameters=parameters.COMPARATOR_CORE,
               repeat=None):
    """Coarse comparator: `cmpout[i]` fires when `robot[i]` and `reference[i]` are both active.

    As the authors ran it alone (their comparator script, the shared recording): both inputs
    drive the local inhibitor through AMPA. In their full network the robot's goes through NMDA
    (`interpolator`)."""
    check_positions(positions)
    pops, conns = _coarse_parts(positions, core, repeat or REPEAT, "robot", "reference", "AMPA")
    inputs = [Population("robot", positions, virtual=True), Population("reference", positions, virtual=True)]
    return _entries(Network(inputs + pops, conns, {core: core_parameters}), repeat)


def default_fine_threshold(fine):
    """The paper's static fine threshold f* = ceil(F/2) − 1."""
    return math.ceil(fine / 2) - 1


def check_fine_threshold(fine, fine_threshold=None):
    """The fine threshold f* to use (the default for None), or a clear error."""
    if fine_threshold is None:
        return default_fine_threshold(fine)
    if not isinstance(fine_threshold, int) or not 0 <= fine_threshold < fine:
        raise ValueError(
            f"fine threshold {fine_threshold!r} is out of range: it must be an integer in "
            f"0..{fine - 1} (one of the {fine} fine positions); the default is ceil(F/2)-1 = "
            f"{default_fine_threshold(fine)}"
        )
    return fine_threshold


COMPARATORS = ("cmprobp", "cmprefp", "linh", "cmpout", "out_inA", "out_inB", "out_cmpA", "out_cmpB", "out_linh",
               "signal")
"""The coarse comparator's and the output's AND units: where mismatch breaks the loop, an AND firing
on one input (the output's on the fine comparator alone, a coarse one on the robot alone), so
`signal` requests a point before the joint is there."""
VOTED = ("cmpout", "signal")
"""The redundant AND units read out by a vote: the coarse comparator's outputs and `signal`."""
VOTE_REPEAT = 8
"""CAM entries of each copy's synapse onto its unit's vote."""

DIRECTION_INPUTS = {"up": "reference", "down": "reference_down", "stop": "reference_stop"}
"""Bidirectional interpolator: the input population the trajectory source drives per segment."""


def _fine_parts(coarse, fine, fine_threshold, bidirectional, cores, relay, repeat):
    """The fine comparator `fine`: fires when `robot_fine` reaches the threshold (or, bidirectional,
    its mirror F−1−f*), through relays `fineR` if `relay` = (core, parameters) is given, and on
    any fine cell through `stop` while `reference_stop` is driven. `cores` = (WTA core, fine core)."""
    wta_core, fine_core = cores
    # with relays the fine comparator, which has AMPA inputs only (where the fine core's set is the
    # WTA core's), joins the WTA core, and the joint keeps to a chip's four cores
    fine_pops = [Population("fine", 1, fine_core if relay is None else wta_core)]
    thresholds = sorted({fine_threshold, fine - 1 - fine_threshold} if bidirectional else {fine_threshold})
    if relay is None:
        fine_conns = [Connection("robot_fine", "fine", "AMPA", [[f, 0] for f in thresholds], repeat=repeat)]
    else:  # the thresholds reach the fine comparator through relays
        fine_pops.append(Population("fineR", len(thresholds), relay[0]))
        fine_conns = [Connection("robot_fine", "fineR", "AMPA", [[f, k] for k, f in enumerate(thresholds)],
                                 repeat=repeat),
                      Connection("fineR", "fine", "AMPA", all_to_all(len(thresholds), 1), repeat=repeat)]
    if bidirectional:  # a stop point is reached anywhere in its cell: `stop` meets the fine comparator
        fine_pops.append(Population("stop", 1, fine_core if relay is None else relay[0]))
        fine_conns += [Connection(DIRECTION_INPUTS["stop"], "stop", "AMPA", all_to_all(coarse, 1), repeat=repeat),
                       Connection("stop", "fine", "AMPA", [[0, 0]], repeat=repeat)]
    return fine_pops, fine_conns


def interpolator(coarse=4, fine=4, offset=1, fine_threshold=None, boundary="wrap", *,
                 bidirectional=False, cores=(WTA_CORE, FINE_CORE, COMPARATOR_CORE), repeat=None,
                 core_parameters=(parameters.WTA_CORE, parameters.FINE_COMPARATOR_CORE,
                                  parameters.COMPARATOR_CORE), relay=None, redundancy=1):
    """The full network of one joint: shifted WTA + coarse, fine and output comparators.

    Inputs: `reference[C]`, `robot_coarse[C]`, `robot_fine[F]`. Outputs: `inR[C]` (the
    interpolated reference) and `signal` (reference reached: send the next one).

    `bidirectional=True` (for closed-loop joints with end stops) adds the inputs
    `reference_down` (shift −offset) and `reference_stop` (no shift: turning and last points);
    the three drive one outer ring, each at its own shift (`outR[j]` is then the commanded cell j),
    and the comparator; the fine comparator then also fires on F−1−f*, the threshold as met when
    moving down, and on any fine cell while `reference_stop` is driven (through the relay `stop`):
    a turning or last point is reached once the robot is in its coarse cell.

    `relay` = (core, parameters): the outer ring, a relay `refR` per cell between the reference
    inputs and the comparator, relays `fineR` between the fine thresholds and the fine comparator
    and `stop`, on a core of their own (parameters.RELAY_CORE: a relay needs a burst, so stray
    input events reach neither the WTA nor the comparators).

    `redundancy` k > 1 (with `relay`): the AND units (COMPARATORS) made of k copies wired
    all-to-all, `signal` then the relay core's vote over the copies (network.redundancy.voted).
    """
    check_positions(coarse, "coarse positions")
    check_positions(fine, "fine positions")
    check_offset(coarse, offset, boundary)
    fine_threshold = check_fine_threshold(fine, fine_threshold)
    wta_core, fine_core, cmp_core = cores
    given, repeat = repeat, repeat or REPEAT
    refs = list(DIRECTION_INPUTS.values()) if bidirectional else ["reference"]
    inputs = [Population(r, coarse, virtual=True) for r in refs]
    inputs += [Population("robot_coarse", coarse, virtual=True), Population("robot_fine", fine, virtual=True)]
    rings = dict(zip(refs, (offset, -offset, 0))) if bidirectional else None
    wta_pops, wta_conns = _wta_parts(coarse, offset, boundary, wta_core, repeat, "reference", rings,
                                     None if relay is None else relay[0])
    if relay is None:
        cmp_pops, cmp_conns = _coarse_parts(coarse, cmp_core, repeat, "robot_coarse", "reference", "NMDA")
        # the other reference inputs reach the comparator exactly as `reference` does
        cmp_conns += [replace(c, source=r) for r in refs[1:] for c in cmp_conns if c.source == "reference"]
    else:  # every reference input reaches the comparator through one relay per cell, as the WTA's
        cmp_pops, cmp_conns = _coarse_parts(coarse, cmp_core, repeat, "robot_coarse", "refR", "NMDA")
        cmp_pops.append(Population("refR", coarse, relay[0]))
        cmp_conns += [Connection(r, "refR", "AMPA", one_to_one(coarse), repeat=repeat) for r in refs]
    fine_pops, fine_conns = _fine_parts(coarse, fine, fine_threshold, bidirectional, (wta_core, fine_core), relay,
                                        repeat)
    out_pops, out_conns = _output_parts(coarse, cmp_core, repeat)
    params = dict(zip(cores, core_parameters))
    if relay is not None:
        params[relay[0]] = relay[1]
    net = Network(inputs + wta_pops + cmp_pops + fine_pops + out_pops, wta_conns + cmp_conns + fine_conns + out_conns,
                  params)
    if check_redundancy(redundancy) > 1:
        if relay is None:
            raise ValueError(f"redundancy {redundancy} needs the relay core, where `signal` votes over the copies")
        net = voted(net, redundancy, COMPARATORS, VOTED, relay[0], VOTE_REPEAT)
    return _entries(net, given)


def _output_parts(coarse, core, repeat):
    """The output comparator: gate relays of the coarse match (any `cmpout`) and of `fine`, and the
    AND unit of the two, `signal`."""
    gate_pops = [Population("out_inA", 1, core), Population("out_inB", 1, core)]
    gate_conns = [Connection("cmpout", "out_inA", "NMDA", all_to_all(coarse, 1), repeat=repeat),
                  Connection("fine", "out_inB", "NMDA", [[0, 0]], repeat=repeat)]
    one = [[0, 0]]
    out_pops, out_conns = _and_unit(("out_cmpA", "out_cmpB", "out_linh", "signal"), "out_inA",
                                    "out_inB", "AMPA", "AMPA", one, one, 1, core, repeat)
    return gate_pops + out_pops, gate_conns + out_conns


KICKS = (("linh", "cmpout"), ("out_linh", "signal"))
"""The AND units' SHUNT onset kicks (inhibitor → output) a chip calibration trims: those of the
coarse units cmpout[0..C-1], then `signal`'s."""


def kick_bits(network) -> tuple:
    """Each AND unit's kick in weight bits (network.trims), coarse units then `signal`."""
    return tuple(bits_of(find(network, inh, out, "SHUNT")) for inh, out in KICKS
                 for _ in range(network.population(out).size))


def with_kicks(network, bits) -> Network:
    """`network` with each AND unit's kick of `bits` weight bits (as kick_bits orders them)."""
    bits = tuple(bits)
    n = network.population("cmpout").size
    if len(bits) != n + 1:
        raise ValueError(f"kick bits {list(bits)!r}: give {n + 1} values, one per coarse AND unit and one for signal")
    network = trimmed(network, *KICKS[0], "SHUNT", bits[:n])
    return trimmed(network, *KICKS[1], "SHUNT", bits[n:])


def joint_network(coarse, fine, offset, fine_threshold=None, comparator_shunt_gain=None, redundancy=1,
                  kick_bits=None):
    """One closed-loop joint's network: the bidirectional interpolator with end-stop clamp and stop
    input, its outer ring on the leaky relay core (a stray input event does not reach the WTA), on
    the deployed per-core sets (the comparator's SHUNT gain `DESC_IGAIN_P` replaced if given; with
    `redundancy` k > 1 copies per AND unit, parameters.REDUNDANT_SHUNT_GAIN[k] if not, and its
    refractory period parameters.REDUNDANT_REFRACTORY); `kick_bits`
    (one neuron per unit): each AND unit's kick as a chip calibration sets it (with_kicks)."""
    comparator = parameters.COMPARATOR_CORE
    if check_redundancy(redundancy) > 1:
        comparator = comparator.with_values(SOIF_REFR_N=parameters.REDUNDANT_REFRACTORY)
        if comparator_shunt_gain is None:
            comparator_shunt_gain = parameters.REDUNDANT_SHUNT_GAIN[redundancy]
    if comparator_shunt_gain is not None:
        comparator = comparator.with_values(DESC_IGAIN_P=comparator_shunt_gain)
    net = interpolator(coarse, fine, offset, fine_threshold, boundary="clamp", bidirectional=True,
                       core_parameters=(parameters.WTA_CORE, parameters.FINE_COMPARATOR_CORE, comparator),
                       relay=(RELAY_CORE, parameters.RELAY_CORE), redundancy=redundancy)
    if kick_bits is None:
        return net
    if redundancy != 1:
        raise ValueError(f"kick bits are per AND neuron of the paper's network: redundancy {redundancy} has "
                         f"{redundancy} copies per unit; use redundancy 1")
    return with_kicks(net, kick_bits)


def joints(networks):
    """Several joints' networks, each on its own cores — joint k on (logical) chip k, keeping
    the paper's core layout there — with names `jK.name`. Placement packs them onto a board."""
    return compose({f"j{k}": net for k, net in enumerate(networks)}, core_stride=limits.CORES_PER_CHIP)
