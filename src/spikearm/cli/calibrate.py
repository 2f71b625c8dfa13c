"""`spikearm calibrate`: the chip model against the real-chip recordings; `spikearm calibrate-chip`:
one joint's chip from its answers to bursts."""

from pathlib import Path

import click

from .. import plots
from ..chip.interface import Target
from ..chip.settings import RunSettings
from ..dynapse2.calibration import TABLES
from ..experiments import recordings
from ..experiments.board import record_board
from ..experiments.calibrate import calibration_report
from ..experiments.calibrate_chip import calibrate_chip
from ..io import write_json
from ..loop.task import JointTask
from ..robot.joints import joint as joint_named
from .common import (
    CHIP,
    JOINT_OPTIONS,
    board_target,
    cli,
    comma_list,
    emit,
    json_option,
    options,
    parse_range,
    writable,
)

RECORDING_OPTIONS = (
    click.option("--recording", "own", type=click.Path(dir_okay=False),
                 help="Compare this recording of one's own instead (the authors' file format and numbering)."),
    click.option("--network", type=click.Choice(recordings.NETWORKS), default="wta",
                 show_default=True, help="--recording: which of the authors' scripts made it (their biases)."),
    click.option("--positions", type=int, default=4, show_default=True,
                 help="--recording: WTA ring / comparator size."),
    click.option("--offset", default="1", show_default=True,
                 help="--recording: shift, or one per joint (comma-separated) for several WTAs."),
    click.option("--joints", type=int, default=1, show_default=True, help="--recording: WTAs sharing core 0."),
    click.option("--coarse", type=int, default=4, show_default=True, help="--recording: interpolator C."),
    click.option("--fine", type=int, default=4, show_default=True, help="--recording: interpolator F."),
    click.option("--fine-threshold", type=int, default=None, help="--recording: interpolator f*."),
)


def _own(own, network, positions, offset, joints, coarse, fine, fine_threshold):
    """The recording of one's own the --recording options describe, or None."""
    if not own:
        return None
    offsets = comma_list(offset, int, f"offset {offset!r} must be integers separated by commas, e.g. 3 or 3,2,2,4")
    return recordings.of_network(own, network, positions, offsets, joints, coarse, fine, fine_threshold)


def _record(own, target):
    """The --recording options' sweep played on `target` and written to --recording."""
    if not own["own"]:
        raise ValueError("--record writes the board's recording to --recording FILE: give it")
    if own["joints"] != 1 or "," in own["offset"]:
        raise ValueError("--record plays one network: --joints 1 and one --offset")
    return record_board(own["own"], target, RunSettings(), own["network"], own["positions"], int(own["offset"]),
                        own["coarse"], own["fine"], own["fine_threshold"])


def _rasters(report, plot_dir):
    """Each recording's raster (the chip's above the model's replay) written to `plot_dir`: recording → file."""
    Path(plot_dir).mkdir(parents=True, exist_ok=True)
    out = {}
    for c in report.comparisons:
        out[c.label] = plots.save(plots.plot(c), Path(plot_dir) / f"{Path(c.label).stem}.png")
    return out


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
@json_option("Write the comparison (JSON) here.")
@click.option("--plot", "plot_dir", type=click.Path(file_okay=False),
              help="Write one raster per recording here: the chip's above the model's replay of it.")
@options(*RECORDING_OPTIONS)
@click.option("--record", is_flag=True,
              help="Make the --recording first: play the paper's sweep of its --network on --chip (a board, or the "
                   "virtual one: seed 0 at the default mismatch) and write it, then compare.")
@CHIP
def calibrate(fit, generations, table_name, ranges, range_sweeps, json_path, plot_dir, record, chip, bitfile, **own):
    """Compare the chip model with the real-chip recordings: the two the table is fitted to and
    the held-out ones (or one's own, made on a board with --record); optionally refit the table
    first, and profile how far each factor may move before the fit to the recordings worsens."""
    if record:
        click.echo(_record(own, board_target(chip, bitfile)).summary())
    elif chip != "model" or bitfile:
        raise ValueError(f"--chip {chip} plays a sweep on a board only to make a recording: add --record and "
                         f"--recording FILE")
    recording = _own(**own)
    ranges = bool(json_path) if ranges is None else ranges
    report = calibration_report(table_name, fit, generations, recording, ranges, range_sweeps)
    if json_path:
        write_json(json_path, report.to_dict())
    click.echo(report.summary(_rasters(report, plot_dir) if plot_dir else {}))


@cli.command("calibrate-chip")
@options(*(JOINT_OPTIONS[k] for k in ("joint", "coarse", "fine", "offset", "range", "seed", "mismatch")))
@click.option("--fine-threshold", type=int, default=None, help="Fine cell that requests the next point.")
@click.option("--out", type=click.Path(dir_okay=False), default="chip_calibration.json", show_default=True,
              callback=writable, help="The calibration (JSON) to write: spikearm run and export take it with "
                                      "--calibrated.")
@CHIP
def calibrate_chip_cmd(joint, coarse, fine, offset, range_deg, seed, mismatch, fine_threshold, out, chip, bitfile):
    """Calibrate one joint's chip for the paper's network from monitored spikes only: bursts as the
    loop sends them, the comparator core's SHUNT gain and each AND unit's kick set (about 50 s of
    bursts for C = F = 4)."""
    task = JointTask(joint_named(joint), (0,), coarse, fine, offset, parse_range(range_deg), fine_threshold)
    result = calibrate_chip(task, RunSettings(seed, mismatch), Target.parse(chip, bitfile), progress=True)
    emit(result, out)
    if result.ok:
        click.echo(f"run with --calibrated {out} (the paper's network as calibrated; --preset does not apply)")
    else:
        click.echo(f"{joint}'s chip could not be calibrated ({result.verdict}): run the robust network instead "
                   "(--preset robust, the default), which needs no calibration")
