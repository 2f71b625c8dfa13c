"""The spiking closed loop on a robot over the wire: the chip model fed by the robot's measured
positions, its interpolated references sent back — over the UDP link or the MQTT controller
protocol. Per 10 ms tick: read the position, run the same coupled network steps as the simulated
loop (loop.coupling), send the commanded cell's centre as the reference."""

from dataclasses import replace
from typing import NamedTuple

import numpy as np

from .. import loop
from ..chip.bridge import BridgedChip
from ..chip.instance import from_spec
from ..chip.interface import ModelChip, Target, program
from ..chip.settings import RunSettings
from ..dynapse2 import mismatch
from ..engine import Simulator, SpikeRecord
from ..loop import coupling as C
from ..loop.controllers import Clock, Traces
from ..loop.coupling import Coupling, Status
from ..loop.faults import NO_FAULTS
from ..loop.results import LoopResult, LoopSettings
from ..loop.run import check_recalls, result
from ..loop.task import JointTask, comparators, geometry, network, trajectory
from ..platforms import pynn, pynn_memory
from ..progress import bar, log
from ..robot import joints as J
from . import onboard
from . import protocol as P
from .client import NoAnswer
from .pacing import TICK_S, Pacer, go_to_start
from .transports import (
    UDP_MIN_INTERVAL_S,
    RobotLink,
    SimulatedJoint,
)

LINK_REPEATS = "a robot link repeats its last report until the next comes, which looks the same as standing still"
"""Why a loop over a robot link reverses at speed at turns (Coupling.decided)."""
BOARD_LOOP = "a board's loop reads the joint only as a robot link reports it"
"""Why a loop on a board reverses at speed at turns."""


class _State(NamedTuple):
    """The remote loop's arrays, as the coupling steps take them."""

    geo: object
    wiring: C.Wiring
    traj: object
    cs: C.CouplingSteps
    flow: C.Flow
    spikes: C.SpikeBuffer
    traces: Traces


def closed_loop(tasks, controller="snn", robot: RobotLink | None = None, seed=0, mismatch_cv=mismatch.DEFAULT_CV,
                coupling=Coupling(), faults=NO_FAULTS, memories=None, ideal_chip=False, chip=Target(),
                memory_chip=Target()) -> LoopResult:
    """`tasks` in closed loop under `controller`: on the simulated joints (`robot` None; loop.run,
    which `memories` and `ideal_chip` are for), or, snn on one joint, on the robot `robot` links to
    — with the chip model, or on `chip` (a board, or the virtual one). `memory_chip` a PyNN
    platform: the memory runs there, bridged to the joint's network on the chip model (`bridged`)."""
    mismatch.check_cv(mismatch_cv)
    if memory_chip.kind != "model":
        return bridged(tasks, controller, robot, RunSettings(seed, mismatch_cv, ideal_chip=ideal_chip), coupling,
                       faults, memories, chip, memory_chip)
    if chip.kind != "model":
        return _on_board(tasks, controller, robot, RunSettings(seed, mismatch_cv, ideal_chip=ideal_chip), coupling,
                         faults, memories, chip)
    if robot is None:
        return loop.run(tasks, controller, seed, mismatch_cv, coupling, faults=faults, memories=memories,
                        ideal_chip=ideal_chip)
    if memories:
        raise ValueError("--memory runs on the simulated joints; drop --robot")
    if controller != "snn" or len(tasks) != 1:
        raise ValueError("--robot runs the snn controller on one joint; drop --controller/--file")
    if ideal_chip:
        raise ValueError("--robot runs the network a real chip holds; drop --ideal-chip")
    return run_remote(tasks[0], robot.opener(tasks[0]), seed=seed, mismatch_cv=mismatch_cv, faults=faults,
                      coupling=coupling)


def _on_board(tasks, controller, robot, settings, coupling, faults, memories, target) -> LoopResult:
    """The snn loop of one joint on a board (`target`) and the robot `robot` links to; on a PyNN
    backend without a robot, the simulated joint in lock step (SimulatedJoint, no wall clock)."""
    simulated = target.kind == "pynn" and robot is None
    if robot is None and not simulated:
        raise ValueError(f"--chip {target.kind} answers in real time: run it against a robot link, --robot "
                         f"udp://127.0.0.1 (start `spikearm twin` first for the simulated arm)")
    for bad, what in ((memories, "--memory"), (faults.any, "--faults (the board has its own)"),
                      (controller != "snn" or len(tasks) != 1, "--controller/--file: one joint under snn")):
        if bad:
            raise ValueError(f"--chip {target.kind} runs the snn loop of one joint; drop {what}")
    coupling = coupling.decided(BOARD_LOOP)
    link = SimulatedJoint(tasks[0].joint) if simulated else robot.opener(tasks[0])  # checked before programming
    board = program(network(tasks), settings, target)
    try:
        run_settings = LoopSettings(seed=settings.seed, mismatch_cv=settings.mismatch_cv, turns=coupling.turns)
        return onboard.run_on_chip(tasks[0], link, board, run_settings, coupling, paced=not simulated)
    finally:
        board.close()


def bridged(tasks, controller, robot, settings, coupling, faults, memories, chip, memory_chip) -> LoopResult:
    """The snn loop of one simulated joint whose memory runs on the PyNN platform `memory_chip`, bridged
    (chip.bridge) to the joint's network on the chip model, in lock step (no wall clock)."""
    if memory_chip.kind != "pynn":
        raise ValueError(f"--memory-chip {memory_chip.kind}: the memory runs on the chip with its joint (model) or "
                         f"on a PyNN platform, pynn:{' or pynn:'.join(pynn.BACKENDS)}")
    for bad, what in ((not memories or len(memories) != 1, "one --memory (a memory file of one joint)"),
                      (len(tasks) != 1 or controller != "snn", "one joint under snn (no --file, --controller)"),
                      (chip.kind != "model", "--chip model: the bridge runs the DYNAP-SE2 model"),
                      (robot is not None, "the simulated joint: no --robot"), (faults.any, "no --faults"),
                      (settings.ideal_chip, "the network a chip holds: no --ideal-chip")):
        if bad:
            raise ValueError(f"--memory-chip pynn:{memory_chip.backend} runs {what}")
    check_recalls(tasks[0], memories[0])
    coupling = coupling.decided(BOARD_LOOP)
    if coupling.min_gap_s <= pynn_memory.CUE_LEAD_S:
        raise ValueError(f"the memory on {memory_chip.backend} gets the robot's first position "
                         f"{pynn_memory.CUE_LEAD_S * 1e3:g} ms after its cue, inside min_gap_s: lengthen "
                         f"min_gap_s beyond it")
    joint = ModelChip.of(network(tasks), settings)
    link = BridgedChip(joint, pynn_memory.chip(memories[0], memory_chip.backend), coupling.burst_spikes,
                       pynn_memory.CUE_LEAD_S)
    try:
        run_settings = LoopSettings(seed=settings.seed, mismatch_cv=settings.mismatch_cv, turns=coupling.turns)
        return onboard.run_on_chip(tasks[0], SimulatedJoint(tasks[0].joint), link, run_settings, coupling,
                                   paced=False, memory=memories[0])
    finally:
        link.close()


def run_udp(task, host, ref_port=P.UDP_REF_PORT, feedback_port=P.UDP_FEEDBACK_PORT,
            min_interval_s=UDP_MIN_INTERVAL_S, **kw) -> LoopResult:
    """The `snn` controller driving `task`'s joint of a robot at `host` over the UDP link, a reference
    packet at most every `min_interval_s` (s; no faster than the bridge applies them)."""
    return run_remote(task, RobotLink("udp", host, ref_port, None, feedback_port, min_interval_s).opener(task), **kw)


def run_mqtt(task, host, port=P.MQTT_PORT, robot="EDScorbot", dialect=None, **kw) -> LoopResult:
    """The `snn` controller driving `task`'s joint through the controller protocol on a broker;
    the controller's `dialect` detected from its metainfo unless named."""
    return run_remote(task, RobotLink("mqtt", host, port, robot, dialect=dialect).opener(task), **kw)


def run_remote(task: JointTask, transport, seed=0, mismatch_cv=mismatch.DEFAULT_CV, coupling=Coupling(),
               max_s=None, paced=True, faults=NO_FAULTS) -> LoopResult:
    """The `snn` closed loop over `transport` (positions in, DSR references out; or a function that
    opens one), paced to the wall clock, with `faults` injected on this side of the link. A link
    that cannot be opened raises `client.Unreachable` (no run); a robot that stops answering ends
    the run with status "no feedback" and the reason."""
    coupling = coupling.decided(LINK_REPEATS)
    tasks = (task,)
    chip = from_spec(network(tasks), seed, mismatch_cv)
    sim = Simulator(chip)
    steps_per_tick = int(round(TICK_S / sim.dt_s))
    max_s = max_s or coupling.max_s(len(task.points), task.coarse)
    clock = Clock(int(round(max_s / sim.dt_s)), sim.dt_s, steps_per_tick, steps_per_tick)
    cs = coupling.steps(sim.dt_s, faults)
    st = _State(geometry(tasks), C.wiring(chip, tasks), trajectory(tasks), cs,
                C.new_flow([task.start_cell], len(task.points), task.coarse, cs), C.SpikeBuffer.empty(),
                Traces.empty(clock.n_steps // steps_per_tick + 1, 1))
    link = transport() if callable(transport) else transport  # Unreachable: no run, nothing sent
    t, reason, spikes = 0, None, st.spikes
    try:
        log.info("compiling the loop's steps (the first run on this machine only, about 20 s)")
        _compile(task, sim, st)
        if faults.any:
            C.seed_faults(faults.seed)
        pacer = Pacer(paced)
        go_to_start(link, task, coupling, pacer)
        log.info(f"running {task.joint.name} through {list(task.points)} in closed loop on {link.name}")
        task = replace(task, start_deg=task.cell_centre_deg(task.points[0]))
        t, reason, spikes = _ticks(link, task, coupling, clock, sim, st, pacer)
    except NoAnswer as err:  # silent from the start
        st.flow.status[0], reason = Status.NO_FEEDBACK, str(err)
    finally:
        link.close()
    n = spikes.n[0]
    record = SpikeRecord((spikes.step[:n] + 1).astype(np.int32), spikes.id[:n], sim.dt_s, 0.0, t * sim.dt_s)
    settings = LoopSettings(seed=seed, mismatch_cv=mismatch_cv, dt_s=sim.dt_s, faults=faults, transport=link.name,
                            redundancy=(task.redundancy,), comparators=comparators((task,)), turns=coupling.turns)
    return result((task,), "snn", clock, t, st.flow, st.traces, np.zeros(1), coupling, settings, record, chip,
                  reason)


def _compile(task, sim, st):
    """Compile (or load) every compiled step the ticks call, on scratch state, before the real-time loop."""
    scratch = C.new_flow([task.start_cell], len(task.points), task.coarse, st.cs)
    C.read_position(0, 0, float(J.ENCODER_CENTRE), 0.0, task.joint.counts_per_deg, st.geo, st.wiring, st.traj, st.cs,
                    scratch)
    C.coupled_steps(0, 0, sim.dt_s, sim.net, sim.state, st.wiring, st.traj, st.cs, scratch, st.spikes, -1)


def _ticks(link, task, coupling, clock, sim, st, pacer) -> tuple:
    """The loop itself, tick by tick, until the run is over, its time is up or feedback stops;
    returns the network steps run, if the robot fell silent why, and the network's spikes."""
    geo, wiring, traj, cs, flow, spikes, traces = st
    t, finished_at, over = 0, -1, False
    pacer.start()
    shown = bar(total=round(clock.n_steps * sim.dt_s), unit="s", desc=f"{task.joint.name} on the robot", leave=False)
    while not over and t < clock.n_steps:
        try:
            angle = link.angle_deg(coupling.feedback_gap_s)
        except NoAnswer as err:
            if flow.status[0] == Status.RUNNING:
                flow.status[0] = Status.NO_FEEDBACK
                return t, str(err), spikes
            break
        count = J.ENCODER_CENTRE + np.floor(angle * task.joint.counts_per_deg + 1e-6)
        # the robot's drive is not seen here: no stuck-encoder watch
        C.read_position(0, t, count, 0.0, task.joint.counts_per_deg, geo, wiring, traj, cs, flow)
        spikes = spikes.with_room(clock.joint_every * sim.chip.n_neurons)
        done, finished_at, over = C.coupled_steps(t, clock.joint_every, sim.dt_s, sim.net, sim.state, wiring, traj,
                                                  cs, flow, spikes, finished_at)
        link.command(round(task.cell_centre_deg(flow.command[0]) * task.joint.dsr_per_deg))
        r = t // clock.record_every
        traces.theta_deg[r, 0], traces.command[r, 0] = angle, flow.command[0]
        traces.reference[r, 0] = traj.points[0, min(flow.k_point[0], traj.n_points[0] - 1)]
        t += done
        if int(t * sim.dt_s) > shown.n:  # once a second: where the joint is, which point it heads for
            shown.update(int(t * sim.dt_s) - shown.n)
            shown.set_postfix_str(f"{angle:.1f}°, point {min(int(flow.k_point[0]), traj.n_points[0] - 1) + 1} of "
                                  f"{traj.n_points[0]}")
        pacer.wait(t * sim.dt_s)
    shown.close()
    return t, None, spikes
