"""A chip instance — the engine arrays of one mismatched DYNAP-SE2 model — made either from a
network spec or from an exported board configuration; the same seed gives the same instance.

Above the chip model (`dynapse2.table`, `dynapse2.build`) and the hardware layer
(`hardware.placement`, `hardware.configuration`): a spec is checked by placing it on a board,
a configuration is read back into the chip table it programs.
"""

import functools

from ..dynapse2 import limits, mismatch
from ..dynapse2.build import ChipArrays, from_table
from ..dynapse2.calibration import CALIBRATION, Calibration
from ..dynapse2.table import ChipLimitError, check_cam, table
from ..hardware import configuration
from ..hardware.placement import Board, place


def from_spec(network, seed: int = 0, mismatch_cv: float = mismatch.DEFAULT_CV,
              calibration: Calibration = CALIBRATION, ideal_chip: bool = False) -> ChipArrays:
    """Engine arrays of one chip instance of a network spec (mismatch frozen by `seed`).

    The network must fit a board of limits.MAX_CHIPS chips (the placement's checks, ChipLimitError
    otherwise); `ideal_chip=True` simulates it beyond the hardware's limits."""
    return from_table(_checked_table(network, ideal_chip), seed, mismatch_cv, calibration)


@functools.lru_cache(maxsize=64)
def _checked_table(network, ideal_chip):
    """The chip table of `network` (a frozen spec, cached by identity: its instances differ only in
    their mismatch), placed on a board first unless `ideal_chip`."""
    if not ideal_chip:
        try:
            place(network, Board(limits.MAX_CHIPS))
        except ChipLimitError as err:
            raise ChipLimitError(f"{err} (or simulate beyond the chip: ideal_chip=True, --ideal-chip)") from None
    return table(network)


def from_configuration(config: dict, seed: int = 0, mismatch_cv: float = mismatch.DEFAULT_CV,
                       calibration: Calibration = CALIBRATION) -> ChipArrays:
    """Engine arrays of one chip instance of an exported board configuration (what the chip is
    programmed with); the same seed gives the same instance as `from_spec` of its network."""
    chip = configuration.table(config)
    check_cam(chip)
    return from_table(chip, seed, mismatch_cv, calibration)
