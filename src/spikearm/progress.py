"""Progress bars (tqdm) for long work: shown when asked and the output is a terminal, never
written into a file or a pipe as escape codes and blank lines; `log`, the phases of long work."""

import logging
import sys

from tqdm import tqdm

log = logging.getLogger("spikearm")
"""Where long work says, at INFO, which phase it is in (connecting, homing, compiling, running);
the command line prints these lines on stderr (`show_phases`)."""


class _Phases(logging.Handler):
    def emit(self, record):
        tqdm.write(f"spikearm: {record.getMessage()}", file=sys.stderr)


def show_phases() -> None:
    """Print `log`'s lines on stderr (once), above any bar drawn."""
    if not any(isinstance(h, _Phases) for h in log.handlers):
        log.addHandler(_Phases())
        log.setLevel(logging.INFO)


def bar(iterable=None, show: bool = True, **options) -> tqdm:
    """A tqdm bar over `iterable` (or of `total=`), drawn if `show` and stderr is a terminal."""
    return tqdm(iterable, disable=None if show else True, **options)


write = tqdm.write
"""Print a line without breaking the bars drawn."""
