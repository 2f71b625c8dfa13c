"""The closed loop: trajectory source ⇄ spiking interpolator (chip model) ⇄ SPID ⇄ joint.

Everything advances together in one compiled loop (`_snn_loop`): per network step the coupling
sends the robot's one-hot position and the current reference as AER bursts, reads the inner-ring
winner as the SPID reference and the `signal` neuron as "send the next point"; the SPIDs and
joints advance every `joint_every` network steps. Baselines (`direct`, `stepped`) drive the same
joint model without the network.
"""

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .dynapse2 import limits, mismatch
from .dynapse2.biases import BiasPair
from .dynapse2.build import from_spec
from .engine import Simulator
from .engine.kernel import deliver, network_step
from .engine.simulator import DEFAULT_DT_S
from .network import parameters, topologies
from .robot import joints as J
from .robot import model as M

CONTROLLERS = ("snn", "direct", "stepped")
RUNNING, COMPLETED, STALLED = 0, 1, 2
RECORD_DT_S = 1e-3
"""Sampling interval of the recorded traces."""
STOP_MIN_S = 0.05
"""A joint slower than J.STOP_SPEED_DEG_S for at least this long has stopped."""
STEPPED_PERIOD_S = 0.25
"""The stock host tool's wait between trajectory points (open loop)."""
MODE_INPUTS = {1: topologies.DIRECTION_INPUTS["up"], -1: topologies.DIRECTION_INPUTS["down"],
               0: topologies.DIRECTION_INPUTS["stop"]}
"""The reference input a point drives, by its mode (JointTask.modes)."""


@dataclass(frozen=True)
class JointTask:
    """One joint's part of a run: range split into C × F cells, offset, points as coarse cells."""

    joint: J.Joint
    points: tuple
    coarse: int = 4
    fine: int = 4
    offset: int = 1
    range_deg: tuple = None
    fine_threshold: int = None
    start_deg: float = None
    comparator_shunt_gain: tuple = None
    """The comparator core's SHUNT gain `DESC_IGAIN_P` as (coarse, fine); None: the authors'
    (network.parameters.COMPARATOR_CORE). `experiments.tune` finds one for a chip instance."""

    def __post_init__(self):
        topologies.check_positions(self.coarse, "coarse positions")
        topologies.check_positions(self.fine, "fine positions")
        topologies.check_offset(self.coarse, self.offset, "clamp")
        if self.offset < 0:
            raise ValueError(f"offset {self.offset} must be ≥ 0: the loop shifts ahead in the direction of motion itself")
        lo_lim, hi_lim = self.joint.range_deg
        rng = self.range_deg if self.range_deg is not None else (max(lo_lim, -45.0), min(hi_lim, 45.0))
        lo, hi = (float(v) for v in rng)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(f"{self.joint.name}: range {rng!r} must be two finite angles, low < high (deg)")
        if lo < lo_lim - 1e-9 or hi > hi_lim + 1e-9:
            raise ValueError(f"{self.joint.name}: range [{lo:g}, {hi:g}]° leaves the joint's limits "
                             f"[{lo_lim:.1f}, {hi_lim:.1f}]° (software bounds and DSR limits); choose a range inside them")
        object.__setattr__(self, "range_deg", (lo, hi))
        pts = tuple(self.points)
        if not pts:
            raise ValueError(f"{self.joint.name}: the trajectory is empty; give at least one point")
        for p in pts:
            if not isinstance(p, (int, np.integer)) or isinstance(p, bool) or not 0 <= p < self.coarse:
                raise ValueError(f"{self.joint.name}: trajectory point {p!r} is not a coarse cell 0..{self.coarse - 1}; "
                                 f"points are cell indices (or use degrees in a trajectory file)")
        if any(a == b for a, b in zip(pts, pts[1:])):
            raise ValueError(f"{self.joint.name}: trajectory {list(pts)} repeats a point back to back; drop the repeat")
        object.__setattr__(self, "points", tuple(int(p) for p in pts))
        object.__setattr__(self, "fine_threshold", topologies.check_fine_threshold(self.fine, self.fine_threshold))
        start = self.cell_centre_deg(pts[0]) if self.start_deg is None else float(self.start_deg)
        if not lo <= start <= hi:
            raise ValueError(f"{self.joint.name}: start angle {start:g}° is outside the range [{lo:g}, {hi:g}]°")
        object.__setattr__(self, "start_deg", start)
        if self.comparator_shunt_gain is not None:
            gain = self.comparator_shunt_gain
            if isinstance(gain, (str, bytes)) or not hasattr(gain, "__len__") or len(gain) != 2:
                raise ValueError(f"{self.joint.name}: comparator SHUNT gain {gain!r} must be a bias pair "
                                 f"(coarse, fine), e.g. (0, 20)")
            pair = BiasPair(*gain)
            object.__setattr__(self, "comparator_shunt_gain", (pair.coarse, pair.fine))

    @property
    def coarse_width_deg(self) -> float:
        return (self.range_deg[1] - self.range_deg[0]) / self.coarse

    @property
    def fine_width_deg(self) -> float:
        return self.coarse_width_deg / self.fine

    def cell_centre_deg(self, cell):
        """Centre (deg) of coarse cell `cell` (an index or an array of them)."""
        return self.range_deg[0] + (np.asarray(cell, dtype=float) + 0.5) * self.coarse_width_deg

    def cell_of_deg(self, angle_deg) -> int:
        """The coarse cell an angle (deg) lies in, clamped to the range."""
        return int(np.clip((angle_deg - self.range_deg[0]) // self.coarse_width_deg, 0, self.coarse - 1))

    @property
    def start_cell(self) -> int:
        """The coarse cell the joint starts in: the first command before the network speaks."""
        return self.cell_of_deg(self.start_deg)

    def modes(self) -> tuple:
        """Per point: +1 ahead upwards, −1 ahead downwards, 0 no shift (turning or last point)."""
        pts, out = self.points, []
        prev = self.start_deg
        for k, p in enumerate(pts):
            here = self.cell_centre_deg(p)
            direction = int(np.sign(here - prev)) if here != prev else 0
            nxt = int(np.sign(pts[k + 1] - p)) if k + 1 < len(pts) else 0
            out.append(direction if direction != 0 and nxt == direction else 0)
            prev = here
        return tuple(out)

    def network(self):
        comparator = parameters.COMPARATOR_CORE
        if self.comparator_shunt_gain is not None:
            comparator = comparator.with_values(DESC_IGAIN_P=self.comparator_shunt_gain)
        return topologies.interpolator(self.coarse, self.fine, self.offset, self.fine_threshold,
                                       boundary="clamp", bidirectional=True,
                                       core_parameters=(parameters.WTA_CORE, parameters.FINE_COMPARATOR_CORE,
                                                        comparator))


@dataclass(frozen=True)
class Coupling:
    """How positions and references reach the chip, as the ED-Scorbot's event-driven encoder
    would send them: whenever the robot enters another fine cell or the reference changes —
    and at least every `refresh_s` — each active one-hot input (robot coarse cell, robot fine
    cell, current reference) sends one hardware-protocol burst (`burst_spikes` spikes
    `burst_interval_s` apart). Bursts start at least `min_gap_s` apart, the time the network
    needs to settle after one (the sweeps' read-out)."""

    burst_spikes: int = 10
    burst_interval_s: float = 0.0
    """As the chip receives the hardware protocol's bursts (see experiments.protocol.HARDWARE)."""
    min_gap_s: float = 0.08
    refresh_s: float = 0.3
    """Longest time without a burst: the input rate while nothing changes is 1/refresh_s bursts/s."""
    holdoff_s: float = 0.1
    """After an advance, further `signal` spikes are ignored for this long."""
    stall_s: float = 5.0
    """No advance for this long ends the run: `completed: false`, joint held where it is commanded."""
    settle_s: float = 2.0
    """Simulated after the last point is reached, to measure the final error."""

    def __post_init__(self):
        for name in ("burst_interval_s", "min_gap_s", "refresh_s", "holdoff_s", "stall_s", "settle_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and (v > 0 or (v == 0 and name == "burst_interval_s"))):
                raise ValueError(f"coupling {name} = {v!r} must be a finite time > 0 (s)")
        if not isinstance(self.burst_spikes, int) or self.burst_spikes < 1:
            raise ValueError(f"coupling burst_spikes = {self.burst_spikes!r} must be an integer ≥ 1")
        if self.burst_spikes * self.burst_interval_s >= self.min_gap_s:
            raise ValueError(f"a burst of {self.burst_spikes} spikes {self.burst_interval_s * 1e3:g} ms apart does not "
                             f"fit in min_gap_s = {self.min_gap_s * 1e3:g} ms; lengthen min_gap_s or shorten the burst")
        if self.refresh_s < self.min_gap_s:
            raise ValueError(f"refresh_s = {self.refresh_s:g} s must be ≥ min_gap_s = {self.min_gap_s:g} s")


@njit(cache=True, nogil=True)
def fine_cell(count, counts_per_deg, lo_deg, fine_w_deg, n_cells):
    """The fine cell (0 .. C·F−1) an encoder count lies in, clamped to the range."""
    theta = (count - M.J_ENCODER_CENTRE) / counts_per_deg
    return min(max(int(np.floor((theta - lo_deg) / fine_w_deg)), 0), n_cells - 1)


@njit(cache=True, nogil=True)
def burst_due(cell, ref, sent_cell, sent_ref, since_steps, refresh_steps):
    """The coupling's rule (once the minimum gap has passed): burst on a new cell or reference, or to refresh."""
    return cell != sent_cell or ref != sent_ref or since_steps >= refresh_steps


@njit(cache=True, nogil=True)
def on_signal(k, n_points, t, last_adv, holdoff):
    """The trajectory source on a `signal` spike at t for point k: (counted, next k, completed).

    A signal within `holdoff` of the last advance is the same request again; the one for the
    last point completes the trajectory. Times in any one unit (steps or seconds)."""
    if t - last_adv < holdoff:
        return False, k, False
    if k + 1 >= n_points:
        return True, k, True
    return True, k + 1, False


@njit(cache=True, nogil=True)
def run_over(all_done, t, finished_at, after_steps):
    """(finished_at, stop?): a run stops `after_steps` after the step every joint was done."""
    if not all_done:
        return finished_at, False
    if finished_at < 0:
        return t, False
    return finished_at, t - finished_at >= after_steps


@njit(cache=True, nogil=True)
def _snn_loop(n_steps, dt_s, i0_A, joint_every, net, state,
              gap_steps, refresh_steps, burst_spikes, burst_steps, holdoff_steps, stall_steps, settle_steps,
              record_every,
              jp, js, lo_deg, fine_w_deg, coarse_w_deg, n_coarse, n_fine, dsr_per_deg,
              ch_ref, ch_rc, ch_rf, role, joint_of, index_of,
              points, modes, n_points,
              k_point, command, status, advance_step, advance_cell, n_adv,
              rec_theta, rec_cmd, rec_ref, rec_volt, spk_step, spk_id, n_spk):
    """Run until every joint has completed or stalled (+ settle), or n_steps pass; returns steps run.

    status[j]: RUNNING, COMPLETED (signal for its last point) or STALLED (no advance in stall_steps:
    it keeps its last command, inside its range)."""
    n_joints = jp.shape[0]
    n_neur = state[0].shape[0]
    spiked, n_spiked = state[5], state[6]
    rc = np.zeros(n_joints, np.int64)
    rf = np.zeros(n_joints, np.int64)
    ref_ch = np.zeros(n_joints, np.int64)
    sent_cell = np.full(n_joints, -1, np.int64)  # what the last burst told the network
    sent_ref = np.full(n_joints, -1, np.int64)
    burst_at = np.full(n_joints, -refresh_steps, np.int64)
    last_adv = np.full(n_joints, -holdoff_steps, np.int64)  # the first signal counts at once
    finished_at = -1
    for t in range(n_steps):
        for j in range(n_joints):
            since = t - burst_at[j]
            if since >= gap_steps and t % joint_every == 0:
                cell = fine_cell(M.encoder_count(jp, js, j), jp[j, M.P_CPD], lo_deg[j], fine_w_deg[j],
                                 n_coarse[j] * n_fine[j])
                k = min(k_point[j], n_points[j] - 1)
                ref = ch_ref[j, modes[j, k] + 1, points[j, k]]
                if burst_due(cell, ref, sent_cell[j], sent_ref[j], since, refresh_steps):
                    rc[j], rf[j], ref_ch[j] = cell // n_fine[j], cell % n_fine[j], ref
                    sent_cell[j], sent_ref[j], burst_at[j] = cell, ref, t
                    since = 0
            if burst_steps == 0:  # the whole burst at once
                n_now = burst_spikes if since == 0 else 0
            else:
                n_now = 1 if since % burst_steps == 0 and since // burst_steps < burst_spikes else 0
            for _ in range(n_now):
                deliver(n_neur + ch_rc[j, rc[j]], t, net, state)
                deliver(n_neur + ch_rf[j, rf[j]], t, net, state)
                deliver(n_neur + ref_ch[j], t, net, state)
        network_step(t, dt_s, i0_A, net, state)
        for s in range(n_spiked[0]):
            i = spiked[s]
            if n_spk[0] < spk_step.shape[0]:
                spk_step[n_spk[0]] = t
                spk_id[n_spk[0]] = i
                n_spk[0] += 1
            j = joint_of[i]
            if role[i] == 1:
                command[j] = index_of[i]
            elif role[i] == 2 and status[j] == RUNNING:
                k = k_point[j]
                counted, k_point[j], completed = on_signal(k, n_points[j], t, last_adv[j], holdoff_steps)
                if counted:
                    advance_step[j, n_adv[j]] = t
                    advance_cell[j, n_adv[j]] = points[j, k]
                    n_adv[j] += 1
                    last_adv[j] = t
                if completed:
                    status[j] = COMPLETED
        if t % joint_every == 0:
            for j in range(n_joints):
                centre = lo_deg[j] + (command[j] + 0.5) * coarse_w_deg[j]
                v = M.spid_step(jp, js, j, centre * dsr_per_deg[j], M.encoder_count(jp, js, j), dt_s * joint_every)
                M.joint_step(jp, js, j, v, dt_s * joint_every)
                rec_volt[t // record_every, j] += v * joint_every / record_every
        if t % record_every == 0:
            r = t // record_every
            for j in range(n_joints):
                rec_theta[r, j] = np.rad2deg(js[j, M.S_THETA])
                rec_cmd[r, j] = command[j]
                rec_ref[r, j] = points[j, min(k_point[j], n_points[j] - 1)]
        all_done = True
        for j in range(n_joints):
            if status[j] == RUNNING:
                if t - last_adv[j] > stall_steps:
                    status[j] = STALLED
                else:
                    all_done = False
        finished_at, over = run_over(all_done, t, finished_at, settle_steps)
        if over:
            return t + 1
    return n_steps


@njit(cache=True, nogil=True)
def _baseline_loop(stepped, n_steps, dt_s, jp, js, targets_deg, dsr_per_deg, n_points, tol_deg, settle_steps,
                   period_steps, stall_steps, after_steps, record_every, points,
                   k_point, status, advance_step, advance_cell, n_adv, rec_theta, rec_cmd, rec_ref, rec_volt):
    """`direct`: next point once settled within tol_deg (records what it reached); `stepped`: next
    point every period, open loop (records what it issued; the first point at t = 0). Both
    complete once settled on the last point."""
    n_joints = jp.shape[0]
    calm = np.zeros(n_joints, np.int64)
    last_adv = np.zeros(n_joints, np.int64)
    finished_at = -1
    for t in range(n_steps):
        for j in range(n_joints):
            k = k_point[j]
            target = targets_deg[j, k]
            v = M.spid_step(jp, js, j, target * dsr_per_deg[j], M.encoder_count(jp, js, j), dt_s)
            M.joint_step(jp, js, j, v, dt_s)
            rec_volt[t // record_every, j] += v / record_every
            if status[j] != RUNNING:
                continue
            near = abs(np.rad2deg(js[j, M.S_THETA]) - target) < tol_deg
            slow = abs(np.rad2deg(js[j, M.S_OMEGA])) < J.STOP_SPEED_DEG_S
            calm[j] = calm[j] + 1 if near and slow else 0
            settled = calm[j] >= settle_steps
            last = k + 1 >= n_points[j]
            if stepped and not last and t - last_adv[j] >= period_steps:
                k_point[j] = k + 1
                advance_step[j, n_adv[j]], advance_cell[j, n_adv[j]] = t, points[j, k + 1]
                n_adv[j] += 1
                last_adv[j], calm[j] = t, 0
            elif settled and (last or not stepped):
                if not stepped:
                    advance_step[j, n_adv[j]], advance_cell[j, n_adv[j]] = t, points[j, k]
                    n_adv[j] += 1
                if last:
                    status[j] = COMPLETED
                else:
                    k_point[j] = k + 1
                last_adv[j], calm[j] = t, 0
            elif t - last_adv[j] > stall_steps:
                status[j] = STALLED
        if t % record_every == 0:
            r = t // record_every
            for j in range(n_joints):
                rec_theta[r, j] = np.rad2deg(js[j, M.S_THETA])
                rec_cmd[r, j] = points[j, k_point[j]]
                rec_ref[r, j] = points[j, k_point[j]]
        all_done = True
        for j in range(n_joints):
            all_done = all_done and status[j] != RUNNING
        finished_at, over = run_over(all_done, t, finished_at, after_steps)
        if over:
            return t + 1
    return n_steps


@dataclass(frozen=True, eq=False)
class LoopResult:
    """A closed-loop run: per-joint metrics, traces (1 ms), advances and (snn) the network's spikes."""

    tasks: tuple
    controller: str
    t_s: np.ndarray
    angle_deg: np.ndarray  # (samples, joints)
    command_cell: np.ndarray
    reference_cell: np.ndarray
    drive_V: np.ndarray  # PFM drive averaged over each 1 ms sample
    advances: tuple  # per joint: (times_s array, cells array)
    status: tuple  # per joint: "completed" / "stalled" / "timeout"
    metrics: tuple  # per joint dict (JSON-ready)
    spikes: object = None  # engine.SpikeRecord for snn
    chip: object = None
    settings: dict = field(default_factory=dict)

    def to_dict(self):
        rows = list(self.metrics)
        return rows[0] if len(rows) == 1 else {"controller": self.controller, "joints": rows}

    def plot(self, path):
        from . import plots
        return plots.loop_figure(self, path)


def _prepare(tasks):
    tasks = tuple(tasks)
    if not tasks:
        raise ValueError("a run needs at least one joint task")
    names = [t.joint.name for t in tasks]
    if len(set(names)) != len(names):
        raise ValueError(f"joint listed twice in one run: {names}; give each joint once")
    jp = np.stack([M.parameters(t.joint) for t in tasks])
    js = M.initial_state(len(tasks), [t.start_deg for t in tasks])
    max_pts = max(len(t.points) for t in tasks)
    points = np.zeros((len(tasks), max_pts), np.int64)
    modes = np.zeros((len(tasks), max_pts), np.int64)
    for j, t in enumerate(tasks):
        points[j, :len(t.points)] = t.points
        modes[j, :len(t.points)] = t.modes()
    n_points = np.array([len(t.points) for t in tasks], np.int64)
    return tasks, jp, js, points, modes, n_points


def run(tasks, controller="snn", seed=0, mismatch_cv=mismatch.DEFAULT_CV, coupling=Coupling(), dt_s=DEFAULT_DT_S,
        max_s=None) -> LoopResult:
    """Run `tasks` (JointTask per joint) in closed loop with `controller` (snn, direct, stepped)."""
    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; use one of {', '.join(CONTROLLERS)}")
    tasks, jp, js, points, modes, n_points = _prepare(tasks)
    n_j = len(tasks)
    if max_s is None:
        max_s = coupling.stall_s * (int(n_points.max()) + 1) + coupling.settle_s
    if not (np.isfinite(max_s) and max_s > 0):
        raise ValueError(f"max_s {max_s!r} must be a finite duration > 0 (s)")
    k_point = np.zeros(n_j, np.int64)
    status = np.zeros(n_j, np.int64)
    adv_step = np.full((n_j, int(n_points.max()) + 1), -1, np.int64)
    adv_cell = np.full_like(adv_step, -1)
    n_adv = np.zeros(n_j, np.int64)
    dsr_per_deg = np.array([t.joint.dsr_per_deg for t in tasks])
    spikes = chip = None
    if controller == "snn":
        net = topologies.joints([t.network() for t in tasks]) if n_j > 1 else tasks[0].network()
        chip = from_spec(net, seed, mismatch_cv)
        sim = Simulator(chip, dt_s)
        joint_every = max(1, int(round(M.PHYSICS_DT_S / dt_s)))
        record_every = max(1, int(round(RECORD_DT_S / dt_s)))
        n_steps = int(round(max_s / dt_s))
        prefixes = [f"j{j}." if n_j > 1 else "" for j in range(n_j)]
        max_c = max(t.coarse for t in tasks)
        max_f = max(t.fine for t in tasks)
        ch_ref = np.zeros((n_j, 3, max_c), np.int64)
        ch_rc = np.zeros((n_j, max_c), np.int64)
        ch_rf = np.zeros((n_j, max_f), np.int64)
        role = np.zeros(chip.n_neurons, np.int64)
        joint_of = np.zeros(chip.n_neurons, np.int64)
        index_of = np.zeros(chip.n_neurons, np.int64)
        for j, (t, pre) in enumerate(zip(tasks, prefixes)):
            for m, name in MODE_INPUTS.items():
                ch_ref[j, m + 1, :t.coarse] = chip.channels(pre + name)
            ch_rc[j, :t.coarse] = chip.channels(pre + "robot_coarse")
            ch_rf[j, :t.fine] = chip.channels(pre + "robot_fine")
            ids = chip.ids(pre + "inR")
            role[ids], joint_of[ids], index_of[ids] = 1, j, np.arange(t.coarse)
            sid = chip.ids(pre + "signal")
            role[sid], joint_of[sid] = 2, j
        command = np.array([t.start_cell for t in tasks], np.int64)
        n_rec = n_steps // record_every + 1
        rec = [np.zeros((n_rec, n_j)) for _ in range(4)]
        cap = 4_000_000
        spk_step, spk_id, n_spk = np.zeros(cap, np.int64), np.zeros(cap, np.int64), np.zeros(1, np.int64)
        steps = _snn_loop(
            n_steps, dt_s, limits.I0_A, joint_every, sim.net, sim.state,
            int(round(coupling.min_gap_s / dt_s)), int(round(coupling.refresh_s / dt_s)), coupling.burst_spikes,
            int(round(coupling.burst_interval_s / dt_s)),
            int(round(coupling.holdoff_s / dt_s)), int(round(coupling.stall_s / dt_s)),
            int(round(coupling.settle_s / dt_s)), record_every,
            jp, js, np.array([t.range_deg[0] for t in tasks]),
            np.array([t.fine_width_deg for t in tasks]), np.array([t.coarse_width_deg for t in tasks]),
            np.array([t.coarse for t in tasks], np.int64), np.array([t.fine for t in tasks], np.int64), dsr_per_deg,
            ch_ref, ch_rc, ch_rf, role, joint_of, index_of, points, modes, n_points,
            k_point, command, status, adv_step, adv_cell, n_adv, *rec, spk_step, spk_id, n_spk)
        from .engine import SpikeRecord
        spikes = SpikeRecord((spk_step[:n_spk[0]] + 1).astype(np.int32), spk_id[:n_spk[0]], dt_s, 0.0, steps * dt_s)
        step_s, n_rec_used = dt_s, (steps - 1) // record_every + 1
    else:
        step_s = M.PHYSICS_DT_S
        record_every = max(1, int(round(RECORD_DT_S / step_s)))
        n_steps = int(round(max_s / step_s))
        n_rec = n_steps // record_every + 1
        rec = [np.zeros((n_rec, n_j)) for _ in range(4)]
        targets = np.zeros(points.shape)
        for j, t in enumerate(tasks):
            targets[j, :len(t.points)] = [t.cell_centre_deg(p) for p in t.points]
        tol = np.min([t.fine_width_deg for t in tasks])  # within one fine cell, as the metrics
        if controller == "stepped":  # the first point is issued at t = 0
            adv_step[:, 0], adv_cell[:, 0], n_adv[:] = 0, points[:, 0], 1
        steps = _baseline_loop(
            controller == "stepped", n_steps, step_s, jp, js, targets, dsr_per_deg, n_points, tol,
            int(round(STOP_MIN_S / step_s)), int(round(STEPPED_PERIOD_S / step_s)),
            int(round(coupling.stall_s / step_s)), int(round(coupling.settle_s / step_s)), record_every, points,
            k_point, status, adv_step, adv_cell, n_adv, *rec)
        n_rec_used = (steps - 1) // record_every + 1
    theta, cmd, ref, volt = (r[:n_rec_used] for r in rec)
    t_s = np.arange(n_rec_used) * record_every * step_s
    advances = tuple((adv_step[j, :n_adv[j]] * step_s, adv_cell[j, :n_adv[j]].copy()) for j in range(n_j))
    names = {RUNNING: "timeout", COMPLETED: "completed", STALLED: "stalled"}
    st = tuple(names[int(s)] for s in status)
    metrics = tuple(_metrics(t, controller, t_s, theta[:, j], cmd[:, j], advances[j], st[j], js[j, M.S_LIMIT_HITS],
                             coupling) for j, t in enumerate(tasks))
    return LoopResult(tasks, controller, t_s, theta, cmd, ref, volt, advances, st, metrics, spikes, chip,
                      {"seed": seed, "mismatch_cv": mismatch_cv, "dt_s": dt_s})


START_MOVE_DEG = 1.0
"""The start of a run lasts until the joint has moved this far; slow spells before don't count."""


def count_stops(t_s, angle_deg):
    """Intervals slower than J.STOP_SPEED_DEG_S for ≥ STOP_MIN_S, not counting the start."""
    if len(t_s) < 3:
        return 0
    speed = np.abs(np.gradient(angle_deg, t_s))
    slow = speed < J.STOP_SPEED_DEG_S
    edges = np.flatnonzero(np.diff(np.concatenate([[0], slow.astype(int), [0]])))
    starts, ends = edges[::2], edges[1::2]
    long_enough = (t_s[np.minimum(ends, len(t_s)) - 1] - t_s[starts]) >= STOP_MIN_S
    moved = np.flatnonzero(np.abs(angle_deg - angle_deg[0]) > START_MOVE_DEG)
    first_move = moved[0] if moved.size else len(t_s)
    return int(np.sum(long_enough & (ends > first_move) & (starts > 0)))


def _metrics(task, controller, t_s, angle, command, advances, status, limit_hits, coupling):
    last = task.cell_centre_deg(task.points[-1])
    tol = task.fine_width_deg  # "ends within one fine cell of the last point"
    adv_t, adv_cells = advances
    # when the last point became the active reference: stepped records issues, the others arrivals
    n = len(task.points)
    k_before = n - 1 if controller == "stepped" else n - 2
    t_last_active = adv_t[k_before] if 0 <= k_before < len(adv_t) else 0.0
    speed = np.abs(np.gradient(angle, t_s)) if len(t_s) > 2 else np.zeros_like(angle)
    settled = (t_s >= t_last_active) & (np.abs(angle - last) < tol) & (speed < J.STOP_SPEED_DEG_S)
    # an advance counts only if the joint was there: inside the point's coarse cell (± a fine cell)
    at = np.clip(np.searchsorted(t_s, adv_t), 0, max(len(t_s) - 1, 0))
    lo_edge = task.range_deg[0] + np.asarray(adv_cells) * task.coarse_width_deg - tol
    early = int(np.sum((angle[at] < lo_edge) | (angle[at] > lo_edge + task.coarse_width_deg + 2 * tol))) \
        if len(t_s) and controller != "stepped" else 0  # stepped issues points blind: it claims no arrivals
    completed = status == "completed" and bool(settled.any()) and early == 0
    completion = float(t_s[np.argmax(settled)]) if completed else None
    end = np.searchsorted(t_s, completion) + 1 if completion is not None else len(t_s)
    jerk = np.gradient(np.gradient(np.gradient(angle[:end], t_s[:end]), t_s[:end]), t_s[:end]) if end > 3 else np.zeros(1)
    overshoot = 0.0
    modes = task.modes()
    prev = task.start_deg
    times = list(adv_t) + [t_s[-1] if len(t_s) else 0.0]
    for k, p in enumerate(task.points):  # overshoot past the points the joint must stop at
        centre = task.cell_centre_deg(p)
        d = np.sign(centre - prev)
        if modes[k] == 0 and d != 0 and k < len(times):
            t0 = adv_t[k - 1] if k >= 1 and k - 1 < len(adv_t) else 0.0
            window = (t_s >= t0) & (t_s <= times[k] + coupling.settle_s)
            if window.any():
                overshoot = max(overshoot, float(np.max((angle[window] - centre) * d)))
        prev = centre
    lo, hi = task.range_deg
    outside = int(np.sum((command < 0) | (command >= task.coarse))) + int(limit_hits)
    segments = np.diff(np.concatenate([[0.0], adv_t])).round(4).tolist()
    return {
        "joint": task.joint.name, "trajectory": list(task.points), "controller": controller,
        "completed": completed, "status": status,
        "reason": None if completed else (f"no signal for {coupling.stall_s:g} s: held at its last reference"
                                          if status == "stalled" else
                                          f"{early} point(s) requested before the joint was there" if early else
                                          "did not settle on the last point"),
        "reached": [int(c) for c in adv_cells], "premature_advances": early, "completion_s": completion,
        "stops": count_stops(t_s[:end + int(0.2 / RECORD_DT_S)], angle[:end + int(0.2 / RECORD_DT_S)]),
        "final_error_deg": float(abs(angle[-1] - last)) if len(angle) else None,
        "max_overshoot_deg": max(0.0, overshoot), "rms_jerk_deg_s3": float(np.sqrt(np.mean(jerk**2))),
        "limit_violations": outside, "segment_s": segments,
        "range_deg": [lo, hi], "coarse": task.coarse, "fine": task.fine, "offset": task.offset,
    }
