"""What the commands share: the `spikearm` group, the option decorators, parsing the comma lists
and trajectories options give, and `emit` — a command's result as JSON (`to_dict`), a figure
(`plots.plot`) and text (`summary`)."""

import warnings

import click

from .. import __version__, plots, trajectory_file
from ..chip.interface import Target
from ..dynapse2.mismatch import DEFAULT_CV
from ..io import check_writable, write_json
from ..loop.task import JointTask
from ..network.parameters import DEFAULT_PRESET, MEMORY_PRESETS, PRESETS
from ..network.redundancy import REDUNDANCIES
from ..robot.joints import joint as joint_named


@click.group()
@click.version_option(__version__, prog_name="spikearm", message="%(prog)s %(version)s")
def cli():
    """spikearm: spiking trajectory interpolation for event-driven robot arms on a DYNAP-SE2 model."""


def emit(result, json_path=None, plot=None, gif=None):
    """Write `result.to_dict()` as JSON to `json_path`, its figure (PNG) to `plot`, the arm
    following it (GIF) to `gif`, each if given; then print `result.summary()`."""
    if json_path:
        write_json(json_path, result.to_dict())
    if plot:
        plots.save(plots.plot(result), plot)
    if gif:
        plots.save(plots.arm_animation(result), gif)
    click.echo(result.summary())


def simulated(stop_s, elapsed_s, ideal_chip, chip="model", robot=None):
    """The closing line of a run: its time and the wall time (s), and an ideal chip if it was one
    (`chip`: a `--chip` name; on a board, or against a robot link `robot`, the run's time is
    wall-clock time too)."""
    if robot is not None:
        return f"ran {stop_s:.2f} s against the robot at {robot} (chip: {chip}) in {elapsed_s:.2f} s wall time"
    if chip != "model":
        return f"ran {stop_s:.2f} s on {chip} in {elapsed_s:.2f} s wall time"
    ideal = " on an ideal chip (beyond the DYNAP-SE2's limits)" if ideal_chip else ""
    return f"simulated {stop_s:.2f} s{ideal} in {elapsed_s:.2f} s wall time"


def options(*decorators):
    """One decorator applying `decorators` in the order given (as they appear in --help)."""
    def apply(f):
        for opt in reversed(decorators):
            f = opt(f)
        return f
    return apply


def _saved_as(kind):
    """A click callback refusing, before anything runs, a path `plots.save` would refuse for a `kind`."""
    return lambda ctx, param, path: path and plots.check_path(path, kind)


def writable(ctx, param, path):
    """A click callback refusing, before anything runs, a file path that cannot be written (`io.check_writable`)."""
    return path and str(check_writable(path))


def json_option(help_text):
    """The --json FILE option, refused before anything runs if it cannot be written."""
    return click.option("--json", "json_path", type=click.Path(dir_okay=False), callback=writable, help=help_text)


def outputs(json_help, plot_help):
    """The --json FILE and --plot FILE (PNG) options, each refused before anything runs if it cannot be written."""
    return options(json_option(json_help),
                   click.option("--plot", type=click.Path(dir_okay=False), callback=_saved_as("figure"),
                                help=plot_help))


GIF = click.option("--gif", type=click.Path(dir_okay=False), callback=_saved_as("animation"),
                   help="Write an animation of the arm (GIF) here.")
SEED = click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
                    help="Mismatch seed (a frozen chip instance).")
MISMATCH = click.option("--mismatch", type=float, default=DEFAULT_CV, show_default=True,
                        help="Device mismatch coefficient of variation, in [0, 1); with --chip pynn:… (a digital "
                             "platform) 0 unless given.")


def platform_cv(mismatch: float, target: Target) -> float:
    """--mismatch as given, or, left at its default on a digital platform (--chip pynn:…), 0."""
    source = click.get_current_context().get_parameter_source("mismatch")
    return 0.0 if target.kind == "pynn" and source == click.core.ParameterSource.DEFAULT else mismatch


STOP_AT_TURNS = click.option(
    "--stop-at-turns/--reverse-at-speed", default=None,
    help="At a turning point: wait until the joint stands still, so it reverses from rest, as the paper's robot "
         "(smoother), or reverse at speed (faster; docs/robot.md). Default: from rest wherever the run can tell "
         "the joint stands still (snn and lookahead on simulated joints with a noiseless encoder, no memory).")
IDEAL_CHIP = click.option("--ideal-chip", is_flag=True,
                          help="Simulate beyond the chip's limits (CAM, cores, tags); the results say so.")
CHIP = options(
    click.option("--chip", default="model", show_default=True,
                 help="Run on: model (the chip model), virtual (a stand-in board: the model behind samna's calls, "
                      "in real time), dynapse2[:INDEX] (a board through samna; `spikearm board list`) or "
                      "pynn:nest|pynn:spinnaker (the network's PyNN model; docs/platforms.md)."),
    click.option("--bitfile", type=click.Path(dir_okay=False),
                 help="The FPGA bitfile of a DYNAP-SE2 board (Dynapse2Stack.bit, shipped with samna)."))


def board_target(chip, bitfile) -> Target:
    """The board --chip names (virtual or dynapse2[:INDEX]); the model is refused."""
    target = Target.parse(chip, bitfile)
    target.check_dynapse2("a board command")
    if target.kind == "model":
        raise ValueError("this needs a board: --chip virtual or --chip dynapse2[:INDEX] --bitfile PATH")
    return target


CALIBRATED = click.option("--calibrated", "calibration", type=click.Path(dir_okay=False),
                          help="A chip calibration (spikearm calibrate-chip): run or export the paper's network with "
                               "the SHUNT gain and kicks it sets for that chip (one joint).")
TUNED = click.option("--tuned", is_flag=True,
                     help="Tune each chip instance's comparator SHUNT gain first (spikearm tune).")
SCHEDULER_HELP = "local (a cluster of one process per core) or a Dask scheduler's address tcp://HOST:8786."
PRESET = click.option("--preset", type=click.Choice(list(PRESETS)), default=DEFAULT_PRESET, show_default=True,
                      help="The closed loop's network: robust (4 copies per AND unit, `signal` their vote; completes "
                           "on ≥ 99 % of chips at CV 0.2) or paper (the authors' network and biases).")
REDUNDANCY = click.option("--redundancy", type=click.Choice([str(k) for k in REDUNDANCIES]),
                          callback=lambda ctx, param, value: None if value is None else int(value),
                          help="Copies per AND unit of the closed loop's comparators, `signal` their vote "
                               "[the preset's] (docs/robust.md).")
WORKERS = click.option("--workers", type=click.IntRange(min=1),
                       help="Worker processes of the local cluster [one per core].")

JOINT_OPTIONS = dict(
    joint=click.option("--joint", default="J1", show_default=True, help="Joint J1..J6 (single-joint runs)."),
    coarse=click.option("--coarse", type=int, default=JointTask.coarse, show_default=True),
    fine=click.option("--fine", type=int, default=JointTask.fine, show_default=True),
    offset=click.option("--offset", type=int, default=JointTask.offset, show_default=True,
                        help="Cells commanded ahead (≥ 0)."),
    range=click.option("--range", "range_deg",
                       help="Joint range split into cells, LOW,HIGH in deg [±45 inside limits]."),
    file=click.option("--file", type=click.Path(dir_okay=False), help="Multi-joint trajectory file (TOML)."),
    seed=SEED,
    mismatch=MISMATCH,
    preset=PRESET,
    redundancy=REDUNDANCY,
)
"""What says which joints run, their network and on which chip instance: shared by the loop commands
and `tune`."""

joint_options = options(*JOINT_OPTIONS.values())
loop_options = options(
    JOINT_OPTIONS["joint"],
    click.option("--trajectory", help="Points as coarse cells, e.g. 0,3,1,2."),
    JOINT_OPTIONS["coarse"], JOINT_OPTIONS["fine"], JOINT_OPTIONS["offset"], JOINT_OPTIONS["range"],
    click.option("--fine-threshold", type=int, default=None, help="Fine cell that requests the next point."),
    JOINT_OPTIONS["file"], JOINT_OPTIONS["seed"], JOINT_OPTIONS["mismatch"],
    click.option("--comparator-shunt-gain", "shunt_gain",
                 help="Comparator core's DESC_IGAIN_P as COARSE,FINE [authors' 0,20]; `spikearm tune` "
                      "finds one for a chip instance."),
    JOINT_OPTIONS["preset"], JOINT_OPTIONS["redundancy"],
)
"""The options saying a closed loop's joints and trajectory (`tasks` makes the JointTasks of them)."""


def comma_list(text, convert, fix, count=None):
    """`text`'s comma-separated values as `convert` makes them (exactly `count` if given), or the
    one-line error `fix`."""
    try:
        values = tuple(convert(v) for v in text.split(","))
    except ValueError:
        values = None
    if values is None or (count is not None and len(values) != count):
        raise ValueError(fix)
    return values


def parse_joints(text):
    return comma_list(text, str.strip, f"joints {text!r} must be joint names separated by commas, e.g. J1,J2")


def parse_range(text):
    """--range LOW,HIGH (deg), or None if not given."""
    return comma_list(text, float, f"range {text!r} must be two angles LOW,HIGH in degrees, e.g. -60,60",
                      count=2) if text else None


def parse_points(text):
    """--trajectory's coarse cells."""
    return comma_list(text, int, f"trajectory {text!r} must be comma-separated coarse cell indices, e.g. 0,3,1,2")


def parse_gain(text):
    """--comparator-shunt-gain COARSE,FINE, or None if not given."""
    return comma_list(text, int, f"comparator SHUNT gain {text!r} must be a bias pair COARSE,FINE, e.g. 0,20",
                      count=2) if text else None


def copies(preset=DEFAULT_PRESET, redundancy=None, memory=False) -> int:
    """Copies per AND unit: --redundancy if given, else the --preset's (`memory`: for a run whose
    references come from a memory on the chip, parameters.MEMORY_PRESETS)."""
    if redundancy is not None:
        return redundancy
    return (MEMORY_PRESETS if memory else PRESETS)[preset]


def tasks(joint, trajectory, coarse, fine, offset, range_deg, fine_threshold, file, shunt_gain=None,
          preset=DEFAULT_PRESET, redundancy=None):
    """JointTasks from the command line or from a trajectory file (its warnings printed, not raised);
    `preset` or `redundancy` say the network (a file's own `redundancy` first)."""
    if file:
        if shunt_gain:
            raise ValueError("--comparator-shunt-gain is per joint in a trajectory file: set "
                             "comparator_shunt_gain = [COARSE, FINE] in its [[joint]] table")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            loaded = trajectory_file.load(file, copies(preset, redundancy))
        for w in caught:
            click.echo(f"spikearm: warning: {w.message}", err=True)
        return loaded
    if not trajectory:
        raise ValueError("no trajectory: give --trajectory 0,3,1,2 (coarse cells) or --file TRAJECTORY.toml")
    cells, rng, gain = parse_points(trajectory), parse_range(range_deg), parse_gain(shunt_gain)
    return [JointTask(joint_named(joint), cells, coarse, fine, offset, rng, fine_threshold, comparator_shunt_gain=gain,
                      redundancy=copies(preset, redundancy))]
