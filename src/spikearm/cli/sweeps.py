"""`spikearm sweep wta|comparator|interpolator`: the paper's experiments on a chip (--chip)."""

import time
from dataclasses import replace

import click

from ..chip.interface import Target
from ..chip.settings import RunSettings
from ..engine.simulator import DEFAULT_DT_S
from ..experiments.sweeps import sweep_comparator, sweep_interpolator, sweep_wta
from ..network import topologies
from ..platforms.pynn import PRESETS
from .common import CHIP, IDEAL_CHIP, MISMATCH, SEED, cli, emit, options, outputs, platform_cv, simulated

sweep_options = options(
    CHIP,
    click.option("--preset", type=click.Choice(PRESETS), default=PRESETS[0], show_default=True,
                 help="With --chip pynn:…: derived (the chip model's neurons as LIFs, its biases) or paper (the "
                      "authors' SpiNNaker model; docs/platforms.md)."),
    IDEAL_CHIP,
    outputs("Write the results (JSON) here.", "Write the raster plot (PNG) here."),
    click.option("--dt", type=float, default=DEFAULT_DT_S, show_default=True, help="Time step (s)."),
    MISMATCH,
    SEED,
)


def _emit(result, plot, json_path, elapsed_s):
    emit(result, json_path, plot)
    click.echo(simulated(result.record.stop_s, elapsed_s, result.settings.ideal_chip, result.chip))


def _on(chip, bitfile, preset, seed, mismatch, dt, ideal_chip) -> tuple:
    """(Target, RunSettings) of a sweep's options: --preset for PyNN only (platform_cv: its mismatch)."""
    target = Target.parse(chip, bitfile)
    if target.kind == "pynn":
        target = replace(target, preset=preset)
    elif preset != PRESETS[0]:
        raise ValueError(f"--preset {preset} maps the network onto PyNN: it goes with --chip pynn:nest or "
                         f"pynn:spinnaker (on --chip {target.kind} the sweep is the paper's network already)")
    return target, RunSettings(seed=seed, mismatch_cv=platform_cv(mismatch, target), dt_s=dt, ideal_chip=ideal_chip)


@cli.group()
def sweep():
    """The paper's experiments with the hardware stimulus protocol, on the chip model or a board (--chip)."""


@sweep.command("wta")
@click.option("--positions", type=int, default=4, show_default=True)
@click.option("--offset", type=int, default=1, show_default=True)
@click.option("--boundary", type=click.Choice(topologies.BOUNDARIES), default="wrap", show_default=True)
@sweep_options
def sweep_wta_cmd(positions, offset, boundary, seed, mismatch, dt, plot, json_path, ideal_chip, chip, bitfile,
                  preset):
    """Shifted WTA: one burst per input position."""
    t = time.perf_counter()
    target, settings = _on(chip, bitfile, preset, seed, mismatch, dt, ideal_chip)
    result = sweep_wta(positions, offset, boundary, settings, progress=True, target=target)
    _emit(result, plot, json_path, time.perf_counter() - t)


@sweep.command("comparator")
@click.option("--positions", type=int, default=4, show_default=True)
@sweep_options
def sweep_comparator_cmd(positions, seed, mismatch, dt, plot, json_path, ideal_chip, chip, bitfile, preset):
    """Coarse comparator: every robot/reference combination, with the biases of the authors'
    comparator experiment (core 2 with DENM_EGAIN_P (4,80), DEGA_IGAIN_P (2,40))."""
    t = time.perf_counter()
    target, settings = _on(chip, bitfile, preset, seed, mismatch, dt, ideal_chip)
    result = sweep_comparator(positions, settings, progress=True, target=target)
    _emit(result, plot, json_path, time.perf_counter() - t)


@sweep.command("interpolator")
@click.option("--coarse", type=int, default=4, show_default=True)
@click.option("--fine", type=int, default=4, show_default=True)
@click.option("--offset", type=int, default=1, show_default=True)
@click.option("--fine-threshold", type=int, default=None,
              help="Fine position that requests the next point [ceil(F/2)-1].")
@sweep_options
def sweep_interpolator_cmd(coarse, fine, offset, fine_threshold, seed, mismatch, dt, plot, json_path, ideal_chip,
                           chip, bitfile, preset):
    """Full network: robot sweeps coarse × fine; the reference advances on `signal`."""
    t = time.perf_counter()
    target, settings = _on(chip, bitfile, preset, seed, mismatch, dt, ideal_chip)
    result = sweep_interpolator(coarse, fine, offset, fine_threshold, settings, progress=True, target=target)
    _emit(result, plot, json_path, time.perf_counter() - t)
