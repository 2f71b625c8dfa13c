"""DYNAP-SE2 hardware limits and nominal circuit constants: the one table of chip facts.

Sources: DYNAP-SE2 datasheet figures (Richter et al. 2024;
Rockpool's DYNAP-SE2 lookup tables).
"""

MAX_CHIPS = 4
CORES_PER_CHIP = 4
NEURONS_PER_CORE = 256
CAM_ENTRIES_PER_NEURON = 64
SRAM_DESTINATIONS_PER_NEURON = 4
TAG_BITS = 11
N_TAGS = 2**TAG_BITS
WEIGHT_BITS = 4
HOP_MIN, HOP_MAX = -7, 7
COARSE_MIN, COARSE_MAX = 0, 5
FINE_MIN, FINE_MAX = 0, 255

# Nominal circuit constants (SI units).
C_MEM_F = 3e-12
C_AMPA_F = 24.5e-12
C_NMDA_F = 25e-12
C_GABA_F = 25e-12
C_SHUNT_F = 24.5e-12
C_AHP_F = 40e-12
C_REF_F = 1.5e-12
C_PULSE_F = 0.5e-12
I0_A = 0.5e-12
KAPPA_N = 0.75
KAPPA_P = 0.66
U_T_V = 0.025
V_TH_V = 0.7

DENDRITES = ("AMPA", "NMDA", "GABA", "SHUNT")
"""Dendrite types in the engine's order (index 0..3)."""

DENDRITE_CAPACITANCE_F = {"AMPA": C_AMPA_F, "NMDA": C_NMDA_F, "GABA": C_GABA_F, "SHUNT": C_SHUNT_F}
