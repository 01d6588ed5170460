"""Stationary covariance of the linear passive quarter car on the filtered-white-noise road.

This is an independent analytic check (MODEL.md §3), not a second simulator: it solves the
Lyapunov equation ``A P + P Aᵀ + G W Gᵀ = 0`` for the 5-state linear system
``[z_s, ż_s, z_u, ż_u, z_r]`` with the road noise intensity 1/2 that gives the ISO one-sided PSD.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

N0 = 0.1
N00 = 0.011
GQ0 = {c: 16e-6 * 4**i for i, c in enumerate("ABCDEFGH")}


def stationary_rms(
    road_class: str,
    speed_mps: float = 20.0,
    ms: float = 320.0,
    mu: float = 40.0,
    ks: float = 22_000.0,
    kt: float = 190_000.0,
    cs: float = 1_500.0,
) -> dict[str, float]:
    a = 2 * np.pi * N00 * speed_mps
    b = 2 * np.pi * N0 * np.sqrt(GQ0[road_class] * speed_mps)
    A = np.array(
        [
            [0, 1, 0, 0, 0],
            [-ks / ms, -cs / ms, ks / ms, cs / ms, 0],
            [0, 0, 0, 1, 0],
            [ks / mu, cs / mu, -(ks + kt) / mu, -cs / mu, kt / mu],
            [0, 0, 0, 0, -a],
        ]
    )
    Q = np.zeros((5, 5))
    Q[4, 4] = 0.5 * b * b
    P = solve_continuous_lyapunov(A, -Q)
    c_acc = A[1]
    c_def = np.array([1.0, 0, -1, 0, 0])
    c_tire = np.array([0, 0, kt, 0, -kt])
    return {
        "rms_body_acc_mps2": float(np.sqrt(c_acc @ P @ c_acc)),
        "rms_suspension_deflection_m": float(np.sqrt(c_def @ P @ c_def)),
        "rms_dynamic_tire_load_n": float(np.sqrt(c_tire @ P @ c_tire)),
    }
