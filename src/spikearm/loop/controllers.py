"""The controllers of a simulated closed loop, all driving the same joint model (SPID + motor):

- `snn`: the spiking interpolator on the chip model, through the coupling (coupling.py);
- `lookahead`: the same policy computed exactly at each burst the coupling sends — the commanded
  cell one offset ahead in the direction of motion (none at turns and the end), the next point
  once the robot is in the reference's coarse cell on a fine threshold — no spikes;
- `direct`: each point as the reference until the joint is within one fine cell of it (settled,
  for the last point), then the next;
- `stepped`: the stock host tool — the next point every 250 ms, open loop.

Only the compiled loops and the state they step; `run.py` checks a run's input and sets it up.
"""

from typing import NamedTuple

import numpy as np

from .._jit import jit, jit_arrays
from ..robot import joints as J
from ..robot import model as M
from .coupling import (
    Status,
    coupled_step,
    end_of_step,
    mode,
    on_signal,
    read_position,
    run_over,
    sense,
    spid_reference,
)

CONTROLLERS = ("snn", "lookahead", "direct", "stepped")
SIGNALLED = ("snn", "lookahead")
"""The controllers that advance on a `signal` through the coupling (Coupling.confirm_stops,
stop_at_turns act on them); `direct` and `stepped` have none."""
STEPPED_PERIOD_S = 0.25
"""The stock host tool's wait between trajectory points (open loop)."""


class Clock(NamedTuple):
    """Steps of a run: how many at most, their length (s), and how often the joints advance and are
    sampled; `until_verdict` (snn): stop once every joint's `completed` is decided (`decided`)."""

    n_steps: int
    dt_s: float
    joint_every: int
    record_every: int
    until_verdict: bool = False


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
        centre = geo.lo_deg[j] + (spid_reference(j, t, cs, flow) + 0.5) * geo.coarse_w_deg[j]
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
def _read_joint(j, t, joints, geo, wiring, traj, cs, flow):
    """Joint j's encoder count and drive at step t into the coupling (coupling.read_position)."""
    p, s = joints
    read_position(j, t, M.encoder_count(p, s, j), s.voltage_V[j], p.counts_per_deg[j], geo, wiring, traj, cs, flow)


@jit
def snn_loop(at, clock, net, state, joints, geo, wiring, traj, cs, flow, traces, spikes):
    """From `at` = (a joint step, finished_at as end_of_step keeps it) until every joint has
    completed or stalled (+ settle), or clock.n_steps pass, or, at a joint step, `spikes` has no
    room for a joint step's spikes (grow it and go on from there). Returns ((steps run,
    finished_at), over).

    Per joint step: each joint's fine cell to the coupling, one coupled network step, the joint
    physics; then coupled network steps until the next joint step."""
    t0, finished_at = at
    room = clock.joint_every * state.spiked.shape[0]
    for t in range(t0, clock.n_steps):
        physics = t % clock.joint_every == 0
        if physics and spikes.n[0] + room > spikes.step.shape[0]:
            return (t, finished_at), False
        if physics:
            for j in range(flow.k_point.shape[0]):
                _read_joint(j, t, joints, geo, wiring, traj, cs, flow)
        coupled_step(t, clock.dt_s, net, state, wiring, traj, cs, flow, spikes)
        finished_at, over = end_of_step(t, cs, flow, finished_at)
        if physics:
            _joint_physics(t, clock, joints, geo, cs, flow, traces)
            _record(t, clock, joints, traj, flow, traces)
            if clock.until_verdict and t % clock.record_every == 0 and decided(t // clock.record_every, clock, geo,
                                                                                  traj, flow, traces):
                return (t + 1, finished_at), True
        if over:
            return (t + 1, finished_at), True
    return (clock.n_steps, finished_at), True


VERDICT_MARGIN = 0.98
"""`decided` takes a sample as settled only this far inside the metrics' bounds (angle, speed)."""
EDGE_MARGIN_DEG = 1e-6
"""`decided` takes an advance as premature, or as not, only this far past a cell's edge."""


@jit
def decided(r, clock, geo, traj, flow, traces):
    """Whether, with sample r recorded, every joint's `completed` (loop.metrics.measure) is decided,
    kept in `flow.verdict`: no, once the joint stopped short of completing (stalled, no feedback,
    stuck) or a point was requested before the joint was in its cell; yes, once it
    completed, every advance surely inside its cell and a sample since the last point became its
    reference settled there (within a fine cell of its centre, slower than STOP_SPEED_DEG_S by the
    central difference, VERDICT_MARGIN to spare). Nothing later changes either: a premature advance
    stays in the record, and a joint that is not running takes no more advances. Borderline cases
    stay undecided: the run goes on to its end."""
    done = True
    for j in range(flow.status.shape[0]):
        if flow.verdict[j] >= 0:
            continue
        early = _premature(j, clock, geo, flow, traces)
        if early > 0 or flow.status[j] not in (Status.RUNNING, Status.COMPLETED):
            flow.verdict[j] = 0
        elif flow.status[j] == Status.COMPLETED and early < 0 and _settled(j, r, clock, geo, traj, flow, traces):
            flow.verdict[j] = 1
        done = done and flow.verdict[j] >= 0
    return done


@jit
def _premature(j, clock, geo, flow, traces):
    """1: one of joint j's advances was surely requested before the joint was in the point's coarse
    cell (± a fine cell) at the first sample after it, as `measure` reads it; −1: surely none; 0:
    one is too close to its cell's edge to tell."""
    out = -1
    for a in range(flow.n_adv[j]):
        i = -(-flow.advance_step[j, a] // clock.record_every)
        lo = geo.lo_deg[j] + flow.advance_cell[j, a] * geo.coarse_w_deg[j] - geo.fine_w_deg[j]
        hi = lo + geo.coarse_w_deg[j] + 2.0 * geo.fine_w_deg[j]
        angle = traces.theta_deg[i, j]
        if angle < lo - EDGE_MARGIN_DEG or angle > hi + EDGE_MARGIN_DEG:
            return 1
        if not lo + EDGE_MARGIN_DEG < angle < hi - EDGE_MARGIN_DEG:
            out = 0
    return out


@jit
def _settled(j, r, clock, geo, traj, flow, traces):
    """Whether sample r − 1 surely has joint j settled on its last point as `measure` tests it."""
    i, rec_dt = r - 1, clock.record_every * clock.dt_s
    if i < 1:
        return False
    n = traj.n_points[j]
    active_s = flow.advance_step[j, n - 2] * clock.dt_s if n >= 2 else 0.0
    last_deg = geo.lo_deg[j] + (traj.points[j, n - 1] + 0.5) * geo.coarse_w_deg[j]
    near = abs(traces.theta_deg[i, j] - last_deg) < VERDICT_MARGIN * geo.fine_w_deg[j]
    slow = abs(traces.theta_deg[r, j] - traces.theta_deg[i - 1, j]) / (2.0 * rec_dt) < \
        VERDICT_MARGIN * J.STOP_SPEED_DEG_S
    return near and slow and i * rec_dt >= active_s + rec_dt


@jit
def _decide(j, t, geo, traj, policy, cs, flow):
    """`lookahead` at a burst of joint j: command its reference shifted by its mode, and request
    the next point when the robot is in the reference's coarse cell on a fine threshold — anywhere
    in the cell for a point it stops at (a turn or the last), as the network's stop relay does."""
    k = min(flow.k_point[j], traj.n_points[j] - 1)
    ref, approach = traj.points[j, k], mode(j, k, traj, flow)
    flow.command[j] = min(max(ref + approach * policy.offset[j], 0), geo.n_coarse[j] - 1)
    on_threshold = approach == 0 or flow.rf[j] == policy.threshold_up[j] or flow.rf[j] == policy.threshold_down[j]
    if flow.status[j] == Status.RUNNING and flow.rc[j] == ref and on_threshold:
        on_signal(j, t, traj, cs, flow)


@jit
def lookahead_loop(clock, joints, geo, wires, traj, policy, cs, flow, traces):
    """As `snn_loop`, with `_decide` in place of the network; returns steps run."""
    finished_at = -1
    for t in range(clock.n_steps):
        for j in range(flow.k_point.shape[0]):
            _read_joint(j, t, joints, geo, wires, traj, cs, flow)
            if flow.burst_at[j] == t:
                _decide(j, t, geo, traj, policy, cs, flow)
        _joint_physics(t, clock, joints, geo, cs, flow, traces)
        _record(t, clock, joints, traj, flow, traces)
        finished_at, over = end_of_step(t, cs, flow, finished_at)
        if over:
            return t + 1
    return clock.n_steps


@jit_arrays
def baseline_loop(clock, joints, geo, traj, rule, cs, flow, traces):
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
            sense(j, t, M.encoder_count(p, s, j), s.voltage_V[j], cs, flow)
            flow.command[j] = k  # the SPID's reference: the point it last got (faults may lose one)
            sent = rule.targets_deg[j, spid_reference(j, t, cs, flow)]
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
        finished_at, over = run_over(all_done, t, finished_at, cs.settle)
        if over:
            return t + 1
    return clock.n_steps
