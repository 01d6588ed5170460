"""Independent oracle of the causal bound (``mrd_core::causal_bound``): the full-state LQR of the linear
quarter car on the Ornstein-Uhlenbeck road, by SciPy's Riccati and Lyapunov solvers, and its Lagrangian
floor at given dual weights. Used only by the tests, to check the Rust solver."""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_continuous_are, solve_continuous_lyapunov

N0 = 0.1
N00 = 0.011
GQ0 = {c: 16e-6 * 4**i for i, c in enumerate("ABCDEFGH")}


class LinearCar:
    """State [zs-zu, zs', zu-zr, zu', zr], input the damper force (down on the body)."""

    def __init__(
        self,
        road_class: str = "C",
        speed_mps: float = 20.0,
        ms: float = 320.0,
        mu: float = 40.0,
        ks: float = 22_000.0,
        kt: float = 190_000.0,
        cs: float = 1_500.0,
    ) -> None:
        lam = 2 * np.pi * N00 * speed_mps
        sigma2 = np.pi * N0**2 * GQ0[road_class] / (2 * N00)
        self.A = np.array(
            [
                [0, 1, 0, -1, 0],
                [-ks / ms, 0, 0, 0, 0],
                [0, 0, 0, 1, lam],
                [ks / mu, 0, -kt / mu, 0, 0],
                [0, 0, 0, 0, -lam],
            ]
        )
        self.B = np.array([[0], [-1 / ms], [0], [1 / mu], [0]])
        self.G = np.sqrt(2 * lam * sigma2) * np.array([[0], [0], [-1], [0], [1]])
        self.c = np.array([-ks / ms, 0, 0, 0, 0])
        self.d = -1 / ms
        self.kt = kt
        self.passive = self.mean_squares(np.array([[0, -cs, 0, cs, 0]]))

    def mean_squares(self, K: np.ndarray) -> np.ndarray:
        """(E[acc^2], E[defl^2], E[tire^2]) of the loop u = -K x."""
        Acl = self.A - self.B @ K
        X = solve_continuous_lyapunov(Acl, -self.G @ self.G.T)
        ck = self.c - self.d * K[0]
        return np.array([ck @ X @ ck, X[0, 0], self.kt**2 * X[2, 2]])

    def active(self, wx: float, wt: float) -> tuple[float, np.ndarray]:
        """J*(w) in squared ratios to passive, and the optimum's mean-square ratios."""
        pa, px, pt = self.passive
        Q = np.outer(self.c, self.c) / pa
        Q[0, 0] += wx / px
        Q[2, 2] += wt * self.kt**2 / pt
        N = (self.c * self.d / pa).reshape(5, 1)
        R = np.array([[self.d**2 / pa]])
        P = solve_continuous_are(self.A, self.B, Q, R, s=N)
        K = np.linalg.solve(R, self.B.T @ P + N.T)
        cost = float((self.G.T @ P @ self.G).item())
        return cost, self.mean_squares(K) / self.passive

    def floor(self, wx: float, wt: float, deflection_ratio: float, tire_load_ratio: float) -> float:
        """The body-acc RMS-ratio floor the dual weights (wx, wt) give."""
        cost, _ = self.active(wx, wt)
        return float(np.sqrt(max(cost - wx * deflection_ratio**2 - wt * tire_load_ratio**2, 0.0)))
