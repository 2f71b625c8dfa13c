"""Forward kinematics of the ED-Scorbot from its standard DH parameters (joints table)."""

import numpy as np

from . import joints as J
from .arm import ARM_JOINTS


def link_points_m(angles_deg) -> np.ndarray:
    """Positions (m) of the base and every DH frame origin for joint angles J1..J4 (deg).

    `angles_deg` has shape (..., k), k ≤ 4 (missing joints at 0°); returns (..., k_links + 1, 3).
    """
    angles = np.atleast_1d(np.asarray(angles_deg, dtype=float))
    if angles.shape[-1] > len(ARM_JOINTS):
        raise ValueError(f"{angles.shape[-1]} joint angles given; the DH chain has {len(ARM_JOINTS)} (J1..J4)")
    full = np.zeros(angles.shape[:-1] + (len(ARM_JOINTS),))
    full[..., :angles.shape[-1]] = angles
    lead = full.shape[:-1]
    T = np.broadcast_to(np.eye(4), lead + (4, 4)).copy()
    points = [T[..., :3, 3].copy()]
    for k, name in enumerate(ARM_JOINTS):
        j = J.JOINTS[name]
        th, al = np.deg2rad(full[..., k]), np.deg2rad(j.dh_alpha_deg)
        ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(al), np.sin(al)
        A = np.zeros(lead + (4, 4))
        A[..., 0, 0], A[..., 0, 1], A[..., 0, 2], A[..., 0, 3] = ct, -st * ca, st * sa, j.dh_a_m * ct
        A[..., 1, 0], A[..., 1, 1], A[..., 1, 2], A[..., 1, 3] = st, ct * ca, -ct * sa, j.dh_a_m * st
        A[..., 2, 1], A[..., 2, 2], A[..., 2, 3] = sa, ca, j.dh_d_m
        A[..., 3, 3] = 1.0
        T = T @ A
        points.append(T[..., :3, 3].copy())
    return np.stack(points, axis=-2)
