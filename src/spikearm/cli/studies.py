"""The studies over many runs: `spikearm evaluate`, `robustness`, `yield`, `tune` and `arm-replay`."""

import time
from pathlib import Path

import click

from ..chip.interface import Target
from ..dynapse2.mismatch import DEFAULT_CV
from ..experiments import arm_replay, montecarlo, robustness
from ..experiments.evaluate import evaluate
from ..experiments.tune import tune_scan, tuning_trajectories
from ..loop.coupling import Coupling
from ..loop.faults import Faults
from .common import (
    CHIP,
    JOINT_OPTIONS,
    MISMATCH,
    PRESET,
    REDUNDANCY,
    SCHEDULER_HELP,
    STOP_AT_TURNS,
    TUNED,
    WORKERS,
    cli,
    comma_list,
    copies,
    emit,
    joint_options,
    json_option,
    outputs,
    parse_joints,
    parse_range,
    tasks,
)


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
@PRESET
@REDUNDANCY
@TUNED
@click.option("--faults", help="Inject faults into every run (seeded per run), as spikearm run --faults; the "
                               "controllers without a chip meet those off the AER link.")
@outputs("Write the summary (JSON) here.", "Write the distributions (PNG) here.")
@STOP_AT_TURNS
def evaluate_cmd(trajectories, seeds, joints, coarse, fine, offset, mismatch, preset, redundancy, tuned, faults,
                 json_path, plot, stop_at_turns):
    """Every controller on many random trajectories; snn on several chip instances."""
    result = evaluate(parse_joints(joints), trajectories, seeds, (coarse, fine, offset), tuned, mismatch_cv=mismatch,
                      progress=True, faults=Faults.parse(faults or ""), coupling=Coupling(stop_at_turns=stop_at_turns),
                      redundancy=copies(preset, redundancy))
    emit(result, json_path, plot)


@cli.command("arm-replay")
@click.option("--references", multiple=True, type=click.Path(dir_okay=False),
              help="References the host sent (SR file: m1..m4, elapsed_1, elapsed_2, exec_time).")
@click.option("--counters", multiple=True, type=click.Path(dir_okay=False),
              help="Encoder counters the arm reported (COUNT file: m1..m6, timestamp), one per --references.")
@click.option("--dataset", type=click.Path(file_okay=False),
              help="Instead: every recording of the lab's accuracy_and_precision_test_data folder (RTC-research-group/"
                   "ED-Scorbot), single-joint ones fitted and held out, and multi-joint ones.")
@click.option("--joints", default="J1,J2,J3,J4", show_default=True, help="Joints to replay, comma-separated.")
@click.option("--fit", is_flag=True, help="Fit the joints' table entries to every recording given (minutes) and "
                                          "print them.")
@outputs("Write the errors (JSON) here.", "Write recorded against simulated angles (PNG) here.")
def arm_replay_cmd(references, counters, dataset, joints, fit, json_path, plot):
    """The joint model against recordings of the real arm: RMS and maximum angle error per joint."""
    if dataset is not None:
        if references or counters or fit:
            raise click.UsageError("--dataset replays the whole dataset: drop --references, --counters and --fit")
        emit(arm_replay.replay_dataset(dataset), json_path, plot)
        return
    if not references:
        raise click.UsageError("give --references SR.csv --counters COUNT.csv, or --dataset DIR")
    result = arm_replay.replay_files(references, counters, parse_joints(joints), fit)
    if fit:  # the fitted entries are printed, not written
        json_path = plot = None
    emit(result, json_path, plot)


@cli.command("tune")
@joint_options
@json_option("Write the scan (JSON) here.")
@click.option("--memory-driven", "with_memory", is_flag=True,
              help="Tune for runs whose references come from a trajectory memory on the chip (run --memory FILE).")
@CHIP
def tune_cmd(joint, coarse, fine, offset, range_deg, file, seed, mismatch, preset, redundancy, json_path, with_memory,
             chip, bitfile):
    """Find a chip instance's comparator SHUNT gain in closed loop on the simulated joint(s).

    With --file its joints are tuned together, each on its own chip (their points are not used).
    With --chip virtual|dynapse2 one joint is tuned on the board, in real time (about 10 min)."""
    # the tuner sets each joint's points itself: any valid trajectory builds the tasks
    scanned = tasks(joint, ",".join(map(str, tuning_trajectories(coarse)[0])), coarse, fine, offset, range_deg,
                    None, file, preset=preset, redundancy=copies(preset, redundancy, with_memory))
    t = time.perf_counter()
    emit(tune_scan(scanned, seed, mismatch, progress=True, with_memory=with_memory, target=Target.parse(chip, bitfile)),
         json_path)
    click.echo(f"({time.perf_counter() - t:.1f} s) run with --comparator-shunt-gain C,F, or in a trajectory file "
               "comparator_shunt_gain = [C, F] per joint")


@cli.command("yield")
@click.option("--network", type=click.Choice(montecarlo.NETWORKS), default="comparator", show_default=True,
              help="The paper's network whose sweep every instance must get right (C = F = 4, offset 1); loop: "
                   "J1's closed loop, every trajectory of a fixed suite (up, down, 0-3-1-2) completed in order; "
                   "suite: J1-J4 each up, down, 0-3-1-2 and a random 6-point path.")
@click.option("--instances", type=click.IntRange(min=1), default=100, show_default=True,
              help="Mismatched chip instances per bias point (seeds 0 …).")
@click.option("--bias", "bias_axes", multiple=True, metavar="CORE:NAME=COARSE,LO:HI:STEP",
              help="A bias to sweep (fine values LO..HI inclusive), e.g. 2:DESC_IGAIN_P=0,10:40:5; once or twice.")
@click.option("--scheduler", default="local", show_default=True, help=SCHEDULER_HELP)
@WORKERS
@click.option("--mismatch", "mismatch_cvs", default=str(DEFAULT_CV), show_default=True,
              help="Device mismatch CV in [0, 1), or several (0.1,0.2,0.3: the yield against CV, at the "
                   "network's own biases).")
@PRESET
@click.option("--redundancy", "redundancies",
              help="Copies per AND unit (1, 2, 4) [the preset's], or several (1,4: a curve each).")
@click.option("--calibrated", is_flag=True,
              help="Calibrate each chip instance of the paper's network first (spikearm calibrate-chip); with "
                   "several redundancies or CVs, as a curve of its own beside theirs.")
@outputs("Write the yields (JSON) here.", "Write the yield map (PNG) here.")
def yield_cmd(network, instances, bias_axes, scheduler, workers, mismatch_cvs, preset, redundancies, calibrated,
              json_path, plot):
    """Monte Carlo yield on Dask: the share of chip instances with every case of the sweep right, per
    bias point, or against mismatch CV."""
    axes = [montecarlo.BiasAxis.parse(b) for b in bias_axes]
    cvs = comma_list(mismatch_cvs, float, f"mismatch {mismatch_cvs!r} must be one CV or several, e.g. 0.1,0.2,0.3")
    ks = comma_list(redundancies, int, f"redundancy {redundancies!r} must be copies per AND unit, e.g. 4 or 1,4") \
        if redundancies else (copies(preset) if network in montecarlo.LOOPS else 1,)
    t = time.perf_counter()
    if len(cvs) > 1 or len(ks) > 1:
        if len(axes) > 1 or (axes and len(cvs) > 1):
            raise ValueError("curves of several CVs or redundancies run at the network's own biases or along one "
                             "--bias at one --mismatch: drop a --bias or a CV")
        result = montecarlo.yield_curves(network, ks, cvs, instances, scheduler, workers, progress=True,
                                         axis=axes[0] if axes else None, calibrated=calibrated)
    else:
        result = montecarlo.run_yield(network, axes, instances, cvs[0], scheduler, workers, progress=True,
                                      redundancy=1 if calibrated and not redundancies else ks[0],
                                      calibrated=calibrated)
    emit(result, json_path, plot)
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
@PRESET
@REDUNDANCY
@click.option("--scheduler", default="local", show_default=True, help="local or tcp://HOST:8786.")
@WORKERS
@outputs("Write the report (JSON) here; finished runs are kept beside it until it is written (resume).",
         "Write completion rate per fault level (PNG) here.")
def robustness_cmd(levels, sweep, json_path, plot, scheduler, workers, trajectories, seeds, range_deg, mismatch,
                   preset, redundancy, **cells):
    """A robustness campaign: random trajectories × chip instances per fault level, on Dask."""
    rng = parse_range(range_deg)
    faults = [Faults.parse(text) for text in levels] or [Faults()]
    if sweep:
        faults = robustness.swept(faults[0], sweep) + faults[1:]
    campaign = robustness.Campaign(range_deg=rng, mismatch_cv=mismatch, redundancy=copies(preset, redundancy), **cells)
    checkpoint = f"{json_path}.runs.jsonl" if json_path else None
    emit(robustness.run_campaign(faults, trajectories, seeds, campaign, scheduler, workers, True, checkpoint),
         json_path, plot)
    if checkpoint:  # the report is written: its runs need not be kept for a resume
        Path(checkpoint).unlink()
