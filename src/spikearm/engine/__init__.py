"""Activity-driven, compiled time stepping of a built chip instance (exact: as if every neuron were stepped)."""

from .simulator import Simulator, SpikeRecord
from .inputs import InputSpikes

__all__ = ["Simulator", "SpikeRecord", "InputSpikes"]
