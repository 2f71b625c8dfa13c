"""The controllers of a simulated closed loop, all driving the same joint model (SPID + motor):

- `snn`: the spiking interpolator on the chip model, through the coupling (coupling.py);
- `lookahead`: the same policy computed exactly at each burst the coupling sends — the commanded
  cell one offset ahead in the direction of motion (none at turns and the end), the next point
  once the robot is in the reference's coarse cell on a fine threshold — no spikes;
- `direct`: each point as the reference until the joint is within one fine cell of it (settled,
  for the last point), then the next;
- `stepped`: the stock host tool — the next point every 250 ms, open loop.
"""

from typing import NamedTuple

import numpy as np

from .._jit import jit, jit_arrays
from ..dynapse2 import mismatch
from ..dynapse2.build import from_spec
from ..engine import Simulator, SpikeRecord
from ..engine.kernel import deliver
from ..engine.simulator import DEFAULT_DT_S
from ..network import memory
from ..network.spec import with_biases
from ..robot import joints as J
from ..robot import model as M
from . import coupling as C
from .coupling import Coupling, Status
from .faults import NO_FAULTS
from .metrics import RECORD_DT_S, STOP_MIN_S, measure
from .results import LoopResult
from .task import geometry, network, trajectory

CONTROLLERS = ("snn", "lookahead", "direct", "stepped")
SIGNALLED = ("snn", "lookahead")
"""The controllers that advance on a `signal` through the coupling (Coupling.confirm_stops,
stop_at_turns act on them); `direct` and `stepped` have none."""
STEPPED_PERIOD_S = 0.25
"""The stock host tool's wait between trajectory points (open loop)."""


class Clock(NamedTuple):
    """Steps of a run: how many at most, their length (s), and how often the joints advance and are sampled."""

    n_steps: int
    dt_s: float
    joint_every: int
    record_every: int


class Joints(NamedTuple):
    """The joint models of a run: parameters and state (robot.model)."""

    params: M.JointParams
    state: M.JointState


class Traces(NamedTuple):
    """Sampled traces, (samples, joints): angle (deg), commanded and reference cell, drive (V)."""

    theta_deg: np.ndarray
    command: np.ndarray
    reference: np.ndarray
    drive_V: np.ndarray

    @staticmethod
    def empty(n_samples, n_joints) -> "Traces":
        return Traces(*(np.zeros((n_samples, n_joints)) for _ in range(4)))


class Policy(NamedTuple):
    """`lookahead`, per joint: the shift ahead (cells) and the two fine thresholds that request
    the next point (f* and F−1−f*, as the bidirectional network's fine comparator)."""

    offset: np.ndarray
    threshold_up: np.ndarray
    threshold_down: np.ndarray


class BaselineRule(NamedTuple):
    """`direct` / `stepped` in steps: targets (deg) per point, the settle test, the stepped period."""

    stepped: bool
    targets_deg: np.ndarray
    tol_deg: float
    settle_steps: int
    period_steps: int


@jit
def _joint_physics(t, clock, joints, geo, cs, flow, traces):
    """Every joint one physics step under its SPID, whose reference is the centre of the cell it
    was last sent (spid_reference) and whose feedback the sensed count, at step t."""
    p, s = joints
    dt = clock.dt_s * clock.joint_every
    for j in range(p.gear_ratio.shape[0]):
        centre = geo.lo_deg[j] + (C.spid_reference(j, t, cs, flow) + 0.5) * geo.coarse_w_deg[j]
        v = M.spid_step(p, s, j, centre * geo.dsr_per_deg[j], flow.sensed[j], dt)
        M.joint_step(p, s, j, v, dt)
        traces.drive_V[t // clock.record_every, j] += v * clock.joint_every / clock.record_every


@jit
def _record(t, clock, joints, traj, flow, traces):
    if t % clock.record_every == 0:
        r = t // clock.record_every
        for j in range(flow.k_point.shape[0]):
            traces.theta_deg[r, j] = np.rad2deg(joints.state.theta_rad[j])
            traces.command[r, j] = flow.command[j]
            traces.reference[r, j] = traj.points[j, min(flow.k_point[j], traj.n_points[j] - 1)]


@jit
def _snn_loop(clock, net, state, joints, geo, wiring, traj, cs, flow, traces, spikes):
    """Until every joint has completed or stalled (+ settle), or clock.n_steps pass; returns steps run.

    Per joint step: each joint's fine cell to the coupling, one coupled network step, the joint
    physics; then coupled network steps until the next joint step."""
    p, s = joints
    finished_at = -1
    for t in range(clock.n_steps):
        physics = t % clock.joint_every == 0
        if physics:
            for j in range(flow.k_point.shape[0]):
                if C.sense(j, t, M.encoder_count(p, s, j), s.voltage_V[j], cs, flow):
                    cell = C.fine_cell(flow.sensed[j], p.counts_per_deg[j], geo.lo_deg[j], geo.fine_w_deg[j],
                                       geo.n_coarse[j] * geo.n_fine[j])
                    C.observe(j, t, cell, geo, wiring, traj, cs, flow)
        C.coupled_step(t, clock.dt_s, net, state, wiring, traj, cs, flow, spikes)
        finished_at, over = C.end_of_step(t, cs, flow, finished_at)
        if physics:
            _joint_physics(t, clock, joints, geo, cs, flow, traces)
            _record(t, clock, joints, traj, flow, traces)
        if over:
            return t + 1
    return clock.n_steps


@jit
def _decide(j, t, geo, traj, policy, cs, flow):
    """`lookahead` at a burst of joint j: command its reference shifted by its mode, and request
    the next point when the robot is in the reference's coarse cell on a fine threshold — anywhere
    in the cell for a point it stops at (a turn or the last), as the network's stop relay does."""
    k = min(flow.k_point[j], traj.n_points[j] - 1)
    ref, mode = traj.points[j, k], C.mode(j, k, traj, flow)
    flow.command[j] = min(max(ref + mode * policy.offset[j], 0), geo.n_coarse[j] - 1)
    on_threshold = mode == 0 or flow.rf[j] == policy.threshold_up[j] or flow.rf[j] == policy.threshold_down[j]
    if flow.status[j] == Status.RUNNING and flow.rc[j] == ref and on_threshold:
        C.on_signal(j, t, traj, cs, flow)


@jit
def _lookahead_loop(clock, joints, geo, wires, traj, policy, cs, flow, traces):
    """As `_snn_loop`, with `_decide` in place of the network; returns steps run."""
    p, s = joints
    finished_at = -1
    for t in range(clock.n_steps):
        for j in range(flow.k_point.shape[0]):
            if C.sense(j, t, M.encoder_count(p, s, j), s.voltage_V[j], cs, flow):
                cell = C.fine_cell(flow.sensed[j], p.counts_per_deg[j], geo.lo_deg[j], geo.fine_w_deg[j],
                                   geo.n_coarse[j] * geo.n_fine[j])
                C.observe(j, t, cell, geo, wires, traj, cs, flow)
            if flow.burst_at[j] == t:
                _decide(j, t, geo, traj, policy, cs, flow)
        _joint_physics(t, clock, joints, geo, cs, flow, traces)
        _record(t, clock, joints, traj, flow, traces)
        finished_at, over = C.end_of_step(t, cs, flow, finished_at)
        if over:
            return t + 1
    return clock.n_steps


@jit_arrays
def _baseline_loop(clock, joints, geo, traj, rule, cs, flow, traces):
    """`direct`: next point once within rule.tol_deg (records what it reached); `stepped`: next
    point every period, open loop (records what it issued; the first point at t = 0). Both
    complete once settled on the last point."""
    p, s = joints
    n_joints = flow.k_point.shape[0]
    calm = np.zeros(n_joints, np.int64)
    last_adv = np.zeros(n_joints, np.int64)
    finished_at = -1
    for t in range(clock.n_steps):
        for j in range(n_joints):
            k = flow.k_point[j]
            target = rule.targets_deg[j, k]
            C.sense(j, t, M.encoder_count(p, s, j), s.voltage_V[j], cs, flow)
            flow.command[j] = k  # the SPID's reference: the point it last got (faults may lose one)
            sent = rule.targets_deg[j, C.spid_reference(j, t, cs, flow)]
            v = M.spid_step(p, s, j, sent * geo.dsr_per_deg[j], flow.sensed[j], clock.dt_s)
            M.joint_step(p, s, j, v, clock.dt_s)
            traces.drive_V[t // clock.record_every, j] += v / clock.record_every
            if flow.status[j] != Status.RUNNING:
                continue
            sensed_deg = (flow.sensed[j] - M.J_ENCODER_CENTRE) / p.counts_per_deg[j]
            near = abs(sensed_deg - target) < rule.tol_deg
            slow = abs(np.rad2deg(s.omega_rad_s[j])) < J.STOP_SPEED_DEG_S
            calm[j] = calm[j] + 1 if near and slow else 0
            settled = calm[j] >= rule.settle_steps
            last = k + 1 >= traj.n_points[j]
            if rule.stepped and not last and t - last_adv[j] >= rule.period_steps:
                flow.k_point[j] = k + 1
                flow.advance_step[j, flow.n_adv[j]], flow.advance_cell[j, flow.n_adv[j]] = t, traj.points[j, k + 1]
                flow.n_adv[j] += 1
                last_adv[j], calm[j] = t, 0
            elif (settled if last else near and not rule.stepped):
                if not rule.stepped:
                    flow.advance_step[j, flow.n_adv[j]], flow.advance_cell[j, flow.n_adv[j]] = t, traj.points[j, k]
                    flow.n_adv[j] += 1
                if last:
                    flow.status[j] = Status.COMPLETED
                else:
                    flow.k_point[j] = k + 1
                last_adv[j], calm[j] = t, 0
            elif t - last_adv[j] > cs.stall:
                flow.status[j] = Status.STALLED
        if t % clock.record_every == 0:
            r = t // clock.record_every
            for j in range(n_joints):
                traces.theta_deg[r, j] = np.rad2deg(s.theta_rad[j])
                traces.command[r, j] = traj.points[j, flow.k_point[j]]
                traces.reference[r, j] = traj.points[j, flow.k_point[j]]
        all_done = True
        for j in range(n_joints):
            if flow.status[j] == Status.ENCODER_STUCK:
                return t + 1
            all_done = all_done and flow.status[j] != Status.RUNNING
        finished_at, over = C.run_over(all_done, t, finished_at, cs.settle)
        if over:
            return t + 1
    return clock.n_steps


def _references_only(tasks) -> C.Wiring:
    """A Wiring whose reference channels only tell references apart (what `observe` needs)."""
    n_j, max_c = len(tasks), max(t.coarse for t in tasks)
    codes = np.arange(3 * max_c, dtype=np.int64).reshape(3, max_c)
    none = np.zeros(0, np.int64)
    return C.Wiring(np.repeat(codes[None], n_j, axis=0), np.zeros((n_j, max_c), np.int64),
                    np.zeros((n_j, max(t.fine for t in tasks)), np.int64), none, none, none,
                    np.zeros((n_j, 0), np.int64), np.zeros(n_j, np.int64))


def _policy(tasks) -> Policy:
    return Policy(np.array([t.offset for t in tasks], np.int64), np.array([t.fine_threshold for t in tasks], np.int64),
                  np.array([t.fine - 1 - t.fine_threshold for t in tasks], np.int64))


def _checked(tasks) -> tuple:
    tasks = tuple(tasks)
    if not tasks:
        raise ValueError("a run needs at least one joint task")
    names = [t.joint.name for t in tasks]
    if len(set(names)) != len(names):
        raise ValueError(f"joint listed twice in one run: {names}; give each joint once")
    return tasks


def run(tasks, controller="snn", seed=0, mismatch_cv=mismatch.DEFAULT_CV, coupling=Coupling(), dt_s=DEFAULT_DT_S,
        max_s=None, faults=NO_FAULTS, memories=None, biases=(), ideal_chip=False) -> LoopResult:
    """Run `tasks` (JointTask per joint) in closed loop with `controller` (one of CONTROLLERS);
    `seed` and `mismatch_cv` make the chip instance (snn), `biases` replace some of its per-core
    biases (network.spec.with_biases), `max_s` bounds the run (s), `faults` are injected
    (loop.faults; a controller without a chip meets those off the AER link). `memories` (snn; one
    experiments.memory.Memory per task): each joint's references come from its memory on the chip,
    the host sends its cue. `ideal_chip` (snn) simulates a network beyond the chip's limits; the
    run's settings then say `"ideal_chip": true`."""
    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; use one of {', '.join(CONTROLLERS)}")
    tasks = _checked(tasks)
    check_stop_at_turns(coupling, controller, faults)
    if memories is not None:
        _check_memories(tasks, memories, controller, coupling)
    traj = trajectory(tasks)
    if max_s is None:
        max_s = coupling.max_s(int(traj.n_points.max()), max(t.coarse for t in tasks))
    if not (np.isfinite(max_s) and max_s > 0):
        raise ValueError(f"max_s {max_s!r} must be a finite duration > 0 (s)")
    joints = Joints(M.parameters([t.joint for t in tasks]), M.initial_state(len(tasks), [t.start_deg for t in tasks]))
    geo = geometry(tasks)
    spikes = chip = None
    step_s = dt_s if controller == "snn" else M.PHYSICS_DT_S
    clock = Clock(int(round(max_s / step_s)), step_s, max(1, int(round(M.PHYSICS_DT_S / step_s))),
                  max(1, int(round(RECORD_DT_S / step_s))))
    if controller != "snn":
        faults = faults.without_aer()
    cs = coupling.steps(step_s, faults)
    flow = C.new_flow([t.start_cell for t in tasks], int(traj.n_points.max()), max(t.coarse for t in tasks), cs)
    if faults.any:
        C.seed_faults(faults.seed)
    traces = Traces.empty(clock.n_steps // clock.record_every + 1, len(tasks))
    if controller == "snn":
        spec = network(tasks) if memories is None else memory.with_memories(
            [t.network() for t in tasks], [m.network() for m in memories])
        chip = from_spec(with_biases(spec, biases), seed, mismatch_cv, ideal_chip=ideal_chip)
        sim = Simulator(chip, dt_s)
        buffer = C.SpikeBuffer.empty()
        if memories is not None:
            _cue(chip, sim, len(tasks))
            flow.burst_at[:] = int(round(memory.CUE_LEAD_S / step_s)) - cs.gap  # the first position after the lead
        steps = _snn_loop(clock, sim.net, sim.state, joints, geo, C.wiring(chip, tasks), traj, cs, flow, traces,
                          buffer)
        n = buffer.n[0]
        spikes = SpikeRecord((buffer.step[:n] + 1).astype(np.int32), buffer.id[:n], dt_s, 0.0, steps * dt_s)
        if memories is not None:
            recalled = _recalled_cells(flow, spikes, chip, memories)
    elif controller == "lookahead":
        steps = _lookahead_loop(clock, joints, geo, _references_only(tasks), traj, _policy(tasks), cs, flow, traces)
    else:
        targets = np.zeros(traj.points.shape)
        for j, t in enumerate(tasks):
            targets[j, :len(t.points)] = [t.cell_centre_deg(p) for p in t.points]
        tol = np.min([t.fine_width_deg for t in tasks])  # within one fine cell, as the metrics
        if controller == "stepped":  # the first point is issued at t = 0
            flow.advance_step[:, 0], flow.advance_cell[:, 0], flow.n_adv[:] = 0, traj.points[:, 0], 1
        flow.spid_cell[:] = 0  # a baseline's SPID reference is a point's index: the first, to begin with
        rule = BaselineRule(controller == "stepped", targets, float(tol), int(round(STOP_MIN_S / step_s)),
                            int(round(STEPPED_PERIOD_S / step_s)))
        steps = _baseline_loop(clock, joints, geo, traj, rule, cs, flow, traces)
    settings = dict(seed=seed, mismatch_cv=mismatch_cv, dt_s=dt_s)
    if ideal_chip and controller == "snn":
        settings["ideal_chip"] = True
    if memories is not None:
        settings["memories"] = [{"joint": t.joint.name, "source": m.source, "host_sends": "cue only",
                                 "points_started": order} for t, m, order in zip(tasks, memories, recalled)]
    if faults.any:
        settings["faults"] = faults.to_dict()
    if biases:
        settings["biases"] = {f"{core}:{name}": list(pair) for (core, name), pair in dict(biases).items()}
    return result(tasks, controller, clock, steps, flow, traces, joints.state.limit_hits, coupling, settings,
                  spikes, chip)


def check_stop_at_turns(coupling, controller, faults):
    """`coupling.stop_at_turns` for `controller` under `faults`, or a one-line error."""
    if not coupling.stop_at_turns:
        return
    if controller not in SIGNALLED:
        raise ValueError(f"--stop-at-turns holds a turning point's signal; {controller} has none "
                         f"({' and '.join(SIGNALLED)} have); drop it")
    if faults.encoder_noise_counts > 0:
        raise ValueError(f"--stop-at-turns tells standing still by an unchanged encoder count, which encoder noise "
                         f"({faults.encoder_noise_counts:g} counts) changes at every reading; drop one of them")


def _check_memories(tasks, memories, controller, coupling):
    if controller != "snn":
        raise ValueError("a memory drives the snn controller's network; drop --memory or use --controller snn")
    if coupling.stop_at_turns:
        raise ValueError("--stop-at-turns holds a turning point on the host, but a memory on the chip steps on the "
                         "comparator's signal itself; drop one of --memory and --stop-at-turns")
    if coupling.min_gap_s < memory.CUE_LEAD_S + coupling.answer_s:
        raise ValueError(f"a memory run sends the robot's first position {memory.CUE_LEAD_S * 1e3:g} ms after the cue "
                         f"and needs min_gap_s ≥ that + answer_s ({(memory.CUE_LEAD_S + coupling.answer_s) * 1e3:g} ms), "
                         f"not {coupling.min_gap_s * 1e3:g} ms")
    if len(memories) != len(tasks):
        raise ValueError(f"{len(memories)} memories for {len(tasks)} joints; give one memory per joint")
    for t, m in zip(tasks, memories):
        if (m.points, m.coarse, m.modes) != (t.points, t.coarse, t.modes()):
            raise ValueError(f"{t.joint.name}: the memory holds points {list(m.points)} of C={m.coarse} "
                             f"(modes {list(m.modes)}), the run {list(t.points)} of C={t.coarse} (modes "
                             f"{list(t.modes())}); run the memory's own trajectory (loop.memory_tasks)")


def _cue(chip, sim, n_joints):
    """The host's only message to the memories: one burst on each joint's `cue` at step 0."""
    for j in range(n_joints):
        channel = chip.channels(f"j{j}.cue" if n_joints > 1 else "cue")[0]
        for _ in range(memory.CUE_SPIKES):
            deliver(chip.n_neurons + channel, 0, sim.net, sim.state)


def _recalled_cells(flow, spikes, chip, memories, window_s=0.05):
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


def result(tasks, controller, clock, steps, flow, traces, limit_hits, coupling, settings, spikes, chip,
           reason=None) -> LoopResult:
    """The LoopResult of a run that took `steps` steps of `clock` (`reason`: why it ended early, if known)."""
    n_rec = (steps - 1) // clock.record_every + 1
    theta, cmd, ref, volt = (a[:n_rec] for a in traces)
    t_s = np.arange(n_rec) * clock.record_every * clock.dt_s
    advances = tuple((flow.advance_step[j, :flow.n_adv[j]] * clock.dt_s, flow.advance_cell[j, :flow.n_adv[j]].copy())
                     for j in range(len(tasks)))
    status = tuple(Status(int(s)) for s in flow.status)
    started = [m["points_started"] for m in settings["memories"]] if "memories" in settings else [None] * len(tasks)
    metrics = tuple(measure(t, controller, t_s, theta[:, j], cmd[:, j], advances[j], status[j], limit_hits[j],
                            coupling, reason, started[j]) for j, t in enumerate(tasks))
    return LoopResult(tasks, controller, t_s, theta, cmd, ref, volt, advances, tuple(s.label for s in status),
                      metrics, spikes, chip, settings)
