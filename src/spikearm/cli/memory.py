"""`spikearm memory learn|export|recall|noise`: a spiking trajectory memory on the chip (or another platform)."""

import click
import numpy as np

from ..dynapse2.mismatch import DEFAULT_CV
from ..experiments import memory as memory_experiments
from ..loop.task import JointTask
from ..network.memory import DESIGNS, Memory
from .common import (
    JOINT_OPTIONS,
    MISMATCH,
    cli,
    comma_list,
    emit,
    outputs,
    parse_points,
    tasks,
    writable,
)


def _lengths(text):
    return comma_list(text, int, f"lengths {text!r} must be comma-separated point counts, e.g. 4,8,16")


def _rates_hz(text):
    """--rates: Poisson rates, each a finite number of Hz ≥ 0."""
    hz = comma_list(text, float, f"rates {text!r} must be comma-separated rates in Hz, e.g. 0,1,5,20")
    if any(not (np.isfinite(r) and r >= 0) for r in hz):
        raise ValueError(f"rates {text!r}: every rate must be a finite number of Hz ≥ 0")
    return hz


DESIGN = click.option("--design", type=click.Choice(DESIGNS), default="gated", show_default=True,
                      help="How a point starts: gated (through its own neurons' NMDA gate) or ignition (when its "
                           "start gates fire together: one noise event starts none; docs/memory.md).")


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
@DESIGN
@click.option("--out", type=click.Path(dir_okay=False), required=True, callback=writable,
              help="Memory file (JSON) to write.")
def memory_learn_cmd(joint, trajectory, from_run, from_counts, coarse, fine, range_deg, neurons, design, out):
    """One-shot Hebbian learning of a demonstration into the memory's CAM entries."""
    template = tasks(joint, "0,1", coarse, fine, JointTask.offset, range_deg, None, None)[0]
    points = parse_points(trajectory) if trajectory else None
    emit(memory_experiments.learn_demonstration(template, out, points, from_run, from_counts, neurons, design))


@memory.command("export")
@click.option("--memory", "memory_path", type=click.Path(dir_okay=False), required=True,
              help="The memory file (`spikearm memory learn`).")
@click.option("--out", type=click.Path(dir_okay=False), required=True, callback=writable,
              help="The PyNN model (JSON) to write; its runner (.py) goes beside it.")
def memory_export_cmd(memory_path, out):
    """The memory's own PyNN model, for NEST or SpiNNaker (docs/platforms.md): what --memory-chip runs."""
    emit(memory_experiments.export_model(Memory.load(memory_path), out))


@memory.command("recall")
@click.option("--lengths", default="4,8,16", show_default=True, help="Path lengths (points), comma-separated.")
@click.option("--instances", type=click.IntRange(min=1), default=100, show_default=True,
              help="Chip instances (mismatch seeds 0..N-1) per length and CV.")
@click.option("--mismatch", "cvs", default=f"{DEFAULT_CV:g}", show_default=True,
              help="Mismatch CVs, comma-separated, each in [0, 1).")
@DESIGN
@outputs("Write the hit rates (JSON) here.", "Write hit rate against mismatch (PNG) here.")
def memory_recall_cmd(lengths, instances, cvs, design, json_path, plot):
    """Recall hit rate (every point, in order, one per signal) without noise, by path length and mismatch."""
    levels = comma_list(cvs, float, f"mismatch {cvs!r} must be comma-separated CVs, e.g. 0,0.1,0.2")
    emit(memory_experiments.recall_rates(_lengths(lengths), instances, levels, design), json_path, plot)


@memory.command("noise")
@click.option("--rates", default=",".join(f"{r:g}" for r in memory_experiments.NOISE_RATES_HZ), show_default=True,
              help="Poisson noise rates (Hz), comma-separated.")
@click.option("--lengths", default="4,8,16", show_default=True, help="Path lengths (points), comma-separated.")
@click.option("--instances", type=click.IntRange(min=1), default=20, show_default=True,
              help="Chip instances per point of the curves.")
@MISMATCH
@DESIGN
@outputs("Write the analysis (JSON) here.", "Write the hit-rate figure (PNG) here.")
def memory_noise_cmd(rates, lengths, instances, mismatch, design, json_path, plot):
    """Recall hit rate against Poisson noise on the cue, the memory and the signal, by path length."""
    emit(memory_experiments.noise_analysis(_rates_hz(rates), _lengths(lengths), instances, mismatch, design),
         json_path, plot)
