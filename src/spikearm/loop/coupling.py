"""How the robot and the trajectory source talk to the chip, as compiled steps shared by every loop.

Per joint, the coupling sends the robot's one-hot position (coarse and fine cell) and the current
reference as AER bursts whenever the robot enters another fine cell or the reference changes (and
at least every `refresh_s`); it reads the inner ring's winner as the commanded cell and each
`signal` spike as "reference reached, send the next point". `coupled_step` is one network step of
that; the simulated loop interleaves it with the joint physics, the remote loop with the wire.
"""

from dataclasses import dataclass, replace
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from .._jit import jit, jit_inline
from ..dynapse2 import limits
from ..engine.kernel import deliver, network_step
from ..robot import model as M
from .faults import NO_FAULTS, Faults, FaultSteps
from .task import MODE_INPUTS


class Status(IntEnum):
    """Where a joint's run stands; a run ends when no joint is RUNNING (or its time is up)."""

    RUNNING = 0
    COMPLETED = 1
    STALLED = 2
    NO_FEEDBACK = 3
    ENCODER_STUCK = 4
    BOARD_SILENT = 5
    INTERRUPTED = 6

    @property
    def label(self) -> str:
        """The status as results report it (a run still RUNNING at its end timed out)."""
        return ("timeout", "completed", "stalled", "no feedback", "encoder stuck", "board silent", "interrupted")[self]


class Role(IntEnum):
    """What a neuron's spike means to the coupling."""

    OTHER = 0
    WINNER = 1  # an inner-ring neuron: its index is the commanded cell
    SIGNAL = 2  # the comparator's output: send the next point


@dataclass(frozen=True)
class Coupling:
    """Timing of the coupling: each active one-hot input sends `burst_spikes` spikes
    `burst_interval_s` apart, bursts start at least `min_gap_s` apart (the network's settling
    time) and at least every `refresh_s`."""

    burst_spikes: int = 10
    burst_interval_s: float = 0.0
    """As the chip receives the hardware protocol's bursts (see chip.settings.HARDWARE)."""
    min_gap_s: float = 0.08
    refresh_s: float = 0.3
    """Longest time without a burst: the input rate while nothing changes is 1/refresh_s bursts/s."""
    holdoff_s: float = 0.1
    """After an advance, further `signal` spikes are ignored for this long."""
    answer_s: float = 0.04
    """The network's answer to a burst: its winner and `signal` spikes are read only this long after
    the burst starts, and the commanded cell is the inner-ring neuron with the most spikes in it
    so far — a stray input event between bursts, or one in a burst's answer, is outvoted."""
    stall_s: float = 5.0
    """No progress for this long ends the run (`completed: false`, joint held where it is commanded):
    no advance, and the joint's coarse cell no closer to its reference's than it has been since
    (or since it last moved away: a joint that keeps leaving and re-entering the cell ends at the
    run's time bound instead)."""
    settle_s: float = 2.0
    """Simulated after the last point is reached, to measure the final error."""
    feedback_gap_s: float = 0.5
    """On a robot: longer without feedback ends the run, holding the last reference."""
    confirm_stops: bool = True
    """A point the joint stops at (a turn or the last) is reached when `signal` answers a second
    burst within `confirm_within_s` of the first answered one (the next burst is sent
    `confirm_after_s` after it). Such a point needs only the coarse comparator (its `stop` relay
    stands in for the fine one), whose robot input has no relay: one stray robot event meeting one
    reference burst would otherwise request it early. Off with a memory on the chip, which
    advances on the first `signal` spike itself."""
    confirm_after_s: float = 0.12
    """The confirming burst's delay: the output AND answers an identical burst again only after
    ≈ 0.1 s (its inhibition decays; J1 nominal, 0,3,1,2: 0.08 s no answer, 0.12 s answered). On 16
    random trajectories (nominal chip) 0.12 s and 0.3 s keep `snn` within 0.1 s of its exact
    policy; 0.15 s and 0.2 s miss a confirming answer on 4 and 2 of them (a refresh later)."""
    confirm_within_s: float = 1.0
    """How long a stop point's first answer waits for its second (a burst or two may go
    unanswered under event loss); later, the next answer counts as a first again."""
    stop_at_turns: bool = None
    """True: a turning point (a point between two moves in opposite directions) is reached only once
    the joint stands still there — its encoder count unchanged for `turn_still_s` — so that it
    reverses from rest, as the paper's robot "stops only at a change of direction"; until then its
    answers count as first ones (another burst follows). False: it reverses at speed, faster and
    less smooth (docs/robot.md, "Smoothness at turns"). None (the default): True wherever the run
    can tell the joint stands still (`decided`), else False."""
    turn_still_s: float = 0.01
    """Still, for `stop_at_turns`: the encoder count unchanged for this long (J1, 125.5 counts/°:
    slower than 0.8 °/s)."""

    def __post_init__(self):
        for name in ("burst_interval_s", "min_gap_s", "refresh_s", "holdoff_s", "answer_s", "stall_s", "settle_s",
                     "feedback_gap_s", "confirm_after_s", "confirm_within_s", "turn_still_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v)
                    and (v > 0 or (v == 0 and name == "burst_interval_s"))):
                raise ValueError(f"coupling {name} = {v!r} must be a finite time > 0 (s)")
        if self.confirm_after_s >= self.confirm_within_s:
            raise ValueError(f"confirm_after_s = {self.confirm_after_s:g} s must be shorter than confirm_within_s = "
                             f"{self.confirm_within_s:g} s, or no confirming answer ever counts; lengthen the window")
        if not isinstance(self.confirm_stops, bool):
            raise ValueError(f"coupling confirm_stops = {self.confirm_stops!r} must be True or False")
        if self.stop_at_turns not in (None, True, False):
            raise ValueError(f"coupling stop_at_turns = {self.stop_at_turns!r} must be True, False or None "
                             f"(wherever the run allows it)")
        if not isinstance(self.burst_spikes, int) or self.burst_spikes < 1:
            raise ValueError(f"coupling burst_spikes = {self.burst_spikes!r} must be an integer ≥ 1")
        if self.burst_spikes * self.burst_interval_s >= self.min_gap_s:
            raise ValueError(f"a burst of {self.burst_spikes} spikes {self.burst_interval_s * 1e3:g} ms apart does not "
                             f"fit in min_gap_s = {self.min_gap_s * 1e3:g} ms; lengthen min_gap_s or shorten the burst")
        if self.answer_s > self.min_gap_s:
            raise ValueError(f"answer_s = {self.answer_s:g} s must be ≤ min_gap_s = {self.min_gap_s:g} s: "
                             f"a burst's answer ends before the next burst")
        if self.refresh_s < self.min_gap_s:
            raise ValueError(f"refresh_s = {self.refresh_s:g} s must be ≥ min_gap_s = {self.min_gap_s:g} s")

    def decided(self, cannot: str = "") -> "Coupling":
        """This coupling with `stop_at_turns` decided for a run that cannot tell a joint stands still
        because of `cannot` (empty: it can): the default None becomes whether it can; True where it
        cannot is a one-line error."""
        if self.stop_at_turns is None:
            return replace(self, stop_at_turns=not cannot)
        if self.stop_at_turns and cannot:
            raise ValueError(f"--stop-at-turns waits at a turn until the joint stands still, which this run cannot "
                             f"tell: {cannot}; drop --stop-at-turns")
        return self

    @property
    def turns(self) -> str:
        """How a run on this coupling (decided) takes its turning points: "from rest" or "at speed"."""
        return "from rest" if self.stop_at_turns else "at speed"

    def max_s(self, n_points: int, coarse: int) -> float:
        """The longest a run of `n_points` on `coarse` cells may take (s): per point, a stall's time
        for each coarse cell the joint may come closer by (progress restarts the stall clock), plus
        one more and settling."""
        return self.stall_s * (n_points * coarse + 1) + self.settle_s

    def steps(self, dt_s: float, faults: Faults = NO_FAULTS) -> "CouplingSteps":
        """This timing, and `faults`, in steps of `dt_s`."""
        def n(v):
            return int(round(v / dt_s))
        return CouplingSteps(n(self.min_gap_s), n(self.refresh_s), self.burst_spikes, n(self.burst_interval_s),
                             n(self.holdoff_s), n(self.answer_s), n(self.stall_s), n(self.settle_s),
                             n(self.feedback_gap_s), self.confirm_stops, n(self.confirm_after_s),
                             n(self.confirm_within_s), max(1, n(self.turn_still_s)) if self.stop_at_turns else 0,
                             faults.steps(dt_s))


class CouplingSteps(NamedTuple):
    """Coupling timing in steps (see Coupling); `burst_every` 0 sends a whole burst in one step."""

    gap: int
    refresh: int
    burst_spikes: int
    burst_every: int
    holdoff: int
    answer: int
    stall: int
    settle: int
    watch: int  # a silent or frozen encoder this long ends the run
    confirm_stops: bool
    confirm_after: int
    confirm_within: int
    turn_still: int  # 0: turning points are not waited at (stop_at_turns off)
    faults: FaultSteps


class Wiring(NamedTuple):
    """Per joint: input channels of the reference (by mode + 1, cell), robot coarse and fine cells;
    per neuron: its Role, its joint and its index in its population."""

    ch_ref: np.ndarray
    ch_rc: np.ndarray
    ch_rf: np.ndarray
    role: np.ndarray
    joint_of: np.ndarray
    index_of: np.ndarray
    inputs: np.ndarray  # per joint, every input channel it has (padded with -1)
    n_inputs: np.ndarray


NOT_YET = 1 << 30
"""`Flow.closest` before the joint's first position after an advance: any distance is progress."""


class Flow(NamedTuple):
    """Per joint, what the coupling and the trajectory source know: point index, commanded cell,
    Status, what the last burst sent and when, the last advance and the last progress towards the
    reference, and the advances so far (step and point, (joints, points + 1))."""

    k_point: np.ndarray
    command: np.ndarray
    status: np.ndarray
    sent_cell: np.ndarray
    sent_ref: np.ndarray
    burst_at: np.ndarray
    last_adv: np.ndarray
    progress_at: np.ndarray  # step the joint last came closer to its reference's coarse cell
    closest: np.ndarray  # the fewest coarse cells between joint and reference since the last advance
    rc: np.ndarray
    rf: np.ndarray
    ref_ch: np.ndarray
    n_adv: np.ndarray
    advance_step: np.ndarray
    advance_cell: np.ndarray
    sensed: np.ndarray  # the encoder count as the coupling and the SPID read it (faults included)
    last_count: np.ndarray
    still_since: np.ndarray  # step the sensed count last changed, or the drive was below STUCK_DRIVE_V
    moved_at: np.ndarray  # step the sensed count last changed
    spid_cell: np.ndarray  # the cell whose centre the SPID has as its reference
    ref_sent_at: np.ndarray
    votes: np.ndarray  # per joint and coarse cell, inner-ring spikes in the answer to the last burst
    pend_cmd: np.ndarray  # a winner delayed by jitter, due at pend_cmd_due (−1: none)
    pend_cmd_due: np.ndarray
    pend_sig_due: np.ndarray  # a signal delayed by jitter (−1: none)
    next_spurious: np.ndarray  # step of the joint's next spurious input event (−1: not drawn yet)
    confirm: np.ndarray  # the burst whose answer held a stop point's first signal (−1: none)
    passed: np.ndarray  # 1: the joint went past the point it should pass without its signal
    verdict: np.ndarray  # controllers.decided: will the joint's run complete (1), not (0), undecided (−1)


def new_flow(start_cells, max_points: int, max_coarse: int, cs: CouplingSteps) -> Flow:
    """The flow before the first step (joints of up to `max_coarse` cells): nothing sent, the
    first signal counts at once."""
    n = len(start_cells)
    full = lambda v: np.full(n, v, np.int64)  # noqa: E731
    return Flow(k_point=full(0), command=np.array(start_cells, np.int64), status=full(Status.RUNNING),
                sent_cell=full(-1), sent_ref=full(-1), burst_at=full(-cs.refresh), last_adv=full(-cs.holdoff),
                progress_at=full(0), closest=full(NOT_YET), rc=full(0), rf=full(0), ref_ch=full(0), n_adv=full(0),
                advance_step=np.full((n, max_points + 1), -1, np.int64),
                advance_cell=np.full((n, max_points + 1), -1, np.int64),
                sensed=np.zeros(n), last_count=np.full(n, -1.0), still_since=full(0), moved_at=full(0),
                spid_cell=np.array(start_cells, np.int64), ref_sent_at=full(-cs.refresh),
                votes=np.zeros((n, max_coarse), np.int64), pend_cmd=full(-1),
                pend_cmd_due=full(-1), pend_sig_due=full(-1), next_spurious=full(-1),
                confirm=full(-1), passed=full(0), verdict=full(-1))


SPIKES_AT_START = 1 << 16
"""A run's spike record starts with room for this many spikes (≈ 30 s of one joint's loop) and grows."""


class SpikeBuffer(NamedTuple):
    """The network's spikes as step and neuron, up to the buffer's length; `n[0]` held."""

    step: np.ndarray
    id: np.ndarray
    n: np.ndarray

    @staticmethod
    def empty(capacity: int | None = None) -> "SpikeBuffer":
        capacity = SPIKES_AT_START if capacity is None else capacity
        return SpikeBuffer(np.empty(capacity, np.int64), np.empty(capacity, np.int64), np.zeros(1, np.int64))

    def with_room(self, spikes: int) -> "SpikeBuffer":
        """This buffer if `spikes` more fit, else a copy of it with room for them and at least twice as long."""
        n, capacity = int(self.n[0]), self.step.shape[0]
        if n + spikes <= capacity:
            return self
        grown = SpikeBuffer.empty(max(2 * capacity, n + spikes))
        grown.step[:n], grown.id[:n], grown.n[0] = self.step[:n], self.id[:n], n
        return grown


@jit
def fine_cell(count, counts_per_deg, lo_deg, fine_w_deg, n_cells):
    """The fine cell (0 .. C·F−1) an encoder count lies in, clamped to the range."""
    theta = (count - M.J_ENCODER_CENTRE) / counts_per_deg
    return min(max(int(np.floor((theta - lo_deg) / fine_w_deg)), 0), n_cells - 1)


@jit
def read_position(j, t, count, drive_V, counts_per_deg, geo, wiring, traj, cs, flow):
    """Joint j's encoder `count` at step t into the coupling: as the loop reads it (`sense`), and on
    a reading that reaches the coupling, its fine cell observed (`observe`). Returns whether it did."""
    if not sense(j, t, count, drive_V, cs, flow):
        return False
    cell = fine_cell(flow.sensed[j], counts_per_deg, geo.lo_deg[j], geo.fine_w_deg[j], geo.n_coarse[j] * geo.n_fine[j])
    observe(j, t, cell, geo, wiring, traj, cs, flow)
    return True


@jit_inline
def mode(j, k, traj, flow):
    """How joint j's point k is approached: its mode (+1 up, −1 down, 0 stop there), or 0 once
    the joint has gone past a point it should have passed (its signal missed): it goes back to it."""
    return 0 if flow.passed[j] else traj.modes[j, k]


@jit
def observe(j, t, cell, geo, wiring, traj, cs, flow):
    """Joint j is in fine cell `cell` at step t: progress if its coarse cell is closer to the
    reference's than it has been since the last advance or since it last moved away; a point
    passed without its signal is then approached as one to stop at; start a burst if one is due —
    once the minimum gap has passed, on a new cell or reference, or to refresh."""
    k = min(flow.k_point[j], traj.n_points[j] - 1)
    off = cell // geo.n_fine[j] - traj.points[j, k]
    distance = abs(off)
    if distance < flow.closest[j]:
        flow.closest[j], flow.progress_at[j] = distance, t
    elif distance > flow.closest[j]:  # moved away (past a stop point): coming back is progress
        flow.closest[j] = distance
    if off * traj.modes[j, k] > 0:
        flow.passed[j] = 1
    since = t - flow.burst_at[j]
    if since < cs.gap:
        return
    ref = wiring.ch_ref[j, mode(j, k, traj, flow) + 1, traj.points[j, k]]
    confirming = flow.confirm[j] == flow.burst_at[j]  # the last burst's answer wants a second
    if confirming and since < cs.confirm_after:
        return  # held until the network can answer the same burst again
    if cell != flow.sent_cell[j] or ref != flow.sent_ref[j] or since >= cs.refresh or confirming:
        n_fine = geo.n_fine[j]
        flow.rc[j], flow.rf[j], flow.ref_ch[j] = cell // n_fine, cell % n_fine, ref
        flow.sent_cell[j], flow.sent_ref[j], flow.burst_at[j] = cell, ref, t
        flow.votes[j, :] = 0


@jit
def on_signal(j, t, traj, cs, flow):
    """A `signal` spike of joint j at step t: the next point — unless it comes within the hold-off
    of the last advance (the same request again), or it is a stop point's first answer and
    `confirm_stops` asks for a second burst's, or a turning point's while the joint still moves
    and `stop_at_turns` waits for it to stand; the last point's completes the joint's run."""
    if t - flow.last_adv[j] < cs.holdoff:
        return
    k = flow.k_point[j]
    if (cs.confirm_stops or cs.turn_still) and mode(j, k, traj, flow) == 0 and flow.ref_ch[j] >= 0:
        first = flow.confirm[j]
        turn = 0 < k < traj.n_points[j] - 1 and traj.modes[j, k] == 0  # not the start, the end or a point passed
        moving = cs.turn_still > 0 and turn and t - flow.moved_at[j] < cs.turn_still
        unconfirmed = cs.confirm_stops and not (0 <= first < flow.burst_at[j]
                                                and flow.burst_at[j] - first <= cs.confirm_within)
        if moving or unconfirmed:
            flow.confirm[j] = flow.burst_at[j]  # a first answer: ask again
            return
    flow.confirm[j], flow.passed[j] = -1, 0
    flow.advance_step[j, flow.n_adv[j]] = t
    flow.advance_cell[j, flow.n_adv[j]] = traj.points[j, k]
    flow.n_adv[j] += 1
    flow.last_adv[j], flow.closest[j] = t, NOT_YET
    if k + 1 >= traj.n_points[j]:
        flow.status[j] = Status.COMPLETED
    else:
        flow.k_point[j] = k + 1


@jit
def seed_faults(seed):
    """Seed the draws of the injected faults (Numba's generator, this process)."""
    np.random.seed(seed)


@jit
def lost(p):
    """Whether an event lost with probability `p` is lost (this thread's generator)."""
    return p > 0.0 and np.random.random() < p


@jit
def late_s(jitter_ms):
    """How late an event with up to `jitter_ms` of jitter arrives (s, uniform)."""
    return np.random.random() * jitter_ms * 1e-3


@jit
def _input(channel, t, net, state, cs):
    """An input event to the chip at step t, unless the AER link loses it."""
    if not lost(cs.faults.loss):
        deliver(state.imem.shape[0] + channel, t, net, state)


@jit
def _spurious(j, t, net, state, wiring, cs, flow):
    """Joint j's spurious input events due at step t (Poisson over all its input channels)."""
    rate = cs.faults.spurious_per_step * wiring.n_inputs[j]
    if rate <= 0.0:
        return
    if flow.next_spurious[j] < 0:
        flow.next_spurious[j] = t + int(np.random.exponential(1.0 / rate))
    while flow.next_spurious[j] <= t:
        channel = wiring.inputs[j, np.random.randint(0, wiring.n_inputs[j])]
        deliver(state.imem.shape[0] + channel, t, net, state)
        flow.next_spurious[j] += 1 + int(np.random.exponential(1.0 / rate))


@jit
def _voted(j, cell, flow):
    """An inner-ring spike of `cell` in joint j's answer: whether `cell` now has the most votes."""
    flow.votes[j, cell] += 1
    for other in range(flow.votes.shape[1]):  # a plain loop: compiled without reference counting
        if flow.votes[j, other] > flow.votes[j, cell]:
            return False
    return True


@jit
def _read(i, t, wiring, traj, cs, flow):
    """The loop reads neuron i's spike at step t (lost, outside the answer to the last burst, late
    by the jitter, or at once)."""
    role = wiring.role[i]
    if role == Role.OTHER or lost(cs.faults.loss):
        return
    j = wiring.joint_of[i]
    if not 0 <= t - flow.burst_at[j] < cs.answer:  # < 0: a board's answer read after the next burst was planned
        return
    if role == Role.WINNER and not _voted(j, wiring.index_of[i], flow):
        return
    if cs.faults.jitter > 0:
        due = t + np.random.randint(0, cs.faults.jitter + 1)
        if role == Role.WINNER:
            flow.pend_cmd[j], flow.pend_cmd_due[j] = wiring.index_of[i], due
        elif flow.pend_sig_due[j] < 0:
            flow.pend_sig_due[j] = due
    elif role == Role.WINNER:
        flow.command[j] = wiring.index_of[i]
    elif flow.status[j] == Status.RUNNING:
        on_signal(j, t, traj, cs, flow)


@jit
def _arrivals(j, t, traj, cs, flow):
    """Joint j's late (jittered) events due at step t."""
    if 0 <= flow.pend_cmd_due[j] <= t:
        flow.command[j], flow.pend_cmd_due[j] = flow.pend_cmd[j], -1
    if 0 <= flow.pend_sig_due[j] <= t:
        flow.pend_sig_due[j] = -1
        if flow.status[j] == Status.RUNNING:
            on_signal(j, t, traj, cs, flow)


@jit_inline
def coupled_step(t, dt_s, net, state, wiring, traj, cs, flow, spikes):
    """One network step t: the burst spikes due, the chip, then each spike read (a winner sets its
    joint's command, a signal advances its trajectory); spikes kept while `spikes` has room."""
    for j in range(flow.k_point.shape[0]):
        _arrivals(j, t, traj, cs, flow)
        since = t - flow.burst_at[j]
        if cs.burst_every == 0:  # the whole burst at once
            n_now = cs.burst_spikes if since == 0 else 0
        else:
            n_now = 1 if since % cs.burst_every == 0 and since // cs.burst_every < cs.burst_spikes else 0
        for _ in range(n_now):
            _input(wiring.ch_rc[j, flow.rc[j]], t, net, state, cs)
            _input(wiring.ch_rf[j, flow.rf[j]], t, net, state, cs)
            if flow.ref_ch[j] >= 0:  # < 0: a memory on the chip drives the reference
                _input(flow.ref_ch[j], t, net, state, cs)
        _spurious(j, t, net, state, wiring, cs, flow)
    network_step(t, dt_s, limits.I0_A, net, state)
    for s in range(state.n_spiked[0]):
        i = state.spiked[s]
        if spikes.n[0] < spikes.step.shape[0]:
            spikes.step[spikes.n[0]] = t
            spikes.id[spikes.n[0]] = i
            spikes.n[0] += 1
        _read(i, t, wiring, traj, cs, flow)


STUCK_DRIVE_V = 10.0
"""An encoder frozen while its SPID drives at least this hard is stuck: above every joint's
breakaway drive (Coulomb friction and gravity over the torque per volt: J1 6.6 V, J2 8.0 V, J3
4.5 V, J4 0.1 V), below the 12 V a SPID reaches while its error grows."""


@jit
def sense(j, t, count, drive_V, cs, flow):
    """Joint j's encoder `count` at step t as the loop reads it (noise, a frozen window); returns
    whether a position reaches the coupling (not in a feedback gap). A count frozen for `cs.watch`
    steps while the drive stays at STUCK_DRIVE_V or more all along (a joint resting in its friction
    while its integrator winds up is not stuck), or a gap that long, ends the joint's run."""
    f = cs.faults
    if f.stuck_from <= t < f.stuck_to and flow.last_count[j] >= 0.0:
        count = flow.last_count[j]
    elif f.noise_counts > 0.0:
        count = float(np.round(count + np.random.normal(0.0, f.noise_counts)))
    flow.sensed[j] = count
    in_gap = f.gap_from <= t < f.gap_to
    if count != flow.last_count[j] and flow.last_count[j] >= 0.0 and not in_gap:
        flow.moved_at[j] = t  # as the host sees it: not the first reading, nothing in a feedback gap
    if count != flow.last_count[j] or abs(drive_V) < STUCK_DRIVE_V:
        flow.last_count[j], flow.still_since[j] = count, t
    elif flow.status[j] == Status.RUNNING and t - flow.still_since[j] >= cs.watch and abs(drive_V) >= STUCK_DRIVE_V:
        flow.status[j] = Status.ENCODER_STUCK
    if in_gap and t - f.gap_from >= cs.watch and flow.status[j] == Status.RUNNING:
        flow.status[j] = Status.NO_FEEDBACK
    return not in_gap


@jit
def spid_reference(j, t, cs, flow):
    """The cell whose centre joint j's SPID has as reference at step t: the commanded one, sent on
    each change and at least every refresh; each send may be lost (the SPID keeps the last)."""
    if flow.command[j] != flow.spid_cell[j] or t - flow.ref_sent_at[j] >= cs.refresh:
        flow.ref_sent_at[j] = t
        if not lost(cs.faults.drop_ref):
            flow.spid_cell[j] = flow.command[j]
    return flow.spid_cell[j]


@jit
def run_over(all_done, t, finished_at, after_steps):
    """(finished_at, stop?): a run stops `after_steps` after the step every joint was done."""
    if not all_done:
        return finished_at, False
    if finished_at < 0:
        return t, False
    return finished_at, t - finished_at >= after_steps


@jit_inline
def end_of_step(t, cs, flow, finished_at):
    """After step t: a running joint without an advance or progress for `cs.stall` steps has STALLED;
    returns run_over's (finished_at, stop?). A stuck encoder stops the run at once (its SPID
    would drive the joint into an end stop)."""
    all_done = True
    for j in range(flow.status.shape[0]):
        if flow.status[j] == Status.ENCODER_STUCK:
            return t, True
        if flow.status[j] == Status.RUNNING:
            if t - max(flow.last_adv[j], flow.progress_at[j]) > cs.stall:
                flow.status[j] = Status.STALLED
            else:
                all_done = False
    return run_over(all_done, t, finished_at, cs.settle)


@jit
def coupled_steps(t0, n_steps, dt_s, net, state, wiring, traj, cs, flow, spikes, finished_at):
    """`coupled_step` for steps t0 … t0 + n_steps − 1, each followed by `end_of_step`; stops early
    once the run is over. Returns (steps done, finished_at, over)."""
    for k in range(n_steps):
        coupled_step(t0 + k, dt_s, net, state, wiring, traj, cs, flow, spikes)
        finished_at, over = end_of_step(t0 + k, cs, flow, finished_at)
        if over:
            return k + 1, finished_at, True
    return n_steps, finished_at, False


@jit
def host_steps(t0, n_steps, ev_step, ev_id, traj, wiring, cs, flow, finished_at):
    """The coupling reading a chip's monitored events (steps `ev_step`, sorted, neurons `ev_id`)
    for steps t0 … t0 + n_steps − 1: per step the late arrivals, each event of that step read (one
    stamped before t0, received late, is read at t0), then `end_of_step` — what `coupled_step`
    does with the model's own spikes. Returns (steps done, events read, finished_at, over)."""
    k = 0
    for s in range(n_steps):
        t = t0 + s
        for j in range(flow.k_point.shape[0]):
            _arrivals(j, t, traj, cs, flow)
        while k < ev_step.shape[0] and ev_step[k] <= t:
            _read(ev_id[k], t, wiring, traj, cs, flow)
            k += 1
        finished_at, over = end_of_step(t, cs, flow, finished_at)
        if over:
            return s + 1, k, finished_at, True
    return n_steps, k, finished_at, False


def wiring(chip, tasks) -> Wiring:
    """The channels and neuron roles of `tasks`' network on `chip` (joint j's populations named
    `j{j}.…` when there are several)."""
    n_j = len(tasks)
    max_c, max_f = max(t.coarse for t in tasks), max(t.fine for t in tasks)
    w = Wiring(ch_ref=np.zeros((n_j, 3, max_c), np.int64), ch_rc=np.zeros((n_j, max_c), np.int64),
               ch_rf=np.zeros((n_j, max_f), np.int64), role=np.full(chip.n_neurons, Role.OTHER, np.int64),
               joint_of=np.zeros(chip.n_neurons, np.int64), index_of=np.zeros(chip.n_neurons, np.int64),
               inputs=np.full((n_j, 4 * max_c + max_f), -1, np.int64), n_inputs=np.zeros(n_j, np.int64))
    for j, t in enumerate(tasks):
        pre = f"j{j}." if n_j > 1 else ""
        for m, name in MODE_INPUTS.items():
            if pre + name in chip.input_slices:
                w.ch_ref[j, m + 1, :t.coarse] = chip.channels(pre + name)
            else:  # a memory's relays (network.memory): a code < 0 per reference, never sent, still
                # tells `observe` the trajectory moved on, so the next burst of the robot's position comes
                w.ch_ref[j, m + 1, :t.coarse] = -2 - ((m + 1) * t.coarse + np.arange(t.coarse))
        w.ch_rc[j, :t.coarse] = chip.channels(pre + "robot_coarse")
        w.ch_rf[j, :t.fine] = chip.channels(pre + "robot_fine")
        ids = chip.ids(pre + "inR")
        w.role[ids], w.joint_of[ids], w.index_of[ids] = Role.WINNER, j, np.arange(t.coarse)
        sid = chip.ids(pre + "signal")
        w.role[sid], w.joint_of[sid] = Role.SIGNAL, j
        mine = np.concatenate([w.ch_ref[j, :, :t.coarse].ravel(), w.ch_rc[j, :t.coarse], w.ch_rf[j, :t.fine]])
        mine = mine[mine >= 0]
        w.inputs[j, :len(mine)], w.n_inputs[j] = mine, len(mine)
    return w
