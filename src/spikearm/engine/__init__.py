"""Activity-driven, compiled time stepping of a built chip instance (exact: as if every neuron were stepped)."""

from .inputs import InputSpikes
from .simulator import Simulator, SpikeRecord

__all__ = ["Simulator", "SpikeRecord", "InputSpikes"]
