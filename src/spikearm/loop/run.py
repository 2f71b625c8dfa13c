"""The entry point of a simulated closed loop: `run(tasks, controller)` checks its input, sets the
run up (chip, joints, coupling, memories), runs the controller's loop (controllers.py) and returns
the LoopResult."""

import functools
from typing import NamedTuple

import numpy as np

from ..chip.instance import from_spec
from ..dynapse2 import mismatch
from ..engine import Simulator, SpikeRecord
from ..engine.kernel import deliver
from ..engine.simulator import DEFAULT_DT_S
from ..network import memory
from ..network.spec import with_biases
from ..robot import model as M
from .controllers import (
    CONTROLLERS,
    SIGNALLED,
    STEPPED_PERIOD_S,
    BaselineRule,
    Clock,
    Joints,
    Policy,
    Traces,
    baseline_loop,
    lookahead_loop,
    snn_loop,
)
from .coupling import (
    Coupling,
    CouplingSteps,
    Flow,
    SpikeBuffer,
    Status,
    Wiring,
    new_flow,
    seed_faults,
    wiring,
)
from .faults import NO_FAULTS
from .metrics import RECORD_DT_S, STOP_MIN_S, measure
from .results import LoopResult, LoopSettings
from .task import Geometry, Trajectory, comparators, geometry, network, trajectory


class _Setup(NamedTuple):
    """What every controller's loop runs on: the clock, the joints, the tasks' geometry and
    trajectory, the coupling's steps, its state and the traces to fill."""

    clock: Clock
    joints: Joints
    geo: Geometry
    traj: Trajectory
    cs: CouplingSteps
    flow: Flow
    traces: Traces


def run(tasks, controller="snn", seed=0, mismatch_cv=mismatch.DEFAULT_CV, coupling=Coupling(), dt_s=DEFAULT_DT_S,
        max_s=None, faults=NO_FAULTS, memories=None, biases=(), ideal_chip=False, until_verdict=False) -> LoopResult:
    """Run `tasks` (JointTask per joint) in closed loop with `controller` (one of CONTROLLERS);
    `seed` and `mismatch_cv` make the chip instance (snn), `biases` replace some of its per-core
    biases (network.spec.with_biases), `max_s` bounds the run (s), `faults` are injected
    (loop.faults; a controller without a chip meets those off the AER link). `memories` (snn; one
    network.memory.Memory per joint, matched by joint name): each joint's references come from its
    memory on the chip, the host sends its cue. `ideal_chip` (snn) simulates a network beyond the
    chip's limits; the run's settings then say `"ideal_chip": true`. `until_verdict` (snn, no
    memories) stops the run once each joint's `completed` is decided (controllers.decided), the same
    verdict as the whole run's: a yield's runs."""
    tasks = _checked(tasks, controller)
    if until_verdict and (controller != "snn" or memories is not None):
        raise ValueError("until_verdict stops an snn run without memories at its verdict; drop it for "
                         f"{'a memory run' if controller == 'snn' else controller}")
    coupling = turns_decided(coupling, controller, faults, memories)
    biases = tuple((key, tuple(pair) if isinstance(pair, list) else pair) for key, pair in dict(biases).items())
    if memories is not None:
        memories = _matched(tasks, memories, controller, coupling)
    traj = trajectory(tasks)
    if max_s is None:
        max_s = coupling.max_s(int(traj.n_points.max()), max(t.coarse for t in tasks))
    if not (np.isfinite(max_s) and max_s > 0):
        raise ValueError(f"max_s {max_s!r} must be a finite duration > 0 (s)")
    specs = [t.joint for t in tasks]
    joints = Joints(M.parameters(specs), M.initial_state(specs, [t.start_deg for t in tasks]))
    geo = geometry(tasks)
    step_s = dt_s if controller == "snn" else M.PHYSICS_DT_S
    clock = Clock(int(round(max_s / step_s)), step_s, max(1, int(round(M.PHYSICS_DT_S / step_s))),
                  max(1, int(round(RECORD_DT_S / step_s))), bool(until_verdict))
    if controller != "snn":
        faults = faults.without_aer()
    cs = coupling.steps(step_s, faults)
    flow = new_flow([t.start_cell for t in tasks], int(traj.n_points.max()), max(t.coarse for t in tasks), cs)
    if faults.any:
        seed_faults(faults.seed)
    setup = _Setup(clock, joints, geo, traj, cs, flow, Traces.empty(clock.n_steps // clock.record_every + 1,
                                                                      len(tasks)))
    spikes = chip = recalled = None
    if controller == "snn":
        spec = network(tasks) if memories is None else memory.with_memories(
            [t.network() for t in tasks], [m.network() for m in memories])
        chip = from_spec(_biased(spec, biases), seed, mismatch_cv, ideal_chip=ideal_chip)
        steps, spikes, recalled = _run_snn(setup, tasks, chip, dt_s, memories)
    elif controller == "lookahead":
        steps = lookahead_loop(clock, joints, geo, _references_only(tasks), traj, _policy(tasks), cs, flow,
                                setup.traces)
    else:
        steps = _run_baseline(setup, tasks, controller)
    settings = _settings(tasks, controller, seed, mismatch_cv, dt_s, ideal_chip, memories, recalled, faults, biases,
                         coupling, clock.until_verdict)
    return result(tasks, controller, clock, steps, flow, setup.traces, joints.state.limit_hits, coupling, settings,
                  spikes, chip)


@functools.lru_cache(maxsize=64)
def _biased(spec, biases):
    """with_biases, once per spec and biases: a yield's chip instances share both."""
    return with_biases(spec, biases)


def _checked(tasks, controller) -> tuple:
    """`tasks` as a tuple, checked for `controller`, or a one-line error."""
    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; use one of {', '.join(CONTROLLERS)}")
    tasks = tuple(tasks)
    if not tasks:
        raise ValueError("a run needs at least one joint task")
    names = [t.joint.name for t in tasks]
    if len(set(names)) != len(names):
        raise ValueError(f"joint listed twice in one run: {names}; give each joint once")
    return tasks


def turns_decided(coupling, controller, faults, memories=None) -> Coupling:
    """`coupling` with `stop_at_turns` decided (Coupling.decided) for `controller` under `faults`,
    with or without `memories` on the chip."""
    cannot = ""
    if controller not in SIGNALLED:
        cannot = f"{controller} has no signal to hold at a turn ({' and '.join(SIGNALLED)} have)"
    elif faults.encoder_noise_counts > 0:
        cannot = f"encoder noise ({faults.encoder_noise_counts:g} counts) changes the count at every reading"
    elif memories is not None:
        cannot = "a memory on the chip steps on the comparator's signal itself, not on the host's"
    return coupling.decided(cannot)


def _matched(tasks, memories, controller, coupling) -> list:
    """`memories` in the order of `tasks` (one per joint, by joint name), checked, or a one-line error."""
    if controller != "snn":
        raise ValueError("a memory drives the snn controller's network; drop --memory or use --controller snn")
    memories = list(memories)
    lead_s = memory.cue_lead_s(memories) if memories else memory.CUE_LEAD_S
    if coupling.min_gap_s < lead_s + coupling.answer_s:
        raise ValueError(f"a memory run sends the robot's first position {lead_s * 1e3:g} ms after the cue "
                         f"and needs min_gap_s ≥ that + answer_s ({(lead_s + coupling.answer_s) * 1e3:g} ms), "
                         f"not {coupling.min_gap_s * 1e3:g} ms")
    by_joint = {m.joint: m for m in memories}
    if len(by_joint) != len(memories) or sorted(by_joint) != sorted(t.joint.name for t in tasks):
        for_joints = ", ".join(m.joint for m in memories) or "(none)"
        raise ValueError(f"{len(memories)} memories for the joints {for_joints}, the run's are "
                         f"{', '.join(t.joint.name for t in tasks)}; give one memory per joint of the run")
    memories = [by_joint[t.joint.name] for t in tasks]
    for t, m in zip(tasks, memories):
        check_recalls(t, m)
    return memories


def check_recalls(task, memory) -> None:
    """Refuse a run of `task` whose references would come from a `memory` of other points or cells."""
    if (memory.points, memory.coarse, memory.modes) != (task.points, task.coarse, task.modes()):
        raise ValueError(f"{task.joint.name}: the memory holds points {list(memory.points)} of C={memory.coarse} "
                         f"(modes {list(memory.modes)}), the run {list(task.points)} of C={task.coarse} (modes "
                         f"{list(task.modes())}); run the memory's own trajectory (loop.task.memory_task)")


def _run_snn(setup, tasks, chip, dt_s, memories) -> tuple:
    """The `snn` loop on `chip`; returns the steps run, the network's spikes and (memories) per
    joint the memory's points in the order they started."""
    sim = Simulator(chip, dt_s)
    buffer = SpikeBuffer.empty()
    if memories is not None:
        _cue(chip, sim, len(tasks))
        # the first position after the lead
        setup.flow.burst_at[:] = int(round(memory.cue_lead_s(memories) / setup.clock.dt_s)) - setup.cs.gap
    at, over, links = (0, -1), False, wiring(chip, tasks)
    while not over:
        buffer = buffer.with_room(setup.clock.joint_every * chip.n_neurons)
        at, over = snn_loop(at, setup.clock, sim.net, sim.state, setup.joints, setup.geo, links, setup.traj,
                            setup.cs, setup.flow, setup.traces, buffer)
    steps = at[0]
    n = buffer.n[0]
    spikes = SpikeRecord((buffer.step[:n] + 1).astype(np.int32), buffer.id[:n], dt_s, 0.0, steps * dt_s)
    recalled = None if memories is None else recalled_cells(setup.flow, spikes, chip, memories)
    return steps, spikes, recalled


def _run_baseline(setup, tasks, controller) -> int:
    """The `direct` or `stepped` loop; returns the steps run."""
    traj, flow, step_s = setup.traj, setup.flow, setup.clock.dt_s
    targets = np.zeros(traj.points.shape)
    for j, t in enumerate(tasks):
        targets[j, :len(t.points)] = [t.cell_centre_deg(p) for p in t.points]
    tol = np.min([t.fine_width_deg for t in tasks])  # within one fine cell, as the metrics
    if controller == "stepped":  # the first point is issued at t = 0
        flow.advance_step[:, 0], flow.advance_cell[:, 0], flow.n_adv[:] = 0, traj.points[:, 0], 1
    flow.spid_cell[:] = 0  # a baseline's SPID reference is a point's index: the first, to begin with
    rule = BaselineRule(controller == "stepped", targets, float(tol), int(round(STOP_MIN_S / step_s)),
                        int(round(STEPPED_PERIOD_S / step_s)))
    return baseline_loop(setup.clock, setup.joints, setup.geo, traj, rule, setup.cs, flow, setup.traces)


def _references_only(tasks) -> Wiring:
    """A Wiring whose reference channels only tell references apart (what `observe` needs)."""
    n_j, max_c = len(tasks), max(t.coarse for t in tasks)
    codes = np.arange(3 * max_c, dtype=np.int64).reshape(3, max_c)
    none = np.zeros(0, np.int64)
    return Wiring(np.repeat(codes[None], n_j, axis=0), np.zeros((n_j, max_c), np.int64),
                    np.zeros((n_j, max(t.fine for t in tasks)), np.int64), none, none, none,
                    np.zeros((n_j, 0), np.int64), np.zeros(n_j, np.int64))


def _policy(tasks) -> Policy:
    return Policy(np.array([t.offset for t in tasks], np.int64), np.array([t.fine_threshold for t in tasks], np.int64),
                  np.array([t.fine - 1 - t.fine_threshold for t in tasks], np.int64))


def _cue(chip, sim, n_joints):
    """The host's only message to the memories: one burst on each joint's `cue` at step 0."""
    for j in range(n_joints):
        channel = chip.channels(f"j{j}.cue" if n_joints > 1 else "cue")[0]
        for _ in range(memory.CUE_SPIKES):
            deliver(chip.n_neurons + channel, 0, sim.net, sim.state)


def recalled_cells(flow, spikes, chip, memories, window_s=0.05):
    """Each advance's cell as the memory had it: the cell of the point whose population fired
    most in the `window_s` before the signal (−1: none fired; an active point fires every
    ≈ 16–25 ms) — not the host's count. Returns per joint the memory's points in the order they
    started."""
    n_joints, orders = len(memories), []
    for j, m in enumerate(memories):
        ids = chip.ids(f"j{j}.mem" if n_joints > 1 else "mem")
        mine = (spikes.ids >= ids[0]) & (spikes.ids <= ids[-1])
        t, point = spikes.times_s[mine], (spikes.ids[mine] - ids[0]) // m.neurons
        for a in range(flow.n_adv[j]):
            at = flow.advance_step[j, a] * spikes.dt_s
            recent = point[(t < at) & (t >= at - window_s)]
            flow.advance_cell[j, a] = m.points[np.bincount(recent).argmax()] if recent.size else -1
        first = {int(k): t[point == k][0] for k in np.unique(point)}
        orders.append(sorted(first, key=first.get))
    return orders


def memory_rows(tasks, memories, recalled, runs_on="chip") -> tuple:
    """Per joint's memory, what the run's settings report: joint, source, design, where it ran
    (`runs_on`: the chip, beside its joint, or a platform bridged to it), what the host sent, the
    points in the order they started."""
    return tuple({"joint": t.joint.name, "source": m.source, "design": m.design, "runs_on": runs_on,
                  "host_sends": "cue only", "points_started": order} for t, m, order in zip(tasks, memories, recalled))


def _settings(tasks, controller, seed, mismatch_cv, dt_s, ideal_chip, memories, recalled, faults,
              biases, coupling, until_verdict=False) -> LoopSettings:
    """The run's settings as its result reports them."""
    rows = () if memories is None else memory_rows(tasks, memories, recalled)
    return LoopSettings(seed=seed, mismatch_cv=mismatch_cv, dt_s=dt_s, biases=biases,
                        ideal_chip=ideal_chip and controller == "snn", memories=rows, faults=faults,
                        redundancy=tuple(t.redundancy for t in tasks) if controller == "snn" else (),
                        comparators=comparators(tasks) if controller == "snn" else (),
                        turns=coupling.turns if controller in SIGNALLED else "", until_verdict=until_verdict)


def result(tasks, controller, clock, steps, flow, traces, limit_hits, coupling, settings, spikes, chip,
           reason=None) -> LoopResult:
    """The LoopResult of a run that took `steps` steps of `clock` (`reason`: why it ended early, if known)."""
    n_rec = (steps - 1) // clock.record_every + 1
    theta, cmd, ref, volt = (a[:n_rec] for a in traces)
    t_s = np.arange(n_rec) * clock.record_every * clock.dt_s
    advances = tuple((flow.advance_step[j, :flow.n_adv[j]] * clock.dt_s, flow.advance_cell[j, :flow.n_adv[j]].copy())
                     for j in range(len(tasks)))
    status = tuple(Status(int(s)) for s in flow.status)
    started = [m["points_started"] for m in settings.memories] if settings.memories else [None] * len(tasks)
    metrics = tuple(measure(t, controller, t_s, theta[:, j], cmd[:, j], advances[j], status[j], limit_hits[j],
                            coupling, reason, started[j]) for j, t in enumerate(tasks))
    return LoopResult(tasks, controller, t_s, theta, cmd, ref, volt, advances, tuple(s.label for s in status),
                      metrics, spikes, chip, settings)
