"""Compiled ED-Scorbot joint physics, encoder and SPID controller (docs/robot.md).

Parameters and state are named bundles of float64 arrays, one entry per joint, so several joints
advance together. Units: SI at the motor shaft (rad, rad/s, A, V, N·m), encoder counts, DSR units,
spike rates in spikes/s.
"""

from typing import NamedTuple

import numpy as np

from .._jit import jit
from . import arm
from . import joints as J


class JointParams(NamedTuple):
    """Per joint (arrays, one entry a joint): motor, drive train, encoder, limits, SPID gains."""

    kt_Nm_per_A: np.ndarray  # also the back-EMF constant (V·s/rad)
    gravity_Nm: np.ndarray  # at the motor shaft at home, times the URDF's ratio at the pose (arm.py)
    resistance_ohm: np.ndarray
    inductance_H: np.ndarray
    rotor_inertia_kg_m2: np.ndarray
    load_inertia_kg_m2: np.ndarray  # at the motor shaft at home; J1's times the URDF's ratio at the pose
    viscous_Nm_s_per_rad: np.ndarray
    coulomb_Nm: np.ndarray
    gear_ratio: np.ndarray
    counts_per_deg: np.ndarray
    min_deg: np.ndarray
    max_deg: np.ndarray
    ref_rate_per_dsr: np.ndarray  # reference spikes/s per DSR unit
    fb_rate_per_count: np.ndarray  # feedback spikes/s per encoder count
    ki_per_s: np.ndarray
    kd_s: np.ndarray
    pulse_s: np.ndarray  # spike expander: drive pulse width per output spike
    dsr_min: np.ndarray
    dsr_max: np.ndarray
    arm_slot: np.ndarray  # which of J1–J4 the joint is (0–3), −1 for J5, J6


class JointState(NamedTuple):
    """Per joint (arrays): angle and speed at the joint side, motor current, SPID integrator and
    last error (spikes/s), drive voltage, end-stop hits; and the arm's pose (J1–J4, rad), which the
    joints advanced keep up to date and the others hold."""

    theta_rad: np.ndarray
    omega_rad_s: np.ndarray
    current_A: np.ndarray
    integral: np.ndarray
    error: np.ndarray
    voltage_V: np.ndarray
    limit_hits: np.ndarray
    pose_rad: np.ndarray

INTEGRATOR_LIMIT = 2.0**17
"""18-bit signed integrator of the I block (spikes)."""
FEEDBACK_BITS = 17
"""The encoder-spike integrator generates spikes at count · f_clk / ((EI_FD+1) · 2^17)."""
PHYSICS_DT_S = 1e-4
"""Joint physics and SPID step (10 kHz; the electrical pole is integrated exactly)."""
J_ENCODER_CENTRE = float(J.ENCODER_CENTRE)
SUPPLY_V = J.SUPPLY_V


def parameters(joints, motor: J.Motor = J.MOTOR) -> JointParams:
    """The parameters of `joints` (a sequence of Joint), one entry each."""
    def col(f):
        return np.array([float(f(j)) for j in joints])

    fb = col(lambda j: J.F_CLK_HZ / ((j.ei_fd + 1) * 2.0**FEEDBACK_BITS))
    return JointParams(
        kt_Nm_per_A=col(lambda j: j.torque_constant_Nm_per_A), gravity_Nm=col(lambda j: j.gravity_Nm),
        resistance_ohm=col(lambda j: motor.resistance_ohm), inductance_H=col(lambda j: motor.inductance_H),
        rotor_inertia_kg_m2=col(lambda j: motor.rotor_inertia_kg_m2),
        load_inertia_kg_m2=col(lambda j: j.load_inertia_kg_m2),
        viscous_Nm_s_per_rad=col(lambda j: j.viscous_Nm_s_per_rad), coulomb_Nm=col(lambda j: j.coulomb_Nm),
        gear_ratio=col(lambda j: j.gear_ratio), counts_per_deg=col(lambda j: j.counts_per_deg),
        min_deg=col(lambda j: j.angle_min_deg), max_deg=col(lambda j: j.angle_max_deg),
        ref_rate_per_dsr=fb * col(lambda j: j.counts_per_dsr),  # equal to the feedback rate at steady state
        fb_rate_per_count=fb,
        ki_per_s=col(lambda j: J.F_CLK_HZ / (2.0**17 * (j.i_fd + 1))),
        kd_s=col(lambda j: J.F_CLK_HZ / (2.0**21 * (J.D_FD + 1))),
        pulse_s=col(lambda j: (j.se + 1) * 20e-9),
        dsr_min=col(lambda j: j.dsr_min), dsr_max=col(lambda j: j.dsr_max),
        arm_slot=col(arm.arm_slot))


def initial_state(joints, angle_deg=0.0, pose_deg=(0.0,) * 4) -> JointState:
    """`joints` (a sequence of Joint) at rest at `angle_deg` (one angle, or one per joint), the
    other joints of the arm at `pose_deg` (J1–J4)."""
    n = len(joints)
    z = [np.zeros(n) for _ in JointState._fields[:-1]]
    state = JointState(*z, pose_rad=np.deg2rad(np.array(pose_deg, float)))
    state.theta_rad[:] = np.deg2rad(np.broadcast_to(np.asarray(angle_deg, float), (n,)))
    for j, joint in enumerate(joints):
        if arm.arm_slot(joint) >= 0:
            state.pose_rad[arm.arm_slot(joint)] = state.theta_rad[j]
    return state


@jit
def _loads(p, s, j):
    """Joint j's gravity torque and inertia at the motor shaft (N·m, kg·m²) at the arm's pose."""
    slot = int(p.arm_slot[j])
    gravity, load = p.gravity_Nm[j], p.load_inertia_kg_m2[j]
    if slot >= 1 and gravity != 0.0:
        gravity *= arm.gravity_load_Nm(s.pose_rad, slot - 1) / arm.GRAVITY_AT_HOME_NM[slot - 1]
    if slot == 0:
        load *= arm.inertia_about_j1_kg_m2(s.pose_rad) / arm.INERTIA_AT_HOME_KG_M2
    return gravity, p.rotor_inertia_kg_m2[j] + load


@jit
def encoder_count(p, s, j):
    """The 16-bit encoder counter of joint j (centred at 32768)."""
    c = J_ENCODER_CENTRE + np.floor(np.rad2deg(s.theta_rad[j]) * p.counts_per_deg[j])
    return min(max(c, 0.0), 65535.0)


@jit
def spid_step(p, s, j, dsr_ref, count, dt_s):
    """SPID of joint j for one controller step: returns the PFM drive voltage (V).

    Reference spike rate − encoder-feedback spike rate = error rate; P passes it, I integrates
    it (18-bit, saturating), D differentiates it; the sum drives the spike expander whose
    fixed-width 12 V pulses set the duty cycle (saturating at 100 %)."""
    ref = min(max(np.round(dsr_ref), p.dsr_min[j]), p.dsr_max[j])
    err = ref * p.ref_rate_per_dsr[j] - (count - J_ENCODER_CENTRE) * p.fb_rate_per_count[j]
    integ = s.integral[j] + err * dt_s
    integ = min(max(integ, -INTEGRATOR_LIMIT), INTEGRATOR_LIMIT)
    s.integral[j] = integ
    rate = err + p.ki_per_s[j] * integ + p.kd_s[j] * (err - s.error[j]) / dt_s
    s.error[j] = err
    duty = min(max(rate * p.pulse_s[j], -1.0), 1.0)
    v = duty * SUPPLY_V
    s.voltage_V[j] = v
    return v


@jit
def joint_step(p, s, j, voltage, dt_s):
    """DC motor + gearbox + friction + gravity + end stops of joint j over dt_s (electrical pole exact)."""
    gear = p.gear_ratio[j]
    omega_m = s.omega_rad_s[j] * gear
    tau_e = p.inductance_H[j] / p.resistance_ohm[j]
    i_ss = (voltage - p.kt_Nm_per_A[j] * omega_m) / p.resistance_ohm[j]
    i = i_ss + (s.current_A[j] - i_ss) * np.exp(-dt_s / tau_e)
    gravity, inertia = _loads(p, s, j)
    torque = p.kt_Nm_per_A[j] * i - p.viscous_Nm_s_per_rad[j] * omega_m - gravity
    tc = p.coulomb_Nm[j]
    if omega_m == 0.0 and abs(torque) <= tc:
        omega_m = 0.0  # stiction holds
    else:
        direction = np.sign(omega_m) if omega_m != 0.0 else np.sign(torque)
        new = omega_m + (torque - tc * direction) / inertia * dt_s
        omega_m = 0.0 if omega_m != 0.0 and np.sign(new) != np.sign(omega_m) else new
    theta = s.theta_rad[j] + omega_m / gear * dt_s
    lo, hi = np.deg2rad(p.min_deg[j]), np.deg2rad(p.max_deg[j])
    if theta < lo or theta > hi:
        theta = min(max(theta, lo), hi)
        omega_m = 0.0
        s.limit_hits[j] += 1.0
    s.theta_rad[j], s.omega_rad_s[j], s.current_A[j] = theta, omega_m / gear, i
    if p.arm_slot[j] >= 0:
        s.pose_rad[int(p.arm_slot[j])] = theta


@jit
def advance(p, s, dsr_refs, n_steps, dt_s, out_theta, out_voltage, out_dsr):
    """Every joint under its SPID for n_steps, recording angle (rad), drive (V) and reference."""
    for k in range(n_steps):
        for j in range(p.gear_ratio.shape[0]):
            v = spid_step(p, s, j, dsr_refs[k, j], encoder_count(p, s, j), dt_s)
            joint_step(p, s, j, v, dt_s)
            out_theta[k, j] = s.theta_rad[j]
            out_voltage[k, j] = v
            out_dsr[k, j] = dsr_refs[k, j]
