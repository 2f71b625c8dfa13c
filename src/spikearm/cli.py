"""The `spikearm` command: a thin layer over the library. Bad input gets one line, exit code 2."""

import sys
import time
from pathlib import Path

import click
import numpy as np

from . import plots
from .dynapse2.calibration import TABLES
from .dynapse2.mismatch import DEFAULT_CV
from .engine.simulator import DEFAULT_DT_S
from .experiments import montecarlo, recordings, robustness
from .experiments.memory import NOISE_RATES_HZ
from .io import write_json
from .loop.controllers import CONTROLLERS
from .loop.coupling import Coupling
from .loop.task import JointTask
from .network import topologies
from .scorbot import protocol as P
from .scorbot import transports, twin


def _settings(seed, mismatch, dt, ideal_chip=False):
    from .chip.settings import RunSettings
    from .dynapse2.mismatch import check_cv

    check_cv(mismatch)
    return RunSettings(seed=seed, mismatch_cv=mismatch, dt_s=dt, ideal_chip=ideal_chip)


SEED = click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
                    help="Mismatch seed (a frozen chip instance).")
MISMATCH = click.option("--mismatch", type=float, default=DEFAULT_CV, show_default=True,
                        help="Device mismatch coefficient of variation, in [0, 1).")


def _saved_as(kind):
    """A click callback refusing, before anything runs, a path `plots.save` would refuse for a `kind`."""
    return lambda ctx, param, path: path and plots.check_path(path, kind)


STOP_AT_TURNS = click.option(
    "--stop-at-turns", is_flag=True,
    help="Reach a turning point only once the joint stands still there, so it reverses from rest: smoother "
         "and slower (docs/robot.md); by default it reverses at speed. snn and lookahead, simulated joints.")
IDEAL_CHIP = click.option("--ideal-chip", is_flag=True,
                          help="Simulate beyond the chip's limits (CAM, cores, tags); the results say so.")


def _simulated(stop_s, elapsed_s, ideal_chip):
    """The closing line of a simulation: simulated and wall time (s), and an ideal chip if it was one."""
    ideal = " on an ideal chip (beyond the DYNAP-SE2's limits)" if ideal_chip else ""
    return f"simulated {stop_s:.2f} s{ideal} in {elapsed_s:.2f} s wall time"


def run_options(f):
    f = SEED(f)
    f = MISMATCH(f)
    f = click.option("--dt", type=float, default=DEFAULT_DT_S, show_default=True, help="Time step (s).")(f)
    f = click.option("--plot", type=click.Path(dir_okay=False), callback=_saved_as("figure"),
                     help="Write the raster plot (PNG) here.")(f)
    f = click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the results (JSON) here.")(f)
    return IDEAL_CHIP(f)


def _finish(result, plot, json_path, elapsed_s):
    if json_path:
        write_json(json_path, result.to_dict())
    if plot:
        plots.save(result.plot(), plot)
    click.echo(summarise(result))
    click.echo(_simulated(result.record.stop_s, elapsed_s, result.settings.ideal_chip))


def summarise(result) -> str:
    """A few lines telling what each case did."""
    lines = []
    for case in result.cases:
        if result.kind == "wta":
            winner = [i for i, c in enumerate(case["inner_counts"]) if c]
            lines.append(f"input {case['input']}: inner winners {winner} counts {case['inner_counts']}")
        elif result.kind == "comparator":
            lines.append(f"robot {case['robot']} reference {case['reference']}: output {case['output_counts']}")
        else:
            lines.append(f"robot c{case['robot_coarse']} f{case['robot_fine']} ref {case['reference']}: "
                         f"signal {case['signal_count']} inner {case['inner_counts']}")
    return "\n".join(lines)


@click.group()
def cli():
    """spikearm: spiking trajectory interpolation for event-driven robot arms on a DYNAP-SE2 model."""


@cli.group()
def sweep():
    """The paper's experiments, on the chip model, with the hardware stimulus protocol."""


@sweep.command("wta")
@click.option("--positions", type=int, default=4, show_default=True)
@click.option("--offset", type=int, default=1, show_default=True)
@click.option("--boundary", type=click.Choice(topologies.BOUNDARIES), default="wrap", show_default=True)
@run_options
def sweep_wta_cmd(positions, offset, boundary, seed, mismatch, dt, plot, json_path, ideal_chip):
    """Shifted WTA: one burst per input position."""
    from .experiments.sweeps import sweep_wta

    t = time.perf_counter()
    result = sweep_wta(positions, offset, boundary, _settings(seed, mismatch, dt, ideal_chip), progress=True)
    _finish(result, plot, json_path, time.perf_counter() - t)


@sweep.command("comparator")
@click.option("--positions", type=int, default=4, show_default=True)
@run_options
def sweep_comparator_cmd(positions, seed, mismatch, dt, plot, json_path, ideal_chip):
    """Coarse comparator: every robot/reference combination, with the biases of the authors'
    comparator experiment (core 2 with DENM_EGAIN_P (4,80), DEGA_IGAIN_P (2,40))."""
    from .experiments.sweeps import sweep_comparator

    t = time.perf_counter()
    result = sweep_comparator(positions, _settings(seed, mismatch, dt, ideal_chip), progress=True)
    _finish(result, plot, json_path, time.perf_counter() - t)


@sweep.command("interpolator")
@click.option("--coarse", type=int, default=4, show_default=True)
@click.option("--fine", type=int, default=4, show_default=True)
@click.option("--offset", type=int, default=1, show_default=True)
@click.option("--fine-threshold", type=int, default=None, help="Fine position that requests the next point [ceil(F/2)-1].")
@run_options
def sweep_interpolator_cmd(coarse, fine, offset, fine_threshold, seed, mismatch, dt, plot, json_path, ideal_chip):
    """Full network: robot sweeps coarse × fine; the reference advances on `signal`."""
    from .experiments.sweeps import sweep_interpolator

    t = time.perf_counter()
    result = sweep_interpolator(coarse, fine, offset, fine_threshold, _settings(seed, mismatch, dt, ideal_chip),
                                progress=True)
    _finish(result, plot, json_path, time.perf_counter() - t)


def _tuned(tasks, seed, mismatch):
    """`tasks` with their chips' comparator SHUNT gain tuned in closed loop (mismatched chips only)."""
    if mismatch == 0:
        return tasks
    from .experiments.tune import tune_comparator_shunt

    results = tune_comparator_shunt(tasks, seed, mismatch, progress=True)
    click.echo("tuned each chip's comparator SHUNT gain (spikearm tune): " + ", ".join(
        f"{r.task.joint.name} {'none found' if r.chosen is None else r.chosen}" for r in results))
    return [r.tuned(t) for r, t in zip(results, tasks)]


@cli.command()
@click.option("--out", type=click.Path(file_okay=False), default="spikearm-demo", show_default=True,
              help="Folder for the figures and results.")
@SEED
@MISMATCH
def demo(out, seed, mismatch):
    """The paper's system end to end: the full-network sweep (C = F = 4), then the ascending
    trajectory on J1 in closed loop against the direct and stepped baselines, and a 4-joint run
    (each mismatched chip's comparator tuned first, as `spikearm tune` does)."""
    from . import loop
    from .experiments.sweeps import sweep_interpolator
    from .robot.joints import JOINTS

    out = Path(out)
    t = time.perf_counter()
    sweep = sweep_interpolator(4, 4, 1, None, _settings(seed, mismatch, DEFAULT_DT_S), progress=True)
    write_json(out / "interpolator.json", sweep.to_dict())
    plots.save(sweep.plot(), out / "interpolator.png")
    reached = [c["reference"] for c in sweep.cases if c["signal_count"]]
    click.echo(f"full-network sweep: signal for references {reached} in {len(reached)} of {len(sweep.cases)} cases")
    tasks = _tuned([loop.JointTask(JOINTS["J1"], (0, 1, 2, 3), 4, 4, 1, (-60.0, 60.0))], seed, mismatch)
    results = [loop.run(tasks, c, seed, mismatch) for c in loop.CONTROLLERS]
    plots.save(results[0].plot(), out / "loop_J1_snn.png")
    plots.save(plots.side_by_side(results), out / "compare_J1.png")
    write_json(out / "compare_J1.json", {r.controller: r.to_dict() for r in results})
    click.echo(f"J1, ascending 0,1,2,3 (C = F = 4, offset 1; chip seed {seed}, mismatch CV {mismatch:g}):")
    click.echo(metrics_table(results))
    arm = _tuned([loop.JointTask(JOINTS[n], pts, 4, 4, 1, (-60.0, 60.0)) for n, pts in
                  (("J1", (0, 1, 2, 3)), ("J2", (0, 1, 2, 3)), ("J3", (0, 3, 1, 2)), ("J4", (0, 3, 1, 2)))],
                 seed, mismatch)
    multi = loop.run(arm, "snn", seed, mismatch)
    plots.save(multi.plot(), out / "loop_4joints.png")
    plots.save(plots.arm_animation(multi), out / "arm.gif")
    write_json(out / "loop_4joints.json", multi.to_dict())
    click.echo(f"four joints at once (snn; mismatch CV {mismatch:g} — `--mismatch 0` for the nominal chip):")
    click.echo(metrics_table([multi]))
    click.echo(f"done in {time.perf_counter() - t:.1f} s; wrote figures, JSON and arm.gif to {out}/")


def _comma_list(text, convert, fix, count=None):
    """`text`'s comma-separated values as `convert` makes them (exactly `count` if given), or the
    one-line error `fix`."""
    try:
        values = tuple(convert(v) for v in text.split(","))
    except ValueError:
        values = None
    if values is None or (count is not None and len(values) != count):
        raise ValueError(fix)
    return values


def _tasks(joint, trajectory, coarse, fine, offset, range_deg, fine_threshold, file, shunt_gain=None):
    """JointTasks from the command line or from a trajectory file (warnings printed, not raised)."""
    import warnings

    from . import trajectory_file
    from .loop import JointTask
    from .robot.joints import joint as joint_named

    if file:
        if shunt_gain:
            raise ValueError("--comparator-shunt-gain is per joint in a trajectory file: set "
                             "comparator_shunt_gain = [COARSE, FINE] in its [[joint]] table")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            tasks = trajectory_file.load(file)
        for w in caught:
            click.echo(f"spikearm: warning: {w.message}", err=True)
        return tasks
    if not trajectory:
        raise ValueError("no trajectory: give --trajectory 0,3,1,2 (coarse cells) or --file TRAJECTORY.toml")
    points = _comma_list(trajectory, int,
                         f"trajectory {trajectory!r} must be comma-separated coarse cell indices, e.g. 0,3,1,2")
    rng = _comma_list(range_deg, float, f"range {range_deg!r} must be two angles LOW,HIGH in degrees, e.g. -60,60",
                      count=2) if range_deg else None
    gain = _gain(shunt_gain)
    return [JointTask(joint_named(joint), points, coarse, fine, offset, rng, fine_threshold,
                      comparator_shunt_gain=gain)]


def _gain(text):
    return _comma_list(text, int, f"comparator SHUNT gain {text!r} must be a bias pair COARSE,FINE, e.g. 0,20",
                       count=2) if text else None


def _options(*options):
    """One decorator applying `options` in the order given (as they appear in --help)."""
    def apply(f):
        for opt in reversed(options):
            f = opt(f)
        return f
    return apply


JOINT_OPTIONS = dict(
    joint=click.option("--joint", default="J1", show_default=True, help="Joint J1..J6 (single-joint runs)."),
    coarse=click.option("--coarse", type=int, default=JointTask.coarse, show_default=True),
    fine=click.option("--fine", type=int, default=JointTask.fine, show_default=True),
    offset=click.option("--offset", type=int, default=JointTask.offset, show_default=True,
                        help="Cells commanded ahead (≥ 0)."),
    range=click.option("--range", "range_deg", help="Joint range split into cells, LOW,HIGH in deg [±45 inside limits]."),
    file=click.option("--file", type=click.Path(dir_okay=False), help="Multi-joint trajectory file (TOML)."),
    seed=SEED,
    mismatch=MISMATCH,
)
"""What says which joints run, and on which chip instance: shared by the loop commands and `tune`."""

joint_options = _options(*JOINT_OPTIONS.values())
loop_options = _options(
    JOINT_OPTIONS["joint"],
    click.option("--trajectory", help="Points as coarse cells, e.g. 0,3,1,2."),
    JOINT_OPTIONS["coarse"], JOINT_OPTIONS["fine"], JOINT_OPTIONS["offset"], JOINT_OPTIONS["range"],
    click.option("--fine-threshold", type=int, default=None, help="Fine cell that requests the next point."),
    JOINT_OPTIONS["file"], JOINT_OPTIONS["seed"], JOINT_OPTIONS["mismatch"],
    click.option("--comparator-shunt-gain", "shunt_gain",
                 help="Comparator core's DESC_IGAIN_P as COARSE,FINE [authors' 0,20]; `spikearm tune` "
                      "finds one for a chip instance."),
)


METRIC_COLUMNS = (("completed", "done"), ("completion_s", "time s"), ("stops", "stops"),
                  ("stops_beyond_turns", "stops off turns"),
                  ("final_error_deg", "final err °"), ("max_overshoot_deg", "overshoot °"),
                  ("rms_jerk_deg_s3", "RMS jerk °/s³"), ("limit_violations", "limit viol."))


def metrics_table(results) -> str:
    """One row per (controller, joint) with the closed-loop metrics."""
    head = f"{'controller':10s} {'joint':5s} " + " ".join(f"{label:>13s}" for _, label in METRIC_COLUMNS) + "  reached"
    rows = [head]
    for r in results:
        for m in r.metrics:
            cells = []
            for key, _ in METRIC_COLUMNS:
                v = getattr(m, key)
                cells.append(f"{'-' if v is None else (f'{v:.3g}' if isinstance(v, float) else str(v)):>13s}")
            rows.append(f"{r.controller:10s} {m.joint:5s} " + " ".join(cells) + f"  {m.reached}"
                        + (f"  ({m.reason})" if not m.completed and m.reason else ""))
    return "\n".join(rows)


@cli.command("run")
@loop_options
@click.option("--controller", type=click.Choice(CONTROLLERS), default="snn", show_default=True)
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the metrics (JSON) here.")
@click.option("--plot", type=click.Path(dir_okay=False), callback=_saved_as("figure"),
              help="Write the run's figure (PNG) here.")
@click.option("--gif", type=click.Path(dir_okay=False), callback=_saved_as("animation"),
              help="Write an animation of the arm (GIF) here.")
@click.option("--robot", help="Drive a real robot (or the twin) in real time: udp://HOST[:PORT] or "
                               "mqtt://BROKER[:PORT]/NAME.")
@click.option("--feedback-port", type=click.IntRange(1, 65535), default=P.UDP_FEEDBACK_PORT, show_default=True,
              help="Local UDP port the robot streams its counters to (with --robot).")
@click.option("--udp-interval-ms", type=float, default=None,
              help=f"Shortest time between reference packets on the UDP link, ms (with --robot udp://; default "
                   f"{transports.UDP_MIN_INTERVAL_S * 1e3:g}, never below the bridge's {P.UDP_APPLY_S * 1e3:g} ms apply time).")
@click.option("--dialect", type=click.Choice(list(P.DIALECTS)), default=None,
              help="The MQTT controller's family (with --robot mqtt://); default: told from its metainfo "
                   "(mocked_server must be named: its table is c-cpp's).")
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
@STOP_AT_TURNS
def run_cmd(controller, json_path, plot, gif, robot, feedback_port, udp_interval_ms, dialect, faults, ideal_chip,
            memory_paths, settle_s,
            stop_at_turns, seed, mismatch, **joints):
    """Closed loop: a trajectory on simulated ED-Scorbot joints (or a robot) under one controller."""
    from .dynapse2.mismatch import check_cv
    from .loop.faults import Faults
    from .loop.task import memory_task
    from .network.memory import Memory
    from .scorbot import remote

    check_cv(mismatch)
    faults = Faults.parse(faults or "", seed=seed)
    coupling = Coupling(settle_s=settle_s, stop_at_turns=stop_at_turns)
    memories = [Memory.load(p) for p in memory_paths] or None
    own = memories and not (joints["trajectory"] or joints["file"])  # the memories' own trajectories
    tasks = [memory_task(m, joints["offset"], joints["fine_threshold"], _gain(joints["shunt_gain"]))
             for m in memories] if own else _tasks(**joints)
    link = transports.RobotLink.parse(robot, feedback_port, None if udp_interval_ms is None else udp_interval_ms / 1e3,
                                      dialect)
    t = time.perf_counter()
    result = remote.closed_loop(tasks, controller, link, seed, mismatch, coupling, faults, memories, ideal_chip)
    elapsed = time.perf_counter() - t
    if json_path:
        write_json(json_path, result.to_dict())
    if plot:
        plots.save(plots.memory_loop_figure(result) if memories else result.plot(), plot)
    if gif:
        plots.save(plots.arm_animation(result), gif)
    click.echo(metrics_table([result]))
    click.echo(_simulated(result.t_s[-1], elapsed, result.settings.get("ideal_chip", False)))


@cli.command("compare")
@loop_options
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write every controller's metrics (JSON).")
@click.option("--plot", type=click.Path(dir_okay=False), callback=_saved_as("figure"),
              help="Write the side-by-side figure (PNG) here.")
def compare_cmd(json_path, plot, seed, mismatch, **joints):
    """Every controller (snn, lookahead, direct, stepped) on one trajectory, metrics side by side."""
    from . import loop
    from .dynapse2.mismatch import check_cv

    check_cv(mismatch)
    tasks = _tasks(**joints)
    results = [loop.run(tasks, c, seed, mismatch) for c in loop.CONTROLLERS]
    if json_path:
        write_json(json_path, {r.controller: r.to_dict() for r in results})
    if plot:
        plots.save(plots.side_by_side(results), plot)
    click.echo(metrics_table(results))


def _interval(v) -> str:
    return "-" if v["mean"] is None else f"{v['mean']:.3g} [{v['ci95'][0]:.3g}, {v['ci95'][1]:.3g}]"


def evaluation_table(evaluation) -> str:
    """One row per controller: completion rate and the mean [95 % interval] of each metric."""
    from .experiments.evaluate import SUMMARISED

    rows = [f"{'controller':10s} {'done':>5s} " + " ".join(f"{k:>26s}" for k in SUMMARISED)]
    for c, row in evaluation.to_dict()["controllers"].items():
        rows.append(f"{c:10s} {row['completion_rate']:5.0%} "
                    + " ".join(f"{_interval(row[k]):>26s}" for k in SUMMARISED))
    return "\n".join(rows)


@cli.command("evaluate")
@click.option("--trajectories", type=click.IntRange(min=1), default=20, show_default=True,
              help="Random trajectories (each with a turning point) per joint, seeded 0..N-1.")
@click.option("--seeds", type=click.IntRange(min=1), default=4, show_default=True,
              help="Chip instances (mismatch seeds 1..K) the snn controller runs each trajectory on.")
@click.option("--joints", default="J1", show_default=True,
              help="Joints, comma-separated, e.g. J1,J2 (their runs pooled).")
@JOINT_OPTIONS["coarse"]
@JOINT_OPTIONS["fine"]
@JOINT_OPTIONS["offset"]
@MISMATCH
@click.option("--tuned", is_flag=True, help="Tune each chip instance's comparator SHUNT gain first (spikearm tune).")
@click.option("--faults", help="Inject faults into every run (seeded per run), as spikearm run --faults; the "
                               "controllers without a chip meet those off the AER link.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the summary (JSON) here.")
@click.option("--plot", type=click.Path(dir_okay=False), callback=_saved_as("figure"),
              help="Write the distributions (PNG) here.")
@STOP_AT_TURNS
def evaluate_cmd(trajectories, seeds, joints, coarse, fine, offset, mismatch, tuned, faults, json_path, plot,
                 stop_at_turns):
    """Every controller on many random trajectories; snn on several chip instances."""
    from .dynapse2.mismatch import check_cv
    from .experiments.evaluate import evaluate
    from .loop.faults import Faults

    check_cv(mismatch)
    injected = Faults.parse(faults or "")
    names = _comma_list(joints, str.strip, f"joints {joints!r} must be joint names separated by commas, e.g. J1,J2")
    result = evaluate(names, trajectories, seeds, coarse, fine, offset, tuned, mismatch_cv=mismatch, progress=True,
                      faults=injected, coupling=Coupling(stop_at_turns=stop_at_turns))
    if json_path:
        write_json(json_path, result.to_dict())
    if plot:
        plots.save(result.plot(), plot)
    click.echo(evaluation_table(result))


@cli.command("arm-replay")
@click.option("--references", required=True, multiple=True, type=click.Path(dir_okay=False),
              help="References the host sent (SR file: m1..m4, elapsed_1, elapsed_2, exec_time).")
@click.option("--counters", required=True, multiple=True, type=click.Path(dir_okay=False),
              help="Encoder counters the arm reported (COUNT file: m1..m6, timestamp), one per --references.")
@click.option("--joints", default="J1,J2,J3,J4", show_default=True, help="Joints to replay, comma-separated.")
@click.option("--fit", is_flag=True, help="Fit the joints' table entries to every recording given (minutes) and "
                                          "print them.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the errors (JSON) here.")
@click.option("--plot", type=click.Path(dir_okay=False), callback=_saved_as("figure"),
              help="Write recorded against simulated angles (PNG) here.")
def arm_replay_cmd(references, counters, joints, fit, json_path, plot):
    """The joint model against a recording of the real arm: RMS and maximum angle error per joint."""
    from .experiments import arm_replay

    names = arm_replay.check_joints(_comma_list(
        joints, str.strip, f"joints {joints!r} must be joint names separated by commas, e.g. J1,J2"))
    if len(references) != len(counters) or (len(references) > 1 and not fit):
        raise ValueError(f"{len(references)} --references and {len(counters)} --counters: give one of each "
                         f"(several pairs only with --fit)")
    recordings = [arm_replay.Recording.read(r, c) for r, c in zip(references, counters)]
    if fit:
        for name in names:
            entry, before, after = arm_replay.fit(recordings, name)
            fields = arm_replay.FITTED + (("gravity_Nm",) if name in arm_replay.GRAVITY_JOINTS else ())
            click.echo(f"{name}: mean RMS error {before:.2f}° → {after:.2f}°; "
                       + ", ".join(f"{f} = {getattr(entry, f):.3g}" for f in fields))
        return
    result = arm_replay.replay(recordings[0], names)
    if json_path:
        write_json(json_path, result.to_dict())
    if plot:
        plots.save(result.plot(), plot)
    for name, e in result.errors().items():
        click.echo(f"{name}: RMS error {e['rms_error_deg']:.2f}°, max {e['max_error_deg']:.2f}°")


@cli.command("tune")
@joint_options
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the scan (JSON) here.")
@click.option("--memory", "with_memory", is_flag=True,
              help="Tune for runs whose references come from a trajectory memory on the chip (run --memory).")
def tune_cmd(joint, coarse, fine, offset, range_deg, file, seed, mismatch, json_path, with_memory):
    """Find a chip instance's comparator SHUNT gain in closed loop on the simulated joint(s).

    With --file its joints are tuned together, each on its own chip (their points are not used)."""
    from .dynapse2.mismatch import check_cv
    from .experiments.tune import tune_comparator_shunt, tuning_trajectories

    check_cv(mismatch)
    # the tuner sets each joint's points itself: any valid trajectory builds the tasks
    tasks = _tasks(joint, ",".join(map(str, tuning_trajectories(coarse)[0])), coarse, fine, offset, range_deg,
                   None, file)
    t = time.perf_counter()
    results = tune_comparator_shunt(tasks, seed, mismatch, progress=True, with_memory=with_memory)
    if json_path:
        write_json(json_path, results[0].to_dict() if len(results) == 1 else [r.to_dict() for r in results])
    click.echo(f"DESC_IGAIN_P (0, fine), closed loop, seed {seed}, CV {mismatch:g}: + every tuning trajectory completes")
    click.echo("      fine " + "".join(f"{f:>3d}" for f in results[0].fine_values))
    for r in results:
        chosen = "none" if r.chosen is None else f"{r.chosen[0]},{r.chosen[1]}"
        click.echo(f"{r.task.joint.name:>10s} " + "".join(f"{'+' if all(c) else '.':>3s}" for c in r.completed)
                   + f"   chosen: {chosen}")
    click.echo(f"({time.perf_counter() - t:.1f} s) run with --comparator-shunt-gain C,F, or in a trajectory file "
               "comparator_shunt_gain = [C, F] per joint")


def board_options(f):
    for opt in reversed([
        click.option("--coarse", type=int, default=4, show_default=True),
        click.option("--fine", type=int, default=4, show_default=True),
        click.option("--joints", type=click.IntRange(min=1), default=1, show_default=True),
        click.option("--chips", type=click.IntRange(1, 4), default=1, show_default=True),
        click.option("--no-monitor", is_flag=True, help="Use all 4 SRAM destinations (no monitoring)."),
    ]):
        f = opt(f)
    return f


@cli.command("capacity")
@board_options
def capacity_cmd(coarse, fine, joints, chips, no_monitor):
    """Chip resources the closed loop's network uses (as `spikearm run` builds it, offset 1), and
    the largest C, F, joints that fit."""
    from .hardware import capacity
    from .hardware.placement import Board, place

    placement = place(capacity.network(coarse, fine, joints, min(1, coarse - 2)), Board(chips, not no_monitor))
    click.echo(f"C={coarse} F={fine} joints={joints} on {chips} chip(s): "
               f"{placement.table.n_neurons} neurons, {len(placement.usage())} cores")
    click.echo(f"{'chip':>4} {'core':>4} {'neurons':>7} {'CAM max':>7} {'CAM total':>9} {'SRAM max':>8}")
    for u in placement.usage():
        click.echo(f"{u['chip']:4d} {u['core']:4d} {u['neurons']:7d} {u['cam_max']:7d} {u['cam_total']:9d} {u['sram_max']:8d}")
    for n_chips in (1, 4):
        parts = []
        for vary in ("coarse", "fine", "joints"):
            v = capacity.largest(vary, coarse, fine, joints, n_chips, not no_monitor)
            parts.append(f"{vary} {'none' if v is None else ('≥ ' + str(v) if v >= capacity.SEARCH_MAX else v)}")
        click.echo(f"largest that fit {n_chips} chip(s), the others held: " + ", ".join(parts))


@cli.command("export")
@board_options
@click.option("--offset", type=int, default=1, show_default=True, help="Cells commanded ahead (≥ 0).")
@click.option("--fine-threshold", type=int, default=None, help="Fine cell that requests the next point.")
@click.option("--file", type=click.Path(dir_okay=False), help="Export the network of this trajectory file's run "
                                                              "(TOML, as `spikearm run --file`).")
@click.option("--out", type=click.Path(dir_okay=False), required=True, help="Configuration file (JSON) to write.")
@click.option("--format", "fmt", type=click.Choice(["spikearm", "samna"]), default="spikearm", show_default=True,
              help="spikearm: the readable file; samna: in samna's cereal JSON shape (Dynapse2Configuration). "
                   "Unverified: no public source gives samna's parameter addresses (written as 0) or its full "
                   "parameter maps (only spikearm's are written), so from_json may drop or misplace parameters; "
                   "program a board with samna_board.apply instead (docs/configuration.md).")
@click.option("--memory", "memory_paths", multiple=True, type=click.Path(dir_okay=False),
              help="Memory files (`spikearm memory learn`), one per joint: export each joint with its memory, "
                   "as `spikearm run --memory` simulates it.")
def export_cmd(coarse, fine, joints, chips, no_monitor, offset, fine_threshold, file, out, fmt, memory_paths):
    """Place the closed loop's network on a board and write its DYNAP-SE2 configuration: the
    network `spikearm run` simulates with the same --file (or --memory), or --joints joints of --coarse × --fine."""
    from .hardware import capacity, configuration
    from .hardware.placement import Board, place
    from .loop.task import memory_task, network
    from .network.memory import Memory, with_memories

    memories = [Memory.load(p) for p in memory_paths]
    if memories:
        net = with_memories([memory_task(m, offset, fine_threshold).network() for m in memories],
                            [m.network() for m in memories])
    else:
        net = (network(_tasks(None, None, coarse, fine, offset, None, fine_threshold, file)) if file
               else capacity.network(coarse, fine, joints, offset, fine_threshold))
    placement = place(net, Board(chips, not no_monitor))
    configuration.write(out, configuration.export(placement), fmt)
    click.echo(f"wrote {out} ({fmt}): {placement.table.n_neurons} neurons on {len(placement.usage())} cores, "
               f"{int(placement.table.repeat.sum())} CAM entries, at most {int(placement.cam_used.max())} per neuron")


@cli.command("twin")
@click.option("--broker", default=f"127.0.0.1:{P.MQTT_PORT}", show_default=True, help="MQTT broker HOST:PORT.")
@click.option("--name", default=twin.NAME, show_default=True, help="Robot name (topic prefix).")
@click.option("--dialect", type=click.Choice(list(P.DIALECTS)), default=twin.DIALECT, show_default=True,
              help="Which controllers' units and metainfo to serve (see README, A real ED-Scorbot).")
@click.option("--udp-ref-port", type=click.IntRange(1, 65535), default=P.UDP_REF_PORT, show_default=True)
@click.option("--udp-feedback-port", type=click.IntRange(1, 65535), default=P.UDP_FEEDBACK_PORT, show_default=True)
@click.option("--feedback-host", default="127.0.0.1", show_default=True,
              help="Host the encoder counters go to over UDP (the bridge's fixed destination).")
@click.option("--udp-feedback-ms", type=click.FloatRange(1, 1000), default=twin.TICK_S * 1e3, show_default=True,
              help="Period of the UDP counters.")
@click.option("--udp-apply-ms", type=click.FloatRange(0, 1000), default=P.UDP_APPLY_S * 1e3, show_default=True,
              help="Time the bridge takes to apply one reference packet.")
@click.option("--home-s", type=click.FloatRange(0, 300), default=None,
              help="Home search time, s (J3, J2, J1, J4; mocked: J2, J3, J1); default the dialect's ("
                   + ", ".join(f"{name} {b.home_s:g}" for name, b in twin.BEHAVIOURS.items())
                   + "; the real arm takes 15 s or more).")
@click.option("--position-stream", is_flag=True, help="Extra: report the position on moved every 50 ms.")
@click.option("--error-replies", is_flag=True, help="Extra: answer refusals with error: true and a reason.")
@click.option("--faults", help="Faults on the arm's side (seeded by --seed): encoder_noise_counts, encoder_stuck_s, "
                               "feedback_gap_s (DURATION@START from the twin's start), drop_ref, jitter_ms.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of the faults' draws.")
def twin_cmd(broker, name, dialect, udp_ref_port, udp_feedback_port, feedback_host, udp_feedback_ms, udp_apply_ms,
             home_s, position_stream, error_replies, faults, seed):
    """Serve a simulated ED-Scorbot on the MQTT controller protocol and the UDP link, in real time."""
    from .loop.faults import Faults

    injected = Faults.parse(faults or "", seed=seed).on_the_arm()
    host, _, port = broker.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"broker {broker!r} must be HOST:PORT, e.g. 127.0.0.1:1883")
    extras = [e for e, on in zip(twin.EXTRAS, (position_stream, error_replies)) if on]
    served = twin.Twin((host, int(port)), name, udp_ref_port, udp_feedback_port, home_s=home_s, feedback_host=feedback_host,
                      dialect=dialect, extras=extras, udp_apply_s=udp_apply_ms / 1e3,
                      udp_feedback_period_s=udp_feedback_ms / 1e3, faults=injected).start()
    click.echo(f"twin {name} ({dialect}): MQTT {broker} (topics metainfo, {name}/commands, {name}/moved), "
               f"UDP references on :{udp_ref_port}, counters to {feedback_host}:{udp_feedback_port}; Ctrl-C stops")
    served.serve_forever()


@cli.command("yield")
@click.option("--network", type=click.Choice(montecarlo.NETWORKS), default="comparator", show_default=True,
              help="The paper's network whose sweep every instance must get right (C = F = 4, offset 1); loop: "
                   "J1's closed loop, every trajectory of a fixed suite (up, down, 0-3-1-2) completed in order.")
@click.option("--instances", type=click.IntRange(min=1), default=100, show_default=True,
              help="Mismatched chip instances per bias point (seeds 0 …).")
@click.option("--bias", "bias_axes", multiple=True, metavar="CORE:NAME=COARSE,LO:HI:STEP",
              help="A bias to sweep (fine values LO..HI inclusive), e.g. 2:DESC_IGAIN_P=0,10:40:5; once or twice.")
@click.option("--scheduler", default="local", show_default=True,
              help="local (a cluster of one process per core) or a Dask scheduler's address tcp://HOST:8786.")
@click.option("--workers", type=click.IntRange(min=1), help="Worker processes of the local cluster [one per core].")
@MISMATCH
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the yields (JSON) here.")
@click.option("--plot", type=click.Path(dir_okay=False), callback=_saved_as("figure"),
              help="Write the yield map (PNG) here.")
def yield_cmd(network, instances, bias_axes, scheduler, workers, mismatch, json_path, plot):
    """Monte Carlo yield on Dask: the share of chip instances with every case of the sweep right, per bias point."""
    axes = [montecarlo.BiasAxis.parse(b) for b in bias_axes]
    t = time.perf_counter()
    result = montecarlo.run_yield(network, axes, instances, mismatch, scheduler, workers, progress=True)
    report = result.to_dict()
    if json_path:
        write_json(json_path, report)
    if plot:
        plots.save(result.plot(), plot)
    for row in report["points"]:
        where = ", ".join(f"{k}={tuple(v)}" for k, v in row["biases"].items()) or "the network's own biases"
        click.echo(f"{where}: yield {row['yield']:.2f} (95 % {row['ci95'][0]:.2f}–{row['ci95'][1]:.2f}) "
                   f"over {row['instances']} instances")
    click.echo(f"({time.perf_counter() - t:.1f} s)")


@cli.command("robustness")
@click.option("--trajectories", type=click.IntRange(min=1), default=100, show_default=True,
              help="Random trajectories (3-6 points, with turns; trajectory k is the same in every campaign).")
@click.option("--seeds", type=click.IntRange(min=1), default=4, show_default=True, help="Chip instances (seeds 0 …).")
@click.option("--faults", "levels", multiple=True,
              help="A fault level, e.g. loss=0.05,spurious_hz=2 (repeat for several) [none].")
@click.option("--sweep", type=click.Choice(sorted(robustness.SWEEPS)),
              help="Sweep event loss (0-20 %) or spurious events (0-10 Hz) on top of the first --faults.")
@click.option("--tuned", is_flag=True, help="Tune each chip instance's comparator first (spikearm tune).")
@click.option("--joint", default=robustness.Campaign.joint, show_default=True)
@click.option("--coarse", type=int, default=robustness.Campaign.coarse, show_default=True)
@click.option("--fine", type=int, default=robustness.Campaign.fine, show_default=True)
@click.option("--offset", type=int, default=robustness.Campaign.offset, show_default=True)
@click.option("--range", "range_deg", default="-60,60", show_default=True, help="LOW,HIGH in deg.")
@MISMATCH
@click.option("--scheduler", default="local", show_default=True, help="local or tcp://HOST:8786.")
@click.option("--workers", type=click.IntRange(min=1), help="Worker processes of the local cluster [one per core].")
@click.option("--json", "json_path", type=click.Path(dir_okay=False),
              help="Write the report (JSON) here; finished runs are kept beside it until it is written (resume).")
@click.option("--plot", type=click.Path(dir_okay=False), callback=_saved_as("figure"),
              help="Write completion rate per fault level (PNG) here.")
def robustness_cmd(levels, sweep, json_path, plot, scheduler, workers, trajectories, seeds, range_deg, mismatch,
                   **cells):
    """A robustness campaign: random trajectories × chip instances per fault level, on Dask."""
    from .dynapse2.mismatch import check_cv
    from .loop.faults import Faults

    check_cv(mismatch)
    rng = _comma_list(range_deg, float, f"range {range_deg!r} must be two angles LOW,HIGH in degrees, e.g. -60,60",
                      count=2)
    faults = [Faults.parse(text) for text in levels] or [Faults()]
    if sweep:
        faults = robustness.swept(faults[0], sweep) + faults[1:]
    campaign = robustness.Campaign(range_deg=rng, mismatch_cv=mismatch, **cells)
    checkpoint = f"{json_path}.runs.jsonl" if json_path else None
    report = robustness.run_campaign(faults, trajectories, seeds, campaign, scheduler, workers, True, checkpoint)
    if json_path:
        write_json(json_path, report)
        Path(checkpoint).unlink()
    if plot:
        plots.save(plots.robustness_figure(report), plot)
    for level in report.get("levels", [report]):
        text = ",".join(f"{k}={v}" for k, v in level.get("faults", {}).items() if v not in (0, 0.0, None) and k != "seed")
        click.echo(f"{text or 'no faults':40s} completed {level['completion_rate']:.1%} "
                   f"(95 % {level['ci95'][0]:.1%}-{level['ci95'][1]:.1%}) of {level['runs']}; limit violations "
                   f"{level['limit_violations']}, premature {level['premature_advances']}, stopped {level['stalls']}, "
                   f"hangs {level['hangs']}")


@cli.command()
@click.option("--fit", is_flag=True, help="Refit the factors (several minutes) and print the new table.")
@click.option("--generations", type=click.IntRange(min=1), default=12, show_default=True)
@click.option("--table", "table_name", type=click.Choice(list(TABLES)),
              default="calibration", show_default=True,
              help="The table compared (calibration: the one in force; bounded: every factor within [0.2, 5] x "
                   "nominal; bounded-except-*: with those factors exempt; docs/model.md). --fit refits calibration "
                   "or, from it, bounded.")
@click.option("--ranges/--no-ranges", default=None,
              help="Profile each factor's objective for its range (about a minute) [on with --json].")
@click.option("--range-sweeps", is_flag=True,
              help="--ranges: score the paper's sweeps too, as the fit's last stage does: 1 per wrong case on the "
                   "nominal chip and MISMATCH_SEEDS (several minutes).")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the comparison (JSON) here.")
@click.option("--plot", "plot_dir", type=click.Path(file_okay=False),
              help="Write one raster per recording here: the chip's above the model's replay of it.")
@click.option("--recording", "own", type=click.Path(dir_okay=False),
              help="Compare this recording of one's own instead (the authors' file format and numbering).")
@click.option("--network", type=click.Choice(recordings.NETWORKS), default="wta",
              show_default=True, help="--recording: which of the authors' scripts made it (their biases).")
@click.option("--positions", type=int, default=4, show_default=True, help="--recording: WTA ring / comparator size.")
@click.option("--offset", default="1", show_default=True,
              help="--recording: shift, or one per joint (comma-separated) for several WTAs.")
@click.option("--joints", type=int, default=1, show_default=True, help="--recording: WTAs sharing core 0.")
@click.option("--coarse", type=int, default=4, show_default=True, help="--recording: interpolator C.")
@click.option("--fine", type=int, default=4, show_default=True, help="--recording: interpolator F.")
@click.option("--fine-threshold", type=int, default=None, help="--recording: interpolator f*.")
def calibrate(fit, generations, table_name, ranges, range_sweeps, json_path, plot_dir, own, network, positions, offset, joints,
              coarse, fine, fine_threshold):
    """Compare the chip model with the real-chip recordings: the two the table is fitted to and
    the held-out ones (or one's own); optionally refit the table first, and profile how far each
    factor may move before the fit to the recordings worsens (its range)."""
    from .chip.settings import RunSettings
    from .experiments import calibrate as cal

    if own:
        offsets = _comma_list(offset, int, f"offset {offset!r} must be integers separated by commas, e.g. 3 or 3,2,2,4")
        names = [recordings.of_network(own, network, positions, offsets, joints, coarse, fine, fine_threshold)]
    else:
        names = list(recordings.RECORDINGS)
    table = TABLES[table_name]
    if fit:
        if table_name == "bounded":
            table, final, stages = cal.fit_bounded(TABLES["calibration"], generations)
        elif table_name != "calibration":
            raise click.UsageError(f"--fit refits --table calibration or bounded, not {table_name} (docs/model.md "
                                   "gives how the others were fitted)")
        else:
            table, final, stages = cal.fit(table, generations)
        click.echo(f"fitted (cost {final:.4f}; per stage {', '.join(f'{c:.4f}' for c in stages)}):\n{table}")
    settings = RunSettings(mismatch_cv=0.0, calibration=table)
    if plot_dir:
        Path(plot_dir).mkdir(parents=True, exist_ok=True)
    report = []
    for name in names:
        replayed = recordings.replay(name, settings)  # once, for the comparison and the figure
        c = cal.recording_report(name, recordings.compare(name, settings, replayed))
        report.append(c)
        k, n = c["same_responders"]
        click.echo(f"{c['name']} ({'held out' if c['held_out'] else 'fitted'}): same responding neurons in "
                   f"{k / n:.0%} of {n} cases")
        for pop, rec in c["recorded"].items():
            sim = c["simulated"].get(pop, {"count": 0.0, "duration_ms": 0.0})
            click.echo(f"  {pop:10s} count chip {rec['count']:5.1f} model {sim['count']:5.1f} "
                       f"({sim['count'] / rec['count'] - 1:+.0%})   last spike chip {rec['duration_ms']:5.1f} ms "
                       f"model {sim['duration_ms']:5.1f} ms ({sim['duration_ms'] / max(rec['duration_ms'], 1.0) - 1:+.0%})")
        if plot_dir:
            out = Path(plot_dir) / f"{Path(c['name']).stem}.png"
            plots.save(recordings.plot(name, settings, replayed), out)
            click.echo(f"  raster: {out}")
    if own:
        if json_path:
            write_json(json_path, {"recordings": report})
        return
    chip, model = cal.chip_unit_spread(), cal.unit_spread(table)
    click.echo(f"spike-count spread across the units of a population (CV 0.2, {len(cal.SPREAD_SEEDS)} instances): "
               f"chip {chip:.1%}, model {model:.1%}")
    objective = cal.cost(table)
    nominal_errors, all_errors = cal.sweep_errors(table, [(0, 0.0)]), cal.sweep_errors(table)
    label = f"{table_name} refitted" if fit else table_name
    click.echo(f"table {label!r}: cost {objective:.4f} on the fitted recordings; paper's sweeps wrong cases: "
               f"{nominal_errors} on the nominal chip, {all_errors} with MISMATCH_SEEDS {cal.MISMATCH_SEEDS} (CV 0.2)")
    out = {"table": label, "factors": cal.factors_dict(table),
           "cost": objective, "sweep_errors": {"nominal": nominal_errors, "with_mismatched": all_errors}}
    if ranges is None:
        ranges = bool(json_path)
    if ranges:
        sweeps = [(0, 0.0)] + [(s, 0.2) for s in cal.MISMATCH_SEEDS] if range_sweeps else None
        profiles = cal.factor_ranges(table, sweeps=sweeps, progress=True)
        scored = "cost() over the fitted recordings" + (
            f" + {cal.SWEEP_ERROR_COST:g} per wrong case of the paper's sweeps on the nominal chip and on "
            f"MISMATCH_SEEDS {list(cal.MISMATCH_SEEDS)} at CV 0.2" if sweeps else
            " (no sweep term)")
        click.echo(f"factor ranges ({scored} within {cal.FACTOR_RANGE_MARGIN} of its value at the table; "
                   f"unbounded: no rise within x10^-{cal.PROFILE_DECADES}..x10^{cal.PROFILE_DECADES}):")
        side = lambda edge, value: "unbounded" if edge is None else f"{edge:.4g} (x{edge / value:.3g})"  # noqa: E731
        for name, p in profiles.items():
            low, high = p["range"]
            value = out["factors"][name]
            click.echo(f"  {name:26s} {value:10.4g}   {side(low, value):>22s} .. {side(high, value)}")
        out.update(factor_ranges={name: p["range"] for name, p in profiles.items()},
                   factor_range_margin=cal.FACTOR_RANGE_MARGIN,
                   factor_range_objective=f"experiments.calibrate.profile_objective: {scored}, one factor "
                                          "changed, the others held; neuron_mismatch: model / chip unit spread "
                                          f"within {list(cal.SPREAD_TOLERANCE)}",
                   factor_range_grid=[10.0 ** -cal.PROFILE_DECADES, 10.0 ** cal.PROFILE_DECADES],
                   factor_range_unbounded="null: the objective stays within the margin up to the grid's end "
                                          "(x factor_range_grid of the value): the recordings do not bound that side",
                   factor_profiles={name: p["profile"] for name, p in profiles.items()})
    else:
        out.update(factor_ranges=None, factor_ranges_computed=False)
    if json_path:
        write_json(json_path, {**out, "recordings": report, "unit_spread": {"chip": chip, "model": model}})


@cli.group()
def memory():
    """A spiking trajectory memory on the chip: learn it from a demonstration, measure its recall."""


@memory.command("learn")
@JOINT_OPTIONS["joint"]
@click.option("--trajectory", help="Points as coarse cells, e.g. 0,3,1,2.")
@click.option("--from-run", "from_run", type=click.Path(dir_okay=False),
              help="Learn the points a run reached (its JSON, `spikearm run --json`).")
@click.option("--from-counts", "from_counts", type=click.Path(dir_okay=False),
              help="Learn from the real arm's recorded motion (COUNT_*.csv: m1..m6, timestamp).")
@JOINT_OPTIONS["coarse"]
@JOINT_OPTIONS["fine"]
@JOINT_OPTIONS["range"]
@click.option("--neurons", type=int, default=None, help="Neurons per point [8].")
@click.option("--out", type=click.Path(dir_okay=False), required=True, help="Memory file (JSON) to write.")
def memory_learn_cmd(joint, trajectory, from_run, from_counts, coarse, fine, range_deg, neurons, out):
    """One-shot Hebbian learning of a demonstration into the memory's CAM entries."""
    from .experiments import memory as E
    from .loop.task import learn_memory
    from .network.memory import NEURONS_PER_POINT, RULE
    from .robot.joints import joint as joint_named

    given = [name for name, v in (("--trajectory", trajectory), ("--from-run", from_run),
                                  ("--from-counts", from_counts)) if v]
    if len(given) != 1:
        raise ValueError(f"give exactly one demonstration (--trajectory 0,3,1,2, --from-run RUN.json or "
                         f"--from-counts COUNT.csv), not {len(given) or 'none'}")
    template = _tasks(joint, "0,1", coarse, fine, JointTask.offset, range_deg, None, None)[0]
    if trajectory:
        points = _tasks(joint, trajectory, coarse, fine, JointTask.offset, range_deg, None, None)[0].points
    elif from_run:
        points = E.points_from_run(from_run, joint)
    else:
        points = E.demonstrated_points(template, *E.angles_from_counts(from_counts, joint_named(joint)))
    task = JointTask(template.joint, points, coarse, fine, range_deg=template.range_deg)
    mem = learn_memory(task, neurons or NEURONS_PER_POINT, source=given[0][2:])
    net = mem.network()
    from .dynapse2.table import check_cam, table

    check_cam(table(net))
    mem.save(out)
    click.echo(f"wrote {out}: {task.joint.name} points {list(points)} (C={coarse}, F={fine}), "
               f"{net.population('mem').size} memory neurons ({mem.neurons} per point), "
               f"{int(table(net).repeat.sum())} CAM entries; rule: {RULE}")


@memory.command("recall")
@click.option("--lengths", default="4,8,16", show_default=True, help="Path lengths (points), comma-separated.")
@click.option("--instances", type=click.IntRange(min=1), default=100, show_default=True,
              help="Chip instances (mismatch seeds 0..N-1) per length and CV.")
@click.option("--mismatch", "cvs", default=f"{DEFAULT_CV:g}", show_default=True,
              help="Mismatch CVs, comma-separated, each in [0, 1).")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the hit rates (JSON) here.")
@click.option("--plot", type=click.Path(dir_okay=False), callback=_saved_as("figure"),
              help="Write hit rate against mismatch (PNG) here.")
def memory_recall_cmd(lengths, instances, cvs, json_path, plot):
    """Recall hit rate (every point, in order, one per signal) without noise, by path length and mismatch."""
    from .dynapse2.mismatch import check_cv
    from .experiments import memory as E

    levels = _comma_list(cvs, float, f"mismatch {cvs!r} must be comma-separated CVs, e.g. 0,0.1,0.2")
    for cv in levels:
        check_cv(cv)
    ks = _comma_list(lengths, int, f"lengths {lengths!r} must be comma-separated point counts, e.g. 4,8,16")
    rates = {cv: E.hit_rates(ks, instances, cv) for cv in levels}
    if json_path:
        write_json(json_path, {"instances": instances, "hit_rate": {
            f"{cv:g}": {str(k): v for k, v in row.items()} for cv, row in rates.items()}})
    if plot:
        plots.save(plots.memory_mismatch_figure(rates, instances), plot)
    for cv, row in rates.items():
        for k, v in row.items():
            click.echo(f"{k:3d} points: hit rate {100 * v:.1f} % over {instances} instances at CV {cv:g}")


@memory.command("noise")
@click.option("--rates", default=",".join(f"{r:g}" for r in NOISE_RATES_HZ), show_default=True,
              help="Poisson noise rates (Hz), comma-separated.")
@click.option("--lengths", default="4,8,16", show_default=True, help="Path lengths (points), comma-separated.")
@click.option("--instances", type=click.IntRange(min=1), default=20, show_default=True,
              help="Chip instances per point of the curves.")
@MISMATCH
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the analysis (JSON) here.")
@click.option("--plot", type=click.Path(dir_okay=False), callback=_saved_as("figure"),
              help="Write the hit-rate figure (PNG) here.")
def memory_noise_cmd(rates, lengths, instances, mismatch, json_path, plot):
    """Recall hit rate against Poisson noise on the cue, the memory and the signal, by path length."""
    from .dynapse2.mismatch import check_cv
    from .experiments import memory as E

    check_cv(mismatch)
    hz = _comma_list(rates, float, f"rates {rates!r} must be comma-separated rates in Hz, e.g. 0,1,5,20")
    if any(not (np.isfinite(r) and r >= 0) for r in hz):
        raise ValueError(f"rates {rates!r}: every rate must be a finite number of Hz ≥ 0")
    ks = _comma_list(lengths, int, f"lengths {lengths!r} must be comma-separated point counts, e.g. 4,8,16")
    analysis = E.noise_analysis(hz, ks, instances, mismatch)
    if json_path:
        write_json(json_path, analysis.to_dict())
    if plot:
        plots.save(analysis.plot(), plot)
    for target, by_rate in analysis.by_target.items():
        click.echo(f"{target:>7s} noise: " + "; ".join(
            f"{r:g} Hz " + "/".join(f"{100 * v:.0f}" for v in row.values()) for r, row in by_rate.items())
            + f" % (lengths {'/'.join(map(str, ks))})")


def main(argv=None):
    try:
        cli.main(args=argv, prog_name="spikearm", standalone_mode=False)
    except click.exceptions.Abort:
        sys.exit(1)
    except click.ClickException as err:
        err.show()
        sys.exit(err.exit_code)
    except (ValueError, KeyError, RuntimeError, TimeoutError, PermissionError) as err:
        click.echo(f"spikearm: error: {err.args[0] if err.args else err}", err=True)
        sys.exit(2)
