"""Clock-driven, compiled time stepping of a built chip instance."""

from .simulator import Simulator, SpikeRecord
from .inputs import InputSpikes

__all__ = ["Simulator", "SpikeRecord", "InputSpikes"]
