"""The trajectory memory's experiments: the points a demonstration gives (network.memory.Memory
learns them, loop.task.learn_memory), recall on a chip instance, and its robustness to Poisson
noise and device mismatch (docs/memory.md)."""

import json
from dataclasses import dataclass, replace

import numpy as np

from ..chip.instance import from_spec
from ..dynapse2 import mismatch
from ..dynapse2.table import check_cam, table
from ..engine import Simulator
from ..engine.inputs import burst, poisson
from ..engine.simulator import DEFAULT_DT_S
from ..loop.metrics import stop_angles_deg
from ..loop.task import JointTask, learn_memory
from ..network import memory as memory_network
from ..network.memory import Memory
from ..network.spec import Connection, Network, Population
from ..platforms import pynn, pynn_memory
from ..robot import joints as J
from ..scorbot.logs import COUNTER_COLUMNS, counts_to_deg, read_log
from ..words import count

SIGNAL_PERIOD_S = 0.3
"""Recall on its own: one `signal` burst this often (the loop's point time is 0.2–0.3 s)."""
SIGNAL_SPIKES, SIGNAL_INTERVAL_S = 2, 0.8e-3
"""The comparator's `signal` as the closed loop sees it: two spikes 0.8 ms apart per reach."""
NOISE_TARGETS = ("cue", "memory", "signal")
NOISE_RATES_HZ = (0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 10.0)
"""Poisson noise rates (Hz), 0 the baseline: per cue or signal channel, or per memory neuron
(through a signal-strength AMPA synapse). The others are the rates the authors ran in recall
(their noise_analysis.py: 0.5–10 Hz on their memory's cue and context inputs)."""
PATH_LENGTHS = (4, 8, 16)


def demonstrated_points(task, t_s, angle_deg) -> tuple:
    """The points a recorded motion (times s, angles deg) demonstrates in `task`'s cells: where it
    starts, each place it stops (loop.metrics.stop_angles_deg) and where it ends, repeats merged."""
    t_s, angle_deg = np.asarray(t_s, float), np.asarray(angle_deg, float)
    if len(t_s) < 3 or len(t_s) != len(angle_deg) or not np.all(np.isfinite(angle_deg)):
        raise ValueError(f"a demonstration needs ≥ 3 finite samples of time and angle, has {len(angle_deg)}")
    angles = [angle_deg[0], *stop_angles_deg(t_s, angle_deg), angle_deg[-1]]
    cells = [task.cell_of_deg(a) for a in angles]
    return tuple(c for k, c in enumerate(cells) if k == 0 or c != cells[k - 1])


def points_from_run(path, joint) -> tuple:
    """The points a run's JSON (`spikearm run --json`) reached for `joint`, in order."""
    try:
        with open(path) as f:
            run = json.load(f)
        rows = [m for m in run["joints"] if m["joint"] == joint]
    except FileNotFoundError:
        raise ValueError(f"run file {str(path)!r} does not exist; write one with `spikearm run --json`") from None
    except (json.JSONDecodeError, KeyError, TypeError):
        raise ValueError(f"{path}: not a run's JSON (`spikearm run --json`): no joints with their reached "
                         f"points") from None
    if not rows or not rows[0]["reached"]:
        raise ValueError(f"{path}: joint {joint} reached no points there; learn from another run or give --trajectory")
    return tuple(int(c) for c in rows[0]["reached"])


def angles_from_counts(path, joint):
    """(times s, angles deg) of `joint` in a real arm's COUNT file (m1..m6, timestamp)."""
    data = read_log(path, COUNTER_COLUMNS, "counters (COUNT)")
    j = int(joint.name[1:]) - 1
    return data[:, 6] - data[0, 6], counts_to_deg(data[:, j], joint)


@dataclass(frozen=True)
class Recall:
    """One recall: per point the index of the signal burst after which it started (−1: never;
    0 the cue), and whether every point started in order, one per signal."""

    started_after: tuple
    hit: bool
    spikes: object = None
    chip: object = None


def recall_network(memory: Memory) -> Network:
    """The memory alone with a `noise` input: one channel per memory neuron, each through the synapse
    that starts its neuron (`gated`: the signal's; `ignition`: a start gate's into a point's neuron,
    the signal's kick into a start gate), `mem`'s neurons first."""
    net = memory.network()
    n = net.population("mem").size
    if memory.design == "ignition":
        targets = ((n, "mem", memory_network.IGNITION_SYNAPSES["ignite"]),
                   (net.population("start").size, "start", memory_network.IGNITION_SYNAPSES["kick"]))
    else:
        targets = ((n, "mem", memory_network.SYNAPSES["signal"]),)
    conns, start = list(net.connections), 0
    for size, target, (dendrite, mask, repeat) in targets:
        conns.append(Connection("noise", target, dendrite, np.stack([start + np.arange(size), np.arange(size)], 1),
                                mask, repeat))
        start += size
    return Network(list(net.populations) + [Population("noise", start, virtual=True)], conns, net.core_parameters)


def recall(memory: Memory, seed=0, mismatch_cv=0.2, noise_hz=None, dt_s=DEFAULT_DT_S, keep=False,
           chip=None) -> Recall:
    """Cue the memory, then one `signal` burst every SIGNAL_PERIOD_S per remaining point, with
    Poisson noise (`noise_hz`: NOISE_TARGETS → Hz) on a chip instance (`seed`, `mismatch_cv`)."""
    noise_hz = dict(noise_hz or {})
    for name, rate in noise_hz.items():
        if name not in NOISE_TARGETS or not (np.isfinite(rate) and rate >= 0):
            raise ValueError(f"noise {name}={rate!r}: give rates ≥ 0 Hz for {', '.join(NOISE_TARGETS)}")
    chip = chip or from_spec(recall_network(memory), seed, mismatch_cv)
    sim = Simulator(chip, dt_s)
    k = len(memory.points)
    t0 = 0.02
    edges = t0 + SIGNAL_PERIOD_S * np.arange(k)  # the cue, then each signal burst
    stop = edges[-1] + SIGNAL_PERIOD_S
    inp = burst(chip.channels("cue")[0], t0, memory_network.CUE_SPIKES, 0.0)
    for t in edges[1:]:
        inp = inp + burst(chip.channels("signal")[0], t, SIGNAL_SPIKES, SIGNAL_INTERVAL_S)
    rng = np.random.default_rng([seed, 7])
    for name, channels in (("cue", chip.channels("cue")), ("signal", chip.channels("signal")),
                           ("memory", chip.channels("noise"))):
        if noise_hz.get(name, 0) > 0:
            inp = inp + poisson(channels, noise_hz[name], 0.0, stop, rng)
    rec = sim.run(stop, inp)
    started = tuple(int(v) for v in started_after(rec, chip, memory, edges))
    hit = started == tuple(range(k))
    return Recall(started, hit, rec if keep else None, chip if keep else None)


ONSET_S = 0.05
"""A point has started when its population fires `neurons` spikes within this long (a stray
spike of one neuron, which noise can cause without recruiting the point, is no start)."""


def started_after(spikes, chip, memory, edges) -> np.ndarray:
    """Per point, the last of `edges` (times s) before its population started: its `neurons`-th
    spike within ONSET_S (−1: never)."""
    ids = chip.ids("mem")
    sel = (spikes.ids >= ids[0]) & (spikes.ids <= ids[-1])
    point = (spikes.ids[sel] - ids[0]) // memory.neurons
    t = spikes.times_s[sel]
    n = memory.neurons
    out = np.full(len(memory.points), -1)
    for k in range(len(memory.points)):
        mine = t[point == k]
        if len(mine) < n:
            continue
        onset = np.flatnonzero(mine[n - 1:] - mine[:len(mine) - n + 1] < ONSET_S)
        if onset.size:
            out[k] = np.searchsorted(edges, mine[onset[0] + n - 1], side="right") - 1
    return out


def path(k, coarse=4) -> tuple:
    """A test trajectory of `k` points over `coarse` cells (0, 1, .., C−1, C−2, .., 0, 1, ..)."""
    cycle = list(range(coarse)) + list(range(coarse - 2, 0, -1))
    return tuple(cycle[i % len(cycle)] for i in range(k))


def hit_rates(lengths=PATH_LENGTHS, instances=100, mismatch_cv=0.2, noise=None, seed0=0, coarse=4, fine=4,
              design="gated"):
    """Hit rate (every point, in order) per path length over `instances` chip instances of a memory of
    `design`; `noise` as recall's noise_hz. Returns {length: hit rate}."""
    out = {}
    for k in lengths:
        mem = learn_memory(JointTask(J.joint("J1"), path(k, coarse), coarse, fine), design=design)
        net = recall_network(mem)
        hits = [recall(mem, s, mismatch_cv, noise, chip=from_spec(net, s, mismatch_cv)).hit
                for s in range(seed0, seed0 + instances)]
        out[k] = float(np.mean(hits))
    return out


@dataclass(frozen=True)
class NoiseAnalysis:
    """Hit rates by noise target, rate (Hz) and path length; and at CV `mismatch_cv` alone."""

    rates_hz: tuple
    lengths: tuple
    instances: int
    mismatch_cv: float
    by_target: dict  # target → {rate: {length: hit rate}}
    design: str = "gated"

    def to_dict(self) -> dict:
        return {"rates_hz": list(self.rates_hz), "path_lengths": list(self.lengths), "instances": self.instances,
                "mismatch_cv": self.mismatch_cv, "design": self.design, "rule": memory_network.RULE,
                "hit_rate": {t: {str(r): {str(k): v for k, v in row.items()} for r, row in d.items()}
                             for t, d in self.by_target.items()}}

    def summary(self) -> str:
        """A line per noise target: the hit rates (%) per rate, one per path length."""
        return "\n".join(f"{target:>7s} noise: " + "; ".join(
            f"{r:g} Hz " + "/".join(f"{100 * v:.0f}" for v in row.values()) for r, row in by_rate.items())
            + f" % (lengths {'/'.join(map(str, self.lengths))})" for target, by_rate in self.by_target.items())


def noise_analysis(rates_hz=NOISE_RATES_HZ, lengths=PATH_LENGTHS, instances=20, mismatch_cv=0.2,
                   design="gated") -> NoiseAnalysis:
    """Recall hit rate of a memory of `design` against Poisson noise on each of NOISE_TARGETS, by path
    length, each point over `instances` chip instances at `mismatch_cv` (rate 0: mismatch alone)."""
    mismatch.check_cv(mismatch_cv)
    base = hit_rates(lengths, instances, mismatch_cv, design=design)
    by_target = {}
    for target in NOISE_TARGETS:
        by_target[target] = {r: (base if r == 0 else hit_rates(lengths, instances, mismatch_cv, {target: r},
                                                                 design=design)) for r in rates_hz}
    return NoiseAnalysis(tuple(rates_hz), tuple(lengths), instances, mismatch_cv, by_target, design)


@dataclass(frozen=True)
class RecallRates:
    """Recall hit rate without noise by mismatch CV and path length (`hit_rates` at each CV)."""

    lengths: tuple
    instances: int
    rates: dict  # CV → {length: hit rate}
    design: str = "gated"

    def to_dict(self) -> dict:
        return {"instances": self.instances, "design": self.design, "hit_rate": {
            f"{cv:g}": {str(k): v for k, v in row.items()} for cv, row in self.rates.items()}}

    def summary(self) -> str:
        """A line per (CV, path length): its hit rate (%)."""
        over = count(self.instances, "instance")
        return "\n".join(f"{k:3d} points: hit rate {100 * v:.1f} % over {over} at CV {cv:g}"
                         for cv, row in self.rates.items() for k, v in row.items())


def recall_rates(lengths=PATH_LENGTHS, instances=100, mismatch_cvs=(0.2,), design="gated") -> RecallRates:
    """`hit_rates` (no noise) of each path length at each of `mismatch_cvs`, a memory of `design`."""
    for cv in mismatch_cvs:
        mismatch.check_cv(cv)
    return RecallRates(tuple(lengths), instances, {cv: hit_rates(lengths, instances, cv, design=design)
                                                   for cv in mismatch_cvs}, design)


@dataclass(frozen=True)
class LearnedMemory:
    """A memory learned from a demonstration and written to `path`: its network's memory neurons and CAM entries."""

    memory: Memory
    path: str
    memory_neurons: int
    cam_entries: int
    start_gates: int = 0

    def to_dict(self) -> dict:
        """The memory file's content (Memory.to_dict)."""
        return self.memory.to_dict()

    def summary(self) -> str:
        m = self.memory
        return (f"wrote {self.path}: {m.joint} points {list(m.points)} (C={m.coarse}, F={m.fine}), {m.design} "
                f"design, {self.memory_neurons} memory neurons ({m.neurons} per point)"
                + (f" and {self.start_gates} start gates" if self.start_gates else "")
                + f", {self.cam_entries} CAM entries; "
                f"rule: {memory_network.RULE}")


def learn_demonstration(template, out, points=None, from_run=None, from_counts=None, neurons=None,
                        design="gated") -> LearnedMemory:
    """Learn the memory (of `design`) of one demonstration in `template`'s cells (a JointTask: joint,
    C, F, range) and write it to `out`: the `points` given (coarse cells), the points a run reached
    (`from_run`, its JSON), or those a real arm's recorded motion shows (`from_counts`, a COUNT
    file); the memory must fit the chip's CAM."""
    given = [name for name, v in (("--trajectory", points), ("--from-run", from_run), ("--from-counts", from_counts))
             if v]
    if len(given) != 1:
        raise ValueError(f"give exactly one demonstration (--trajectory 0,3,1,2, --from-run RUN.json or "
                         f"--from-counts COUNT.csv), not {len(given) or 'none'}")
    if from_run:
        points = points_from_run(from_run, template.joint.name)
    elif from_counts:
        points = demonstrated_points(template, *angles_from_counts(from_counts, template.joint))
    task = replace(template, points=tuple(points), start_deg=None)
    mem = learn_memory(task, neurons or memory_network.NEURONS_PER_POINT, source=given[0][2:], design=design)
    net = mem.network()
    check_cam(table(net))
    mem.save(out)
    gates = sum(p.size for p in net.populations if p.name == "start")
    return LearnedMemory(mem, str(out), net.population("mem").size, int(table(net).repeat.sum()), gates)


@dataclass(frozen=True)
class MemoryModel:
    """A memory's own PyNN model (platforms.pynn_memory) written to `path`, its runner beside it."""

    memory: Memory
    path: str
    runner: str
    neurons: int
    synapses: int

    def to_dict(self) -> dict:
        return {"path": self.path, "runner": self.runner, "joint": self.memory.joint,
                "points": list(self.memory.points), "neurons": self.neurons, "synapses": self.synapses}

    def summary(self) -> str:
        return (f"wrote {self.path} and its runner {self.runner}: {self.memory.joint}'s memory of points "
                f"{list(self.memory.points)} as a PyNN model, {count(self.neurons, 'neuron')}, "
                f"{count(self.synapses, 'synapse')}; in closed loop: spikearm run --memory MEMORY.json "
                f"--memory-chip pynn:nest")


def export_model(memory: Memory, out) -> MemoryModel:
    """Write `memory`'s PyNN model to `out` (JSON) and its runner beside it (platforms.pynn.write)."""
    model = pynn_memory.model(memory)
    runner = pynn.write(out, model)
    return MemoryModel(memory, str(out), str(runner), sum(p["size"] for p in model["populations"]),
                       sum(len(p["pre"]) for p in model["projections"]))
