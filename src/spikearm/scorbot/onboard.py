"""The spiking closed loop with a chip that answers on its own clock — a DYNAP-SE2 board, or the
virtual one — and a robot over the wire: the paper's whole system.

Per 10 ms tick, on the wall clock: read the robot's position; if a burst is due, send it to the
chip stamped `chip.lead_us` ahead of its clock; wait for the tick's end; read every monitored
event the chip has answered with up to then (`coupling.host_steps`: the same decisions — answer
window, winner, `signal`, confirmations, stall watch — the model's loop makes from its own spikes);
send the commanded cell's centre as the reference. Each tick's latency budget is recorded; a
tick that overruns is counted. Ctrl-C, a silent board and a silent robot end the run alike: the
last reference held (nothing more is sent to the arm or the chip), the link closed (the chip by
whoever opened it), the result made with the reason.
"""

import time
from dataclasses import replace

import numpy as np

from ..chip.interface import BoardSilent, Chip
from ..chip.settings import on_grid
from ..engine import SpikeRecord
from ..loop import coupling as C
from ..loop.controllers import Clock, Traces
from ..loop.coupling import Coupling, Status
from ..loop.results import LATENCY_PARTS, Latency, LoopResult, LoopSettings
from ..loop.run import memory_rows, recalled_cells, result
from ..loop.task import JointTask, comparators, geometry, trajectory
from ..network import memory as memory_network
from ..robot import joints as J
from .client import NoAnswer
from .pacing import TICK_S, Pacer, go_to_start


def burst(j, t_play, wiring, cs, flow) -> tuple:
    """Joint j's burst starting at step `t_play`: (channels, steps) of the robot's coarse and fine
    cell and the reference (a memory's: not sent), `burst_spikes` each, `burst_every` steps apart."""
    channels = [wiring.ch_rc[j, flow.rc[j]], wiring.ch_rf[j, flow.rf[j]]] + ([flow.ref_ch[j]] if flow.ref_ch[j] >= 0
                                                                            else [])
    steps = t_play + np.arange(cs.burst_spikes) * cs.burst_every
    return np.tile(np.array(channels, np.int64), cs.burst_spikes), np.repeat(steps, len(channels))


class _Run:
    """One run's state: the coupling's arrays, the chip's step grid (`origin_us`, `step_us`), the
    events received but not yet read, and the traces and latency kept per tick."""

    def __init__(self, task, chip, coupling, max_s, dt_s, memory=None):
        self.task, self.chip, self.coupling, self.dt_s, self.memory = task, chip, coupling, dt_s, memory
        self.step_us = int(round(dt_s * 1e6))
        self.per_tick = int(round(TICK_S / dt_s))
        tasks = (task,)
        self.clock = Clock(int(round(max_s / dt_s)), dt_s, self.per_tick, self.per_tick)
        self.cs = coupling.steps(dt_s)
        self.geo, self.traj = geometry(tasks), trajectory(tasks)
        self.wiring = C.wiring(chip.layout, tasks)
        self.flow = C.new_flow([task.start_cell], len(task.points), task.coarse, self.cs)
        n_ticks = self.clock.n_steps // self.per_tick + 1
        self.traces = Traces.empty(n_ticks, 1)
        self.parts_ms, self.age_ms = np.full((len(LATENCY_PARTS), n_ticks), np.nan), np.full(n_ticks, np.nan)
        self.got = []  # (steps, ids) read
        self.pending = (np.zeros(0, np.int64), np.zeros(0, np.int64))
        self.t, self.tick, self.finished_at, self.overruns = 0, 0, -1, 0
        self.origin_us = 0  # the chip's µs of step 0: set when the loop starts (`start`)
        self._compile()

    def start(self) -> None:
        """Step 0 is now, on the chip's clock; with a memory, its cue is sent then and the robot's first
        position the chip's `cue_lead_s` later."""
        self.origin_us = on_grid(self.chip.now_us(), self.step_us)
        if self.memory is not None:
            cue = self.chip.layout.channels("cue")
            self.chip.send(np.repeat(cue, memory_network.CUE_SPIKES),
                           np.full(memory_network.CUE_SPIKES, self.origin_us + self.chip.lead_us))
            self.flow.burst_at[0] = int(round(self.chip.cue_lead_s / self.dt_s)) - self.cs.gap

    def _compile(self) -> None:
        """Compile (or load) the coupling's steps on scratch state, before the real-time loop."""
        scratch, none = C.new_flow([self.task.start_cell], len(self.task.points), self.task.coarse, self.cs), \
            np.zeros(0, np.int64)
        C.read_position(0, 0, float(J.ENCODER_CENTRE), 0.0, self.task.joint.counts_per_deg, self.geo, self.wiring,
                        self.traj, self.cs, scratch)
        C.host_steps(0, 1, none, none, self.traj, self.wiring, self.cs, scratch, -1)

    def step_of(self, t_us) -> np.ndarray:
        """The step an event stamped `t_us` (FPGA µs) falls in."""
        return -(-(np.asarray(t_us, np.int64) - self.origin_us) // self.step_us) - 1

    def once(self, link) -> bool:
        """One tick; returns whether the run is over."""
        task, chip, flow, cs = self.task, self.chip, self.flow, self.cs
        w0 = time.perf_counter()
        angle = link.angle_deg(self.coupling.feedback_gap_s)
        w1 = time.perf_counter()
        t_play = max(self.t, int(self.step_of(chip.now_us() + chip.lead_us)) + 1)
        count = J.ENCODER_CENTRE + np.floor(angle * task.joint.counts_per_deg + 1e-6)
        C.read_position(0, t_play, count, 0.0, task.joint.counts_per_deg, self.geo, self.wiring, self.traj, cs, flow)
        if flow.burst_at[0] == t_play:
            channels, steps = burst(0, t_play, self.wiring, cs, flow)
            chip.send(channels, self.origin_us + steps * self.step_us)
        w2 = time.perf_counter()
        end_us = self.origin_us + (self.t + self.per_tick) * self.step_us
        late = chip.now_us() > end_us + chip.margin_us  # the tick's work ran past the next tick's start
        self.overruns += late
        chip.wait_until(end_us)
        w3 = time.perf_counter()
        over = self._answer(end_us)
        w4 = time.perf_counter()
        link.command(round(task.cell_centre_deg(flow.command[0]) * task.joint.dsr_per_deg))
        w5 = time.perf_counter()
        r = self.tick
        self.traces.theta_deg[r, 0], self.traces.command[r, 0] = angle, flow.command[0]
        self.traces.reference[r, 0] = self.traj.points[0, min(flow.k_point[0], self.traj.n_points[0] - 1)]
        self.parts_ms[:, r] = np.array([w1 - w0, w2 - w1, w4 - w3, w5 - w4, (w2 - w0) + (w5 - w3)]) * 1e3
        self.tick += 1
        return over or self.t >= self.clock.n_steps

    def _answer(self, end_us) -> bool:
        """Read the chip's events up to `end_us` through the coupling; returns whether the run is over."""
        times_us, ids = self.chip.receive()
        if times_us.size:
            self.age_ms[self.tick] = (self.chip.now_us() - times_us.max()) * 1e-3
        steps = np.concatenate([self.pending[0], self.step_of(times_us)])
        ids = np.concatenate([self.pending[1], ids])
        order = np.argsort(steps, kind="stable")
        steps, ids = steps[order], ids[order]
        n_steps = int(self.step_of(end_us)) + 1 - self.t
        done, k, self.finished_at, over = C.host_steps(self.t, n_steps, steps, ids, self.traj, self.wiring, self.cs,
                                                       self.flow, self.finished_at)
        self.got.append((steps[:k], ids[:k]))
        self.pending = (steps[k:], ids[k:])
        self.t += done
        return over

    def record(self) -> SpikeRecord:
        """The chip's monitored spikes read in the run (steps stamped at their end, as the model's)."""
        steps = np.concatenate([s for s, _ in self.got] or [np.zeros(0, np.int64)])
        ids = np.concatenate([i for _, i in self.got] or [np.zeros(0, np.int64)])
        keep = (steps >= 0) & (steps < self.t)
        return SpikeRecord((steps[keep] + 1).astype(np.int32), ids[keep], self.dt_s, 0.0, self.t * self.dt_s)


def run_on_chip(task: JointTask, transport, chip: Chip, settings: LoopSettings = LoopSettings(),
                coupling=Coupling(), max_s=None, paced=True, memory=None) -> LoopResult:
    """The `snn` closed loop of `task` on `chip` (programmed with the loop's network, on its own
    clock) and the robot `transport` links to (or a function that opens one), on the wall clock;
    `settings` say which chip instance it is. The result holds the latency budget; a stop
    (Ctrl-C, BoardSilent, NoAnswer) keeps the reason; nothing more is sent to the chip, which stays
    open for the caller (another run, or close). `paced=False`
    (an unpaced model chip and a robot stepped in lock step) runs without the wall clock. `memory`
    (network.memory.Memory, on a chip.bridge.BridgedChip): the memory gives the references, the host
    sends its cue."""
    run = _Run(task, chip, coupling, max_s or coupling.max_s(len(task.points), task.coarse), settings.dt_s, memory)
    reason = None
    link = transport() if callable(transport) else transport  # Unreachable: no run, nothing sent
    try:
        go_to_start(link, task, coupling, Pacer(paced))
        run.start()
        while not run.once(link):
            pass
    except NoAnswer as err:
        if run.flow.status[0] == Status.RUNNING:
            run.flow.status[0], reason = Status.NO_FEEDBACK, str(err)
    except BoardSilent as err:
        run.flow.status[0], reason = Status.BOARD_SILENT, str(err)
    except KeyboardInterrupt:
        run.flow.status[0], reason = Status.INTERRUPTED, "stopped by Ctrl-C; the last reference is held"
    finally:
        link.close()
    latency = Latency(TICK_S * 1e3, run.parts_ms[:, :run.tick], run.age_ms[:run.tick], run.overruns)
    settings = replace(settings, transport=link.name, chip=chip.name, redundancy=(task.redundancy,),
                       comparators=comparators((task,)))
    spikes = run.record()
    if memory is not None:
        recalled = recalled_cells(run.flow, spikes, chip.layout, [memory])
        settings = replace(settings, memories=memory_rows((task,), [memory], recalled, chip.memory.name))
    out = result((task,), "snn", run.clock, max(run.t, 1), run.flow, run.traces, np.zeros(1), coupling,
                 settings, spikes, chip.layout, reason)
    return LoopResult(**{**out.__dict__, "latency": latency})
