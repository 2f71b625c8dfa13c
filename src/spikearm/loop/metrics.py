"""What a closed-loop run achieved for one joint: completion, stops, error, overshoot, jerk, limits."""

from dataclasses import asdict, dataclass

import numpy as np

from ..robot import joints as J
from .coupling import Coupling, Status

METRICS = (("completed", "done"), ("completion_s", "time s"), ("stops", "stops"),
           ("stops_beyond_turns", "stops off turns"), ("final_error_deg", "final err °"),
           ("max_overshoot_deg", "overshoot °"), ("rms_jerk_deg_s3", "RMS jerk °/s³"),
           ("limit_violations", "limit viol."))
"""The Metrics fields a run is judged by, with their short labels (column heads), in the order shown."""
RECORD_DT_S = 1e-3
"""Sampling interval of the recorded traces."""
STOP_MIN_S = 0.05
"""A joint slower than STOP_SPEED_DEG_S for at least this long has stopped."""
START_MOVE_DEG = 1.0
"""The start of a run lasts until the joint has moved this far; slow spells before don't count."""
STOP_TAIL_S = 0.2
"""Stops are counted up to this long after completion (a stop on the last point ends inside it)."""


@dataclass(frozen=True)
class Metrics:
    """One joint's run. Angles in degrees, times in seconds; `reached` the points whose arrival was
    signalled (stepped: issued), `segment_s` the time between advances; `reason` what kept it from
    completing (None: it completed, or it stopped in a way its traces do not bear out)."""

    joint: str
    trajectory: list
    controller: str
    completed: bool
    status: str
    reason: str | None
    reached: list
    premature_advances: int
    completion_s: float | None
    stops: int
    stops_beyond_turns: int
    final_error_deg: float | None
    max_overshoot_deg: float
    rms_jerk_deg_s3: float
    limit_violations: int
    segment_s: list
    range_deg: list
    coarse: int
    fine: int
    offset: int

    def to_dict(self) -> dict:
        """JSON-ready."""
        return asdict(self)


def stop_angles_deg(t_s, angle_deg) -> np.ndarray:
    """The mean angle (deg) of each interval slower than STOP_SPEED_DEG_S for ≥ STOP_MIN_S,
    not counting the start."""
    if len(t_s) < 3:
        return np.zeros(0)
    speed = np.abs(np.gradient(angle_deg, t_s))
    slow = speed < J.STOP_SPEED_DEG_S
    edges = np.flatnonzero(np.diff(np.concatenate([[0], slow.astype(int), [0]])))
    starts, ends = edges[::2], edges[1::2]
    long_enough = (t_s[np.minimum(ends, len(t_s)) - 1] - t_s[starts]) >= STOP_MIN_S
    moved = np.flatnonzero(np.abs(angle_deg - angle_deg[0]) > START_MOVE_DEG)
    first_move = moved[0] if moved.size else len(t_s)
    keep = long_enough & (ends > first_move) & (starts > 0)
    return np.array([angle_deg[a:b].mean() for a, b in zip(starts[keep], ends[keep])])


def _beyond_turns(task, stops_deg) -> int:
    """Stops outside the coarse cells (± one fine cell) of the turning points and the last point."""
    n = len(task.points)
    cells = [p for k, (p, m) in enumerate(zip(task.points, task.modes())) if m == 0 and (k > 0 or n == 1)]
    lo = task.range_deg[0] + np.asarray(cells) * task.coarse_width_deg - task.fine_width_deg
    hi = lo + task.coarse_width_deg + 2 * task.fine_width_deg
    inside = (stops_deg[:, None] >= lo[None]) & (stops_deg[:, None] <= hi[None])
    return int(np.sum(~inside.any(axis=1)))


def _waiting_for(task, controller, n_advances) -> str:
    """The point the joint was on its way to (stepped: the last one issued), as a phrase."""
    k = n_advances - (controller == "stepped")
    return f"point {k} (cell {task.points[k]})" if 0 <= k < len(task.points) else "settling on the last point"


def _explanations(task, controller, t_s, advances, status: Status, coupling: Coupling, early_cells, settled,
                  points_started) -> list:
    """What kept the run from completing, one phrase each, from what its traces show: none for a run
    that completed. A stall is explained only if the traces bear it out (no advance for `stall_s`
    before its settling); the host alone knows a feedback gap or a frozen encoder."""
    adv_t, _ = advances
    waiting = _waiting_for(task, controller, len(adv_t))
    out = []
    if status == Status.STALLED and len(t_s) > 1:
        silent_s = t_s[-1] - coupling.settle_s - (adv_t[-1] if len(adv_t) else 0.0)
        if silent_s >= coupling.stall_s - 2 * (t_s[1] - t_s[0]):  # the traces' end: within a sample or two
            out.append(f"no signal and no progress for {coupling.stall_s:g} s: held at its last reference, waiting "
                       f"for {waiting} {silent_s:.2f} s after {'its last advance' if len(adv_t) else 'the start'}")
    elif status == Status.NO_FEEDBACK:
        out.append(f"no feedback for {coupling.feedback_gap_s:g} s: held the last reference")
    elif status == Status.ENCODER_STUCK:
        out.append(f"encoder count frozen for {coupling.feedback_gap_s:g} s while the SPID drove the joint: "
                   f"run stopped before an end stop")
    elif status == Status.RUNNING:
        out.append(f"timed out: still running when the run stopped, waiting for {waiting}")
    if len(early_cells):
        out.append(f"{len(early_cells)} point(s) requested before the joint was there "
                   f"(cells {', '.join(str(int(c)) for c in early_cells)})")
    if status == Status.COMPLETED and not settled:
        out.append(f"did not settle on the last point within {coupling.settle_s:g} s (give it longer: --settle-s)")
    if points_started is not None and list(points_started) != list(range(len(task.points))):
        out.append(f"the memory's points started in the order {list(points_started)}, not one after the other")
    elif points_started is not None and status == Status.COMPLETED and list(advances[1]) != list(task.points):
        out.append(f"the memory held cells {[int(c) for c in advances[1]]} at the advances, not the points "
                   f"{list(task.points)} (it lagged or ran ahead of the comparator)")
    return out


def _max_overshoot_deg(task, t_s, angle, adv_t, settle_s) -> float:
    """The largest excursion past a point the joint must stop at (turns and the end), deg ≥ 0."""
    overshoot = 0.0
    modes = task.modes()
    prev = task.start_deg
    times = list(adv_t) + [t_s[-1] if len(t_s) else 0.0]
    for k, p in enumerate(task.points):
        centre = task.cell_centre_deg(p)
        d = np.sign(centre - prev)
        if modes[k] == 0 and d != 0 and k < len(times):
            t0 = adv_t[k - 1] if k >= 1 and k - 1 < len(adv_t) else 0.0
            window = (t_s >= t0) & (t_s <= times[k] + settle_s)
            if window.any():
                overshoot = max(overshoot, float(np.max((angle[window] - centre) * d)))
        prev = centre
    return max(0.0, overshoot)


def measure(task, controller, t_s, angle, command, advances, status: Status, limit_hits, coupling,
            reason=None, points_started=None) -> Metrics:
    """The metrics of `task`'s joint from its traces (time s, angle deg, commanded cell), its
    advances (times s, cells), final status, end-stop hits, (if known) why it ended early and (a
    memory run) the memory's points in the order they started: completed only if in order."""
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
    hi_edge = lo_edge + task.coarse_width_deg + 2 * tol
    early_cells = np.asarray(adv_cells)[(angle[at] < lo_edge) | (angle[at] > hi_edge)] \
        if len(t_s) and controller != "stepped" else np.zeros(0, int)  # stepped issues points blind: no arrivals
    early = len(early_cells)
    why = _explanations(task, controller, t_s, advances, status, coupling, early_cells, bool(settled.any()),
                        points_started)
    completed = status == Status.COMPLETED and not why
    completion = float(t_s[np.argmax(settled)]) if completed else None
    end = np.searchsorted(t_s, completion) + 1 if completion is not None else len(t_s)
    t_in = t_s[:end]
    jerk = np.gradient(np.gradient(np.gradient(angle[:end], t_in), t_in), t_in) if end > 3 else np.zeros(1)
    tail = end + int(STOP_TAIL_S / RECORD_DT_S)
    lo, hi = task.range_deg
    outside = int(np.sum((command < 0) | (command >= task.coarse))) + int(limit_hits)
    stops = stop_angles_deg(t_s[:tail], angle[:tail])
    return Metrics(
        joint=task.joint.name, trajectory=list(task.points), controller=controller,
        completed=completed, status=status.label, reason=None if completed else (reason or "; ".join(why) or None),
        reached=[int(c) for c in adv_cells], premature_advances=early, completion_s=completion,
        stops=len(stops), stops_beyond_turns=_beyond_turns(task, stops),
        final_error_deg=float(abs(angle[-1] - last)) if len(angle) else None,
        max_overshoot_deg=_max_overshoot_deg(task, t_s, angle, adv_t, coupling.settle_s),
        rms_jerk_deg_s3=float(np.sqrt(np.mean(jerk**2))), limit_violations=outside,
        segment_s=np.diff(np.concatenate([[0.0], adv_t])).round(4).tolist(),
        range_deg=[lo, hi], coarse=task.coarse, fine=task.fine, offset=task.offset)
