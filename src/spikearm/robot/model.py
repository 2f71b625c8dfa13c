"""Compiled ED-Scorbot joint physics, encoder and SPID controller (docs/robot.md).

State and parameters are float64 arrays with one row per joint so several joints advance
together. Units: SI at the motor shaft (rad, rad/s, A, V, N·m), encoder counts, DSR units,
spike rates in spikes/s.
"""

import numpy as np
from numba import njit

from . import joints as J

# parameter columns
(P_KT, P_KE, P_R, P_L, P_JTOT, P_B, P_TC, P_GEAR, P_CPD, P_MIN_DEG, P_MAX_DEG,
 P_KREF, P_KFB, P_KI, P_KD, P_PULSE_S, P_DSR_MIN, P_DSR_MAX, N_PARAMS) = range(19)
# state columns
S_THETA, S_OMEGA, S_CURRENT, S_INTEGRAL, S_ERROR, S_VOLTAGE, S_LIMIT_HITS, N_STATE = range(8)

INTEGRATOR_LIMIT = 2.0**17
"""18-bit signed integrator of the I block (spikes)."""
FEEDBACK_BITS = 17
"""The encoder-spike integrator generates spikes at count · f_clk / ((EI_FD+1) · 2^17)."""
PHYSICS_DT_S = 1e-4
"""Joint physics and SPID step (10 kHz; the electrical pole is integrated exactly)."""
J_ENCODER_CENTRE = float(J.ENCODER_CENTRE)
SUPPLY_V = J.SUPPLY_V


def parameters(joint: J.Joint, motor: J.Motor = J.MOTOR) -> np.ndarray:
    """One parameter row for `joint` (see the P_* columns)."""
    p = np.zeros(N_PARAMS)
    p[P_KT], p[P_KE] = motor.kt_Nm_per_A, motor.ke_V_s_per_rad
    p[P_R], p[P_L] = motor.resistance_ohm, motor.inductance_H
    p[P_JTOT] = motor.rotor_inertia_kg_m2 + joint.load_inertia_kg_m2
    p[P_B], p[P_TC], p[P_GEAR] = joint.viscous_Nm_s_per_rad, joint.coulomb_Nm, joint.gear_ratio
    p[P_CPD], p[P_MIN_DEG], p[P_MAX_DEG] = joint.counts_per_deg, joint.angle_min_deg, joint.angle_max_deg
    p[P_KFB] = J.F_CLK_HZ / ((joint.ei_fd + 1) * 2.0**FEEDBACK_BITS)  # feedback spikes/s per count
    p[P_KREF] = p[P_KFB] * joint.counts_per_dsr  # reference spikes/s per DSR unit: equal at steady state
    p[P_KI] = J.F_CLK_HZ / (2.0**17 * (joint.i_fd + 1))  # 1/s
    p[P_KD] = J.F_CLK_HZ / (2.0**21 * (J.D_FD + 1))  # s
    p[P_PULSE_S] = (joint.se + 1) * 20e-9  # spike expander: pulse width per output spike
    p[P_DSR_MIN], p[P_DSR_MAX] = joint.dsr_min, joint.dsr_max
    return p


def initial_state(n_joints: int, angle_deg=0.0) -> np.ndarray:
    """Joints at rest at `angle_deg` (θ and ω are stored at the joint side, rad and rad/s)."""
    s = np.zeros((n_joints, N_STATE))
    s[:, S_THETA] = np.deg2rad(np.broadcast_to(np.asarray(angle_deg, float), (n_joints,)))
    return s


@njit(cache=True, nogil=True)
def encoder_count(p, s, j):
    """The 16-bit encoder counter of joint j (centred at 32768)."""
    c = J_ENCODER_CENTRE + np.floor(np.rad2deg(s[j, S_THETA]) * p[j, P_CPD])
    return min(max(c, 0.0), 65535.0)



@njit(cache=True, nogil=True)
def spid_step(p, s, j, dsr_ref, count, dt_s):
    """SPID of joint j for one controller step: returns the PFM drive voltage (V).

    Reference spike rate − encoder-feedback spike rate = error rate; P passes it, I integrates
    it (18-bit, saturating), D differentiates it; the sum drives the spike expander whose
    fixed-width 12 V pulses set the duty cycle (saturating at 100 %)."""
    ref = min(max(np.round(dsr_ref), p[j, P_DSR_MIN]), p[j, P_DSR_MAX])
    err = ref * p[j, P_KREF] - (count - J_ENCODER_CENTRE) * p[j, P_KFB]
    integ = s[j, S_INTEGRAL] + err * dt_s
    integ = min(max(integ, -INTEGRATOR_LIMIT), INTEGRATOR_LIMIT)
    s[j, S_INTEGRAL] = integ
    rate = err + p[j, P_KI] * integ + p[j, P_KD] * (err - s[j, S_ERROR]) / dt_s
    s[j, S_ERROR] = err
    duty = min(max(rate * p[j, P_PULSE_S], -1.0), 1.0)
    v = duty * SUPPLY_V
    s[j, S_VOLTAGE] = v
    return v



@njit(cache=True, nogil=True)
def joint_step(p, s, j, voltage, dt_s):
    """DC motor + gearbox + friction + end stops of joint j over dt_s (electrical pole exact)."""
    gear = p[j, P_GEAR]
    omega_m = s[j, S_OMEGA] * gear
    tau_e = p[j, P_L] / p[j, P_R]
    i_ss = (voltage - p[j, P_KE] * omega_m) / p[j, P_R]
    i = i_ss + (s[j, S_CURRENT] - i_ss) * np.exp(-dt_s / tau_e)
    torque = p[j, P_KT] * i - p[j, P_B] * omega_m
    tc = p[j, P_TC]
    if omega_m == 0.0 and abs(torque) <= tc:
        omega_m = 0.0  # stiction holds
    else:
        direction = np.sign(omega_m) if omega_m != 0.0 else np.sign(torque)
        new = omega_m + (torque - tc * direction) / p[j, P_JTOT] * dt_s
        omega_m = 0.0 if omega_m != 0.0 and np.sign(new) != np.sign(omega_m) else new
    theta = s[j, S_THETA] + omega_m / gear * dt_s
    lo, hi = np.deg2rad(p[j, P_MIN_DEG]), np.deg2rad(p[j, P_MAX_DEG])
    if theta < lo or theta > hi:
        theta = min(max(theta, lo), hi)
        omega_m = 0.0
        s[j, S_LIMIT_HITS] += 1.0
    s[j, S_THETA], s[j, S_OMEGA], s[j, S_CURRENT] = theta, omega_m / gear, i


@njit(cache=True, nogil=True)
def advance(p, s, dsr_refs, n_steps, dt_s, out_theta, out_voltage, out_dsr):
    """Every joint under its SPID for n_steps, recording angle (rad), drive (V) and reference."""
    for k in range(n_steps):
        for j in range(p.shape[0]):
            v = spid_step(p, s, j, dsr_refs[k, j], encoder_count(p, s, j), dt_s)
            joint_step(p, s, j, v, dt_s)
            out_theta[k, j] = s[j, S_THETA]
            out_voltage[k, j] = v
            out_dsr[k, j] = dsr_refs[k, j]
