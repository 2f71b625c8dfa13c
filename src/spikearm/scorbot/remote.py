"""The spiking closed loop on a robot over the wire: the chip model fed by the robot's measured
positions, its interpolated references sent back, in real time — over the UDP link or the MQTT
controller protocol."""

import time
from dataclasses import replace

import numpy as np

from .. import loop
from ..dynapse2 import mismatch
from ..dynapse2.build import from_spec
from ..engine import InputSpikes, Simulator, SpikeRecord
from ..engine.inputs import burst
from ..robot import joints as J
from .client import NoAnswer
from .transports import MqttTransport, UdpTransport

TICK_S = 0.01
"""The loop's wall-clock period: read feedback, step the network 10 ms, send the reference."""
FEEDBACK_GAP_S = 0.5
"""Longer without feedback ends the run: the last reference is held."""


def _go_to_start(transport, task, timeout_s=30.0):
    """Bring the joint to its first point's cell centre (as a simulated run starts), then return."""
    centre = task.cell_centre_deg(task.points[0])
    tol = task.fine_width_deg / 2
    deadline, previous, calm = time.monotonic() + timeout_s, None, 0
    while time.monotonic() < deadline:
        transport.command(round(centre * task.joint.dsr_per_deg))
        angle = transport.angle_deg(FEEDBACK_GAP_S)
        still = previous is not None and abs(angle - previous) < 0.02
        calm = calm + 1 if still and abs(angle - centre) < tol else 0
        if calm >= 20:
            return
        previous = angle
        time.sleep(TICK_S)
    raise TimeoutError(f"{task.joint.name} did not reach its first point ({centre:g}°) within {timeout_s:g} s; "
                       f"check the robot and its limits")


def run_udp(task, host, ref_port=25000, feedback_port=26000, **kw) -> loop.LoopResult:
    """The `snn` controller driving `task`'s joint of a robot at `host` over the UDP link."""
    return run_remote(task, UdpTransport(task, host, ref_port, feedback_port), **kw)


def run_mqtt(task, host, port=1883, robot="EDScorbot", **kw) -> loop.LoopResult:
    """The `snn` controller driving `task`'s joint through the controller protocol on a broker."""
    return run_remote(task, MqttTransport(task, host, port, robot), **kw)


def run_remote(task: loop.JointTask, transport, seed=0, mismatch_cv=mismatch.DEFAULT_CV, coupling=loop.Coupling(),
               max_s=None) -> loop.LoopResult:
    """The `snn` closed loop in real time over `transport` (positions in, DSR references out)."""
    chip = from_spec(task.network(), seed, mismatch_cv)
    sim = Simulator(chip)
    sim.run(sim.dt_s)  # compile (or load) the kernel now, not inside the real-time loop
    sim.reset()
    steps_per_tick = int(round(TICK_S / sim.dt_s))
    inr, signal = chip.ids("inR"), chip.ids("signal")[0]
    ch = {m: chip.channels(name) for m, name in loop.MODE_INPUTS.items()}
    rc_ch, rf_ch = chip.channels("robot_coarse"), chip.channels("robot_fine")
    modes, points = task.modes(), task.points
    max_s = max_s or coupling.stall_s * (len(points) + 1) + coupling.settle_s
    t_s, angles, cmds, refs, records = [], [], [], [], []
    adv_t, adv_c = [], []
    k, status, reason = 0, "timeout", None
    sent_cell = sent_ref = -1
    burst_at, last_adv, done_at = -1e9, -1e9, None
    command = task.start_cell
    pending = InputSpikes.empty()
    try:
        _go_to_start(transport, task)
        task = replace(task, start_deg=task.cell_centre_deg(points[0]))
        start = time.monotonic()
        while True:
            now = sim.time_s
            try:
                angle_now = transport.angle_deg(FEEDBACK_GAP_S)
            except NoAnswer:
                status, reason = "feedback lost", f"no feedback for {FEEDBACK_GAP_S:g} s: held the last reference"
                break
            count = J.ENCODER_CENTRE + np.floor(angle_now * task.joint.counts_per_deg + 1e-6)
            cell = loop.fine_cell(count, task.joint.counts_per_deg, task.range_deg[0],
                                  task.fine_width_deg, task.coarse * task.fine)
            kk = min(k, len(points) - 1)
            ref = int(ch[modes[kk]][points[kk]])
            since = round((now - burst_at) / sim.dt_s)
            if now - burst_at >= coupling.min_gap_s and loop.burst_due(cell, ref, sent_cell, sent_ref, since,
                                                                      round(coupling.refresh_s / sim.dt_s)):
                sent_cell, sent_ref, burst_at = cell, ref, now
                for channel in (rc_ch[cell // task.fine], rf_ch[cell % task.fine], ref):
                    pending = pending + burst(int(channel), now, coupling.burst_spikes, coupling.burst_interval_s)
            due = pending.times_s < now + TICK_S
            tick_in = InputSpikes(pending.times_s[due], pending.channels[due])
            pending = InputSpikes(pending.times_s[~due], pending.channels[~due])
            rec = sim.run(steps_per_tick * sim.dt_s, tick_in)
            records.append(rec)
            won = rec.ids[np.isin(rec.ids, inr)]
            if won.size:
                command = int(won[-1] - inr[0])
            counted = False
            if np.any(rec.ids == signal) and status == "timeout":
                k_was = k
                counted, k, completed = loop.on_signal(k, len(points), now, last_adv, coupling.holdoff_s)
                if counted:
                    adv_t.append(now)
                    adv_c.append(points[k_was])
                    last_adv = now
                if completed:
                    status, done_at = "completed", now
            if not counted and status == "timeout" and now - max(last_adv, 0.0) > coupling.stall_s:
                status, done_at = "stalled", now  # the metrics give the reason
            transport.command(round(task.cell_centre_deg(command) * task.joint.dsr_per_deg))
            t_s.append(now)
            angles.append(angle_now)
            cmds.append(command)
            refs.append(points[min(k, len(points) - 1)])
            if (done_at is not None and now - done_at >= coupling.settle_s) or now >= max_s:
                break
            delay = start + sim.time_s - time.monotonic()
            if delay > 0:
                time.sleep(delay)
    finally:
        transport.close()
    t = np.array(t_s)
    angle = np.array(angles)
    advances = (np.array(adv_t), np.array(adv_c, dtype=np.int64))
    state = status if status in ("completed", "stalled") else ("stalled" if status == "feedback lost" else status)
    metrics = loop._metrics(task, "snn", t, angle, np.array(cmds), advances, state, 0, coupling)
    if reason and not metrics["completed"]:
        metrics["reason"] = reason
    metrics["transport"] = transport.name
    record = SpikeRecord.join(records) if records else SpikeRecord(
        np.zeros(0, np.int32), np.zeros(0, np.int32), sim.dt_s, 0.0, sim.time_s)
    return loop.LoopResult((task,), "snn", t, angle[:, None], np.array(cmds)[:, None], np.array(refs)[:, None],
                           np.zeros((len(t), 1)), (advances,), (state,), (metrics,), record, chip,
                           {"seed": seed, "mismatch_cv": mismatch_cv, "transport": metrics["transport"]})
