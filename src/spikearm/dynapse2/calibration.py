"""Scale factors that map the nominal bias → dynamics model onto the real chip.

Fitted to the two shared DYNAP-SE2 recordings by `spikearm calibrate` (see docs/model.md,
"Calibration"). Every factor multiplies one nominal quantity of the model.
"""

from dataclasses import dataclass, field, replace
from types import MappingProxyType


@dataclass(frozen=True)
class Calibration:
    """Multipliers on the nominal circuit model (1.0 = nominal)."""

    efficacy: dict = field(default_factory=lambda: {"AMPA": 1.0, "NMDA": 1.0, "GABA": 1.0, "SHUNT": 1.0})
    """Per dendrite: multiplies the current jump one CAM entry's pulse gives the DPI."""
    synapse_tau: float = 1.0
    """Multiplies every DPI synapse time constant."""
    refractory: float = 1.0
    """Multiplies the refractory period V_th·C_ref/I_ref."""
    delay_capacitance_F: float = 1e-12
    """Capacitance of the synaptic delay circuit: delay = V_th·C/I_dly."""
    core_efficacy: dict = field(default_factory=dict)
    """Per global core of the recorded chip: multiplies all synaptic jumps there (default 1)."""
    core_refractory: dict = field(default_factory=dict)
    """Per global core of the recorded chip: multiplies the refractory period (default 1)."""

    def __post_init__(self):
        for name in ("efficacy", "core_efficacy", "core_refractory"):
            object.__setattr__(self, name, MappingProxyType(dict(getattr(self, name))))

    def with_values(self, **changes) -> "Calibration":
        return replace(self, **changes)


NOMINAL = Calibration()

CALIBRATION = Calibration(
    efficacy={"AMPA": 1.6e-4, "NMDA": 6.8e-5, "GABA": 3e-3, "SHUNT": 100.0},
    synapse_tau=0.34, refractory=2.18, delay_capacitance_F=8e-12,
    core_efficacy={2: 1.07}, core_refractory={2: 1.22},
)
"""The table in force by default (fitted values; see docs/model.md)."""
