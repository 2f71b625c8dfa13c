"""The one table of ED-Scorbot joint constants, with sources.

Sources: RTC-research-group ED-Scorbot and Py-EDScorbotTool repositories (counts and DSR per
degree, DSR limits, software angle bounds, tuned SPID dividers, DH parameters); the MQTT
controllers (edscorbot-c-cpp, ED_Scorbot_Servitization: `angle_to_ref`, `count_to_angle`); lab accuracy
tests (their recordings: steady-state counts per DSR unit, drive train); Pittman GM9434 data sheet
(motor resistance, inductance, rotor inertia).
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
ENCODER_COUNTS_PER_MOTOR_REV = 96.0
"""Motor-shaft encoder (96 ppr × 480 gear = 46080 counts per joint revolution, nominal)."""


@dataclass(frozen=True)
class Motor:
    """Pittman GM9434-class DC motor (SI units); its torque constant is per joint (Joint)."""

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
    torque_constant_Nm_per_A: float  # = back-EMF constant (V·s/rad)
    gravity_Nm: float  # gravity torque at the motor shaft at home; at a pose, times the URDF's ratio (arm.py)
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
    def gear_ratio(self) -> float:
        """Motor revolutions per joint revolution, as the motor encoder's counts per degree give."""
        return self.counts_per_deg * 360.0 / ENCODER_COUNTS_PER_MOTOR_REV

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

# The gear ratio follows from the counts per degree (motor encoder). Counts per DSR unit, torque
# constant, gravity, viscous and Coulomb friction and load inertia of J1–J3 are fitted by least
# squares to the lab's single-joint recordings (1°, 5° and 10° steps every 0.25, 0.5 and 1 s; the
# 2° and 8° ones held out): `spikearm arm-replay --fit` (docs/robot.md); J3 refitted once gravity
# followed the pose (arm.py; J2's refit moved nothing). J4's fit left its former estimates as they
# were (mean RMS error 0.42°). Checked in tests/test_arm_replay.py, against the multi-joint runs too.
JOINTS = {j.name: j for j in (
    Joint("J1", 125.5, 3.0506, -450, 500, -155.0, 155.0, 8, 1260, 2500, 41.1,
          0.0233, 0.0, 6.8e-6, 0.0518, 6.1e-6, -90.0, 0.3585, 0.05,
          controller_dsr_per_deg=-3.0, controller_counts_per_deg=125.5),
    Joint("J2", 131.0, 9.5329, -950, 800, -85.0, 85.0, 2, 2674, 1000, 13.97,
          0.0164, -0.0072, 2.8e-5, 0.0374, 6.4e-6, 0.0, -0.098, 0.30,
          controller_dsr_per_deg=-9.4, controller_counts_per_deg=131.0),
    Joint("J3", 132.5, 3.2206, -350, 350, -112.5, 112.5, 8, 3565, 1000, 42.07,
          0.0473, 0.0300, 4.7e-6, 0.0418, 4.6e-5, 0.0, 0.065, 0.25,
          controller_dsr_per_deg=-3.1, controller_counts_per_deg=127.7),
    Joint("J4", 80.7, 17.668, -1500, 1600, -90.0, 90.0, 0, 2122, 1000, 4.58,
          0.039, 0.0, 2.0e-5, 1.5e-3, 1.0e-5, 0.0, 0.0, 0.22,
          controller_dsr_per_deg=-17.61158871, controller_counts_per_deg=1 / 0.012391573729863692),
    Joint("J5", 80.7, 80.7 / (4.6 * 13), -1500, 1600, -90.0, 90.0, 12, 1022, 107, 4.6 * 13,
          0.039, 0.0, 2.0e-5, 1.5e-3, 1.0e-5, 0.0, 0.0, 0.0, estimated=True),
    Joint("J6", 80.7, 80.7 / (4.6 * 52), -1500, 1600, -90.0, 90.0, 51, 4863, 833, 4.6 * 52,
          0.039, 0.0, 2.0e-5, 1.5e-3, 1.0e-5, 0.0, 0.0, 0.0, estimated=True),
)}


def joint(name: str) -> Joint:
    """The joint called `name` (J1..J6), with a clear error otherwise."""
    key = str(name).upper()
    if key not in JOINTS:
        raise ValueError(f"unknown joint {name!r}; the ED-Scorbot joints are {', '.join(JOINTS)}")
    return JOINTS[key]
