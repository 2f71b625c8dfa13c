"""The `spikearm` command: a thin layer over the library, a file per command group. Each command
parses its options, makes one library call and `emit`s the result (JSON from `to_dict`, figure
from `plots.plot`, text from `summary`). Bad input gets one line, exit code 2."""

import sys

import click

from ..progress import show_phases
from . import board, calibrate, memory, run, studies, sweeps  # noqa: F401 (each adds its commands to `cli`)
from .common import cli


def main(argv=None):
    show_phases()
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
