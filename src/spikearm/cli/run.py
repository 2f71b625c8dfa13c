"""`spikearm run`, `compare` and `demo`: the closed loop on simulated joints (or a robot)."""

import time
from pathlib import Path

import click

from .. import plots
from ..chip.interface import Target
from ..experiments.calibrate_chip import calibrated_tasks
from ..experiments.demo import compare_controllers, demo
from ..io import write_json
from ..loop.controllers import CONTROLLERS
from ..loop.coupling import Coupling, Status
from ..loop.faults import Faults
from ..loop.task import memory_task
from ..network.memory import Memory
from ..network.parameters import PRESETS
from ..scorbot import protocol as P
from ..scorbot import remote, transports
from .common import (
    CALIBRATED,
    CHIP,
    GIF,
    IDEAL_CHIP,
    MISMATCH,
    SEED,
    STOP_AT_TURNS,
    cli,
    copies,
    emit,
    loop_options,
    options,
    outputs,
    parse_gain,
    platform_cv,
    simulated,
    tasks,
)

ROBOT_OPTIONS = options(
    click.option("--robot", help="Drive a real robot (or the twin) in real time: udp://HOST[:PORT] or "
                                 "mqtt[s]://[USER@]BROKER[:PORT]/NAME (the user's password in "
                                 "$SPIKEARM_MQTT_PASSWORD or the file $SPIKEARM_MQTT_PASSWORD_FILE names; "
                                 "mqtts: TLS)."),
    click.option("--feedback-port", type=click.IntRange(1, 65535), default=P.UDP_FEEDBACK_PORT, show_default=True,
                 help="Local UDP port the robot streams its counters to (with --robot)."),
    click.option("--udp-interval-ms", type=float, default=None,
                 help=f"Shortest time between reference packets on the UDP link, ms (with --robot udp://; default "
                      f"{transports.UDP_MIN_INTERVAL_S * 1e3:g}, never below the bridge's {P.UDP_APPLY_S * 1e3:g} ms "
                      "apply time)."),
    click.option("--dialect", type=click.Choice(list(P.DIALECTS)), default=None,
                 help="The MQTT controller's family (with --robot mqtt://); default: told from its metainfo "
                      "(mocked_server must be named: its table is c-cpp's)."),
    click.option("--mqtt-ca", type=click.Path(dir_okay=False),
                 help="With --robot mqtts://: the CA certificate (PEM) the broker's is checked against "
                      "[the system's]."),
)


def _run(controller, link, faults, ideal_chip, memory_paths, coupling, seed, mismatch, joints, target=Target(),
         calibration=None, memory_target=Target()):
    """The run the options ask for: the memories' own points unless --trajectory/--file are given;
    with `calibration` (a calibrate-chip file) the paper's network as it sets it."""
    memories = [Memory.load(p) for p in memory_paths] or None
    own = memories and not (joints["trajectory"] or joints["file"])
    # a memory on another platform sends the DYNAP-SE2 its references as the host does
    k = copies(joints["preset"], joints["redundancy"], memory=bool(memories) and memory_target.kind == "model")
    if calibration is not None:
        if memories or joints["shunt_gain"] or joints["redundancy"] not in (None, 1):
            raise ValueError("--calibrated sets the paper's network (redundancy 1, its SHUNT gain and kicks) for a "
                             "trajectory the host sends: drop --memory, --comparator-shunt-gain and --redundancy")
        k = 1
    run_tasks = [memory_task(m, joints["offset"], joints["fine_threshold"], parse_gain(joints["shunt_gain"]), k)
                 for m in memories] if own else tasks(**{**joints, "redundancy": k})
    if calibration is not None:
        run_tasks = calibrated_tasks(calibration, run_tasks, seed, mismatch, target.kind)
    faults = Faults.parse(faults or "", seed=seed)
    return remote.closed_loop(run_tasks, controller, link, seed, mismatch, coupling, faults, memories, ideal_chip,
                              target, memory_target)


@cli.command("run")
@loop_options
@click.option("--controller", type=click.Choice(CONTROLLERS), default="snn", show_default=True)
@outputs("Write the metrics (JSON) here.", "Write the run's figure (PNG) here.")
@GIF
@ROBOT_OPTIONS
@click.option("--faults", help="Inject faults (snn, seeded by --seed), e.g. loss=0.05,spurious_hz=2,jitter_ms=0.5,"
                               "encoder_noise_counts=3,encoder_stuck_s=1.0@2.0,feedback_gap_s=0.8@3.0,drop_ref=0.02.")
@IDEAL_CHIP
@click.option("--memory", "memory_paths", multiple=True, type=click.Path(dir_okay=False),
              help="A memory file (`spikearm memory learn`) per joint: its memory on the chip gives the references, "
                   "the host sends only the cue. Without --trajectory/--file the memories' points are run.")
@click.option("--settle-s", "settle_s", type=click.FloatRange(min=0, min_open=True), default=Coupling.settle_s,
              show_default=True,
              help="Seconds run after the last point is reached, for the joint to settle there (a long move at full "
                   "drive winds the SPID's integrator up: it may need several seconds to come back).")
@click.option("--memory-chip", default="model", show_default=True,
              help="Where the --memory runs: model (on the chip, beside its joint) or pynn:nest|pynn:spinnaker (on "
                   "that platform, bridged to the joint's network on the chip model by AER events; docs/platforms.md).")
@STOP_AT_TURNS
@CHIP
@CALIBRATED
def run_cmd(controller, json_path, plot, gif, robot, feedback_port, udp_interval_ms, dialect, mqtt_ca, faults,
            ideal_chip, memory_paths, memory_chip, settle_s, stop_at_turns, chip, bitfile, calibration, seed, mismatch,
            **joints):
    """Closed loop: a trajectory on simulated ED-Scorbot joints (or a robot) under one controller;
    with --chip virtual|dynapse2 and --robot, the network on a board in the loop with the arm."""
    coupling = Coupling(settle_s=settle_s, stop_at_turns=stop_at_turns)
    t = time.perf_counter()
    link = transports.RobotLink.parse(robot, feedback_port, None if udp_interval_ms is None else udp_interval_ms / 1e3,
                                      dialect, mqtt_ca)
    target = Target.parse(chip, bitfile)
    result = _run(controller, link, faults, ideal_chip, memory_paths, coupling, seed, platform_cv(mismatch, target),
                  joints, target, calibration, Target.parse(memory_chip, option="--memory-chip"))
    elapsed = time.perf_counter() - t
    emit(result, json_path, plot, gif)
    turns = f"; turning points taken {result.settings.turns}" if result.settings.turns else ""
    click.echo(simulated(result.t_s[-1] if len(result.t_s) else 0.0, elapsed, result.settings.ideal_chip,
                         result.settings.chip, robot) + turns)
    for line in fixes(result):
        click.echo(line)


NOT_THE_CHIP = (Status.NO_FEEDBACK.label, Status.ENCODER_STUCK.label, Status.BOARD_SILENT.label,
                Status.INTERRUPTED.label)
"""Run ends a chip setting does not cause: the robot's feedback, its encoder, the board's link, the user."""


def fixes(result) -> list:
    """Per snn joint that did not complete: why, and the commands that fix it on this chip instance —
    the paper's network calibrated (calibrate-chip), or, with a memory or redundant units, tuned;
    for a run ended by its feedback, encoder, board or user, why only."""
    out = []
    for task, m in zip(result.tasks, result.metrics):
        if m.completed or result.controller != "snn":
            continue
        s = result.settings
        if m.status in NOT_THE_CHIP:
            injected = " (faults injected: --faults)" if s.faults.any else ""
            out.append(f"{task.joint.name} did not complete: {m.reason}{injected}; no chip setting changes that")
            continue
        lo, hi = task.range_deg
        where = (f"--joint {task.joint.name} --range {lo:g},{hi:g} --coarse {task.coarse} --fine {task.fine} "
                 f"--offset {task.offset} --seed {s.seed} --mismatch {s.mismatch_cv:g}")
        robust = "" if task.redundancy >= PRESETS["robust"] else " or run with --preset robust (the default)"
        if task.redundancy == 1 and not s.memories and task.kick_bits is None:
            fix = (f"Calibrate this chip: spikearm calibrate-chip {where} --out cal.json, then run with "
                   f"--calibrated cal.json")
        else:
            memory = " --memory-driven" if s.memories else ""
            fix = (f"Tune this chip's comparator: spikearm tune {where} --redundancy {task.redundancy}{memory}, then "
                   f"run with the --comparator-shunt-gain it finds")
            if any(row["joint"] == task.joint.name and row["design"] == "ignition" for row in s.memories):
                fix += (", or learn the memory with --design gated (an ignition memory ignores a comparator "
                        "answer of one signal spike)")
        out.append(f"{task.joint.name} did not complete: {m.reason}. {fix}{robust}")
    return out


@cli.command("compare")
@loop_options
@outputs("Write every controller's metrics (JSON).", "Write the side-by-side figure (PNG) here.")
def compare_cmd(json_path, plot, seed, mismatch, **joints):
    """Every controller (snn, lookahead, direct, stepped) on one trajectory, metrics side by side."""
    emit(compare_controllers(tasks(**joints), seed, mismatch), json_path, plot)


@cli.command("demo")
@click.option("--out", type=click.Path(file_okay=False), default="spikearm-demo", show_default=True,
              help="Folder for the figures and results.")
@SEED
@MISMATCH
def demo_cmd(out, seed, mismatch):
    """The paper's system end to end: the full-network sweep (C = F = 4), then the ascending
    trajectory on J1 in closed loop against the direct and stepped baselines, and a 4-joint run
    (each mismatched chip's comparator tuned first, as `spikearm tune` does)."""
    out = Path(out)
    t = time.perf_counter()
    result = demo(seed, mismatch)
    out.mkdir(parents=True, exist_ok=True)
    for name, content in result.json_files().items():
        write_json(out / name, content)
    for name, part in result.figures().items():
        plots.save(plots.plot(part), out / name)
    plots.save(plots.arm_animation(result.arm), out / "arm.gif")
    click.echo(result.summary())
    click.echo(f"done in {time.perf_counter() - t:.1f} s; wrote figures, JSON and arm.gif to {out}/")
