"""The one table of ED-Scorbot joint constants, with sources.

Sources: RTC-research-group ED-Scorbot and Py-EDScorbotTool repositories (counts and DSR per
degree, DSR limits, software angle bounds, tuned SPID dividers, DH parameters); the MQTT
controllers (edscorbot-c-cpp, ED_Scorbot_Servitization: `angle_to_ref`, `count_to_angle`); lab accuracy
tests (steady-state counts per DSR unit, peak speeds); Pittman GM9434 data sheet (motor).
J5 and J6 have no published counts/DSR calibration: their entries are marked `estimated`
(J4's wrist encoder and drive train; steady-state gain 4.6·(EI_FD+1) counts per DSR unit, as the
SPID structure gives for J1–J4; DSR per degree = counts per degree / that gain, so that a
commanded angle is the angle the joint settles at).
"""

from dataclasses import dataclass

ENCODER_CENTRE = 32768
"""Encoder counter value (16 bit) at the joint's zero."""
F_CLK_HZ = 50e6
"""SPID clock."""
SUPPLY_V = 12.0
"""PFM motor drive pulse amplitude."""
D_FD = 512
"""Derivative divider of the tuned SPIDs."""
STOP_SPEED_DEG_S = 2.0
"""A joint slower than this counts as stopped (°/s)."""


NOT_MEASURED = float("nan")


@dataclass(frozen=True)
class Motor:
    """Pittman GM9434-class DC motor (SI units)."""

    kt_Nm_per_A: float = 0.0365
    ke_V_s_per_rad: float = 0.0365
    resistance_ohm: float = 2.96
    inductance_H: float = 2.51e-3
    rotor_inertia_kg_m2: float = 4.17e-6


@dataclass(frozen=True)
class Joint:
    """One joint: encoder and reference scales, limits, tuned SPID dividers, drive train."""

    name: str
    counts_per_deg: float
    dsr_per_deg: float
    dsr_min: int
    dsr_max: int
    angle_min_deg: float
    angle_max_deg: float
    ei_fd: int
    i_fd: int
    se: int
    counts_per_dsr: float  # measured steady state (encoder counts per DSR unit)
    peak_speed_deg_s: float  # measured, 10° steps every 0.25 s (NOT_MEASURED for J5, J6)
    gear_ratio: float  # motor revolutions per joint revolution
    viscous_Nm_s_per_rad: float  # at the motor shaft
    coulomb_Nm: float  # at the motor shaft
    load_inertia_kg_m2: float  # reflected to the motor shaft
    dh_alpha_deg: float
    dh_d_m: float
    dh_a_m: float
    estimated: bool = False
    controller_dsr_per_deg: float = NOT_MEASURED
    """The MQTT controllers' `angle_to_ref` factor, signed: the DSR reference a controller applies
    for one degree on the wire (NOT_MEASURED: the controllers pass this joint's value through)."""
    controller_counts_per_deg: float = NOT_MEASURED
    """The counts per degree of the controllers' `count_to_angle`, with which they report angles."""

    @property
    def dsr_range_deg(self) -> tuple:
        """Angles (deg) the DSR limits allow."""
        return (self.dsr_min / self.dsr_per_deg, self.dsr_max / self.dsr_per_deg)

    @property
    def range_deg(self) -> tuple:
        """Usable range: inside both the software bounds and the DSR limits."""
        lo, hi = self.dsr_range_deg
        return (max(self.angle_min_deg, lo), min(self.angle_max_deg, hi))


MOTOR = Motor()

# Drive-train values: the gear ratio is fitted so that the simulated joint under its tuned SPID
# reaches the measured peak speed for 10° steps every 0.25 s (96 ppr × 480 nominal gives a 12 V
# no-load speed of 39 °/s, below the measured 50 °/s of J1); friction and load are estimates
# that keep the measured settling (≈ 0.3° error 1 s after a command). Checked in tests/test_robot.py.
JOINTS = {j.name: j for j in (
    Joint("J1", 125.5, 3.0506, -450, 500, -155.0, 155.0, 8, 1260, 2500, 40.35, 50.0,
          345.0, 2.0e-5, 2.0e-3, 2.0e-5, -90.0, 0.3585, 0.05,
          controller_dsr_per_deg=-3.0, controller_counts_per_deg=125.5),
    Joint("J2", 131.0, 9.5329, -950, 800, -85.0, 85.0, 2, 2674, 1000, 14.77, 47.0,
          366.0, 2.0e-5, 2.0e-3, 3.0e-5, 0.0, -0.098, 0.30,
          controller_dsr_per_deg=-9.4, controller_counts_per_deg=131.0),
    Joint("J3", 132.5, 3.2206, -350, 350, -112.5, 112.5, 8, 3565, 1000, 41.68, 38.0,
          466.0, 2.0e-5, 2.0e-3, 2.5e-5, 0.0, 0.065, 0.25,
          controller_dsr_per_deg=-3.1, controller_counts_per_deg=127.7),
    Joint("J4", 80.7, 17.668, -1500, 1600, -90.0, 90.0, 0, 2122, 1000, 4.58, 54.0,
          324.0, 2.0e-5, 1.5e-3, 1.0e-5, 0.0, 0.0, 0.22,
          controller_dsr_per_deg=-17.61158871, controller_counts_per_deg=1 / 0.012391573729863692),
    Joint("J5", 80.7, 80.7 / (4.6 * 13), -1500, 1600, -90.0, 90.0, 12, 1022, 107, 4.6 * 13, NOT_MEASURED,
          324.0, 2.0e-5, 1.5e-3, 1.0e-5, 0.0, 0.0, 0.0, estimated=True),
    Joint("J6", 80.7, 80.7 / (4.6 * 52), -1500, 1600, -90.0, 90.0, 51, 4863, 833, 4.6 * 52, NOT_MEASURED,
          324.0, 2.0e-5, 1.5e-3, 1.0e-5, 0.0, 0.0, 0.0, estimated=True),
)}


def joint(name: str) -> Joint:
    """The joint called `name` (J1..J6), with a clear error otherwise."""
    key = str(name).upper()
    if key not in JOINTS:
        raise ValueError(f"unknown joint {name!r}; the ED-Scorbot joints are {', '.join(JOINTS)}")
    return JOINTS[key]
