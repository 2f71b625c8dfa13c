"""Scale factors that map the nominal bias → dynamics model onto the real chip.

Fitted to the two shared DYNAP-SE2 recordings by `spikearm calibrate` (see docs/model.md,
"Calibration"). Every factor multiplies one nominal quantity of the model.
"""

from dataclasses import dataclass, field, replace


@dataclass(frozen=True)
class Calibration:
    """Multipliers on the nominal circuit model (1.0 = nominal)."""

    efficacy: dict = field(default_factory=lambda: {"AMPA": 1.0, "NMDA": 1.0, "GABA": 1.0, "SHUNT": 1.0})
    """Per dendrite: multiplies the current jump one CAM entry's pulse gives the DPI."""
    synapse_tau: float = 1.0
    """Multiplies every DPI synapse time constant."""
    refractory: float = 1.0
    """Multiplies the refractory period V_th·C_ref/I_ref."""
    leak: float = 1.0
    """Multiplies the membrane leak current I_leak (sets τ_mem and the rheobase)."""
    delay_capacitance_F: float = 1e-12
    """Capacitance of the synaptic delay circuit: delay = V_th·C/I_dly."""
    pulse_extension: float = 1.0
    """Multiplies the pulse extender's pulse width V_th·C_pulse/I_ext: how long one event's pulse
    charges its DPI (and so how much charge it brings)."""
    core_efficacy: dict = field(default_factory=dict)
    """Per (core index in its chip 0..3, dendrite) — the recorded chip's bias generators, one
    per core: multiplies that dendrite's jumps on that core of every chip (default 1)."""
    core_synapse_tau: dict = field(default_factory=dict)
    """Per (core index in its chip, dendrite): multiplies that dendrite's τ there."""
    core_refractory: dict = field(default_factory=dict)
    """Per core index in its chip: multiplies the refractory period (default 1)."""
    neuron_mismatch: float = 1.0
    """Share of the mismatch CV that per-neuron circuit values (soma, dendrites, adaptation) are
    drawn with; the per-CAM-entry circuits (weight, pulse extender, delay) get the whole CV."""

    def __post_init__(self):  # own copies, so a table never changes behind its users' backs
        for name in ("efficacy", "core_efficacy", "core_synapse_tau", "core_refractory"):
            object.__setattr__(self, name, dict(getattr(self, name)))

    def with_values(self, **changes) -> "Calibration":
        return replace(self, **changes)


NOMINAL = Calibration()

CALIBRATION = Calibration(
    efficacy={"AMPA": 0.0002466, "NMDA": 0.001266, "GABA": 0.2950, "SHUNT": 1.182},
    synapse_tau=0.4909, refractory=2.005, leak=0.4168,
    delay_capacitance_F=2.528e-12,
    core_efficacy={(2, "AMPA"): 6.611, (0, "SHUNT"): 1e-4, (2, "SHUNT"): 332.5},
    core_synapse_tau={(2, "AMPA"): 0.5522, (2, "NMDA"): 0.6345, (2, "GABA"): 0.2562, (2, "SHUNT"): 1.854},
    core_refractory={2: 1.413},
    neuron_mismatch=0.233,
)
"""The table in force by default: fitted values, except core 0's SHUNT efficacy, set by hand as
docs/model.md ("Calibration") says and why."""
