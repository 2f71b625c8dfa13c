"""The `spikearm` command: a thin layer over the library. Bad input gets one line, exit code 2."""

import sys
import time
from pathlib import Path

import click

from .engine.simulator import DEFAULT_DT_S
from .io import write_json


def _settings(seed, mismatch, dt):
    from .experiments.protocol import RunSettings
    from .dynapse2.mismatch import check_cv

    check_cv(mismatch)
    return RunSettings(seed=seed, mismatch_cv=mismatch, dt_s=dt)


def run_options(f):
    f = click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
                     help="Mismatch seed (a frozen chip instance).")(f)
    f = click.option("--mismatch", "mismatch", type=float, default=0.2, show_default=True,
                     help="Device mismatch coefficient of variation, in [0, 1).")(f)
    f = click.option("--dt", type=float, default=DEFAULT_DT_S, show_default=True, help="Time step (s).")(f)
    f = click.option("--plot", type=click.Path(dir_okay=False), help="Write the raster plot (PNG) here.")(f)
    f = click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the results (JSON) here.")(f)
    return f


def _finish(result, plot, json_path, elapsed_s):
    if json_path:
        write_json(json_path, result.to_dict())
    if plot:
        result.plot(plot)
    click.echo(summarise(result))
    click.echo(f"simulated {result.record.stop_s:.1f} s in {elapsed_s:.2f} s wall time")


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
@click.option("--boundary", type=click.Choice(["wrap", "clamp"]), default="wrap", show_default=True)
@run_options
def sweep_wta_cmd(positions, offset, boundary, seed, mismatch, dt, plot, json_path):
    """Shifted WTA: one burst per input position."""
    from .experiments.sweeps import sweep_wta

    t = time.perf_counter()
    result = sweep_wta(positions, offset, boundary, _settings(seed, mismatch, dt), progress=True)
    _finish(result, plot, json_path, time.perf_counter() - t)


@sweep.command("comparator")
@click.option("--positions", type=int, default=4, show_default=True)
@run_options
def sweep_comparator_cmd(positions, seed, mismatch, dt, plot, json_path):
    """Coarse comparator: every robot/reference combination."""
    from .experiments.sweeps import sweep_comparator

    t = time.perf_counter()
    result = sweep_comparator(positions, _settings(seed, mismatch, dt), progress=True)
    _finish(result, plot, json_path, time.perf_counter() - t)


@sweep.command("interpolator")
@click.option("--coarse", type=int, default=4, show_default=True)
@click.option("--fine", type=int, default=4, show_default=True)
@click.option("--offset", type=int, default=1, show_default=True)
@click.option("--fine-threshold", type=int, default=None, help="Fine position that requests the next point [ceil(F/2)-1].")
@run_options
def sweep_interpolator_cmd(coarse, fine, offset, fine_threshold, seed, mismatch, dt, plot, json_path):
    """Full network: robot sweeps coarse × fine; the reference advances on `signal`."""
    from .experiments.sweeps import sweep_interpolator

    t = time.perf_counter()
    result = sweep_interpolator(coarse, fine, offset, fine_threshold, _settings(seed, mismatch, dt), progress=True)
    _finish(result, plot, json_path, time.perf_counter() - t)


@cli.command()
@click.option("--out", type=click.Path(file_okay=False), default="spikearm-demo", show_default=True,
              help="Folder for the figures and results.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@click.option("--mismatch", type=float, default=0.2, show_default=True)
def demo(out, seed, mismatch):
    """The full-network sweep for C = F = 4 on a mismatched chip: raster, JSON and a summary."""
    from .experiments.sweeps import sweep_interpolator

    out = Path(out)
    t = time.perf_counter()
    result = sweep_interpolator(4, 4, 1, None, _settings(seed, mismatch, DEFAULT_DT_S), progress=True)
    elapsed = time.perf_counter() - t
    write_json(out / "interpolator.json", result.to_dict())
    result.plot(out / "interpolator.png")
    click.echo(summarise(result))
    reached = [c["reference"] for c in result.cases if c["signal_count"]]
    click.echo(f"references reached in order: {reached}; signal fired in {len(reached)} of {len(result.cases)} cases")
    click.echo(f"simulated {result.record.stop_s:.1f} s in {elapsed:.2f} s; wrote {out / 'interpolator.png'} "
               f"and {out / 'interpolator.json'}")


@cli.command()
@click.option("--fit", is_flag=True, help="Refit the factors (several minutes) and print the new table.")
@click.option("--generations", type=click.IntRange(min=1), default=12, show_default=True)
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the comparison (JSON) here.")
def calibrate(fit, generations, json_path):
    """Compare the chip model with the real-chip recordings (and optionally refit the table)."""
    from .dynapse2.calibration import CALIBRATION
    from .experiments import calibrate as cal
    from .experiments import recordings
    from .experiments.protocol import RunSettings

    table = CALIBRATION
    if fit:
        table, final, stages = cal.fit(CALIBRATION, generations)
        click.echo(f"fitted (cost {final:.4f}; per stage {', '.join(f'{c:.4f}' for c in stages)}):\n{table}")
    settings = RunSettings(mismatch_cv=0.0, calibration=table)
    report = [recordings.compare(name, settings) for name in recordings.NAMES]
    for c in report:
        click.echo(f"{c['recording']}: same responding neurons in {c['same_responders']:.0%} of {c['cases']} cases")
        for pop, rec in c["recorded"].items():
            sim = c["simulated"].get(pop, {"count": 0.0, "duration_ms": 0.0})
            click.echo(f"  {pop:8s} count chip {rec['count']:5.1f} model {sim['count']:5.1f} "
                       f"({sim['count'] / rec['count'] - 1:+.0%})   last spike chip {rec['duration_ms']:5.1f} ms "
                       f"model {sim['duration_ms']:5.1f} ms ({sim['duration_ms'] / rec['duration_ms'] - 1:+.0%})")
    if json_path:
        write_json(json_path, report)


def main(argv=None):
    try:
        cli.main(args=argv, prog_name="spikearm", standalone_mode=False)
    except click.exceptions.Abort:
        sys.exit(1)
    except click.ClickException as err:
        err.show()
        sys.exit(err.exit_code)
    except (ValueError, KeyError) as err:
        click.echo(f"spikearm: error: {err.args[0] if err.args else err}", err=True)
        sys.exit(2)
