"""NumPy oracle of the environment's dynamics — THE ONE ALLOWED SECOND COPY of the physics.

It re-implements, vectorised over envs, exactly what ``mrd_core`` does per control period
(quarter car, MR damper with its split SDIRK2 step and the coil's first-order lag,
observation, reward over the period's substeps), so that tests can
check the Rust environment against an independent implementation, and ``mrd bench env`` can
compare speeds. Nothing outside ``tests/`` and the benchmark may import it.

Randomness is not re-implemented: road samples and per-episode car parameters are taken from
the Rust env's episode setup (the road generator is tested separately against ISO 8608).
"""

from __future__ import annotations

from typing import Any

import numpy as np

SDIRK_GAMMA = 1.0 - np.sqrt(0.5)
NEWTON_ITERS = 8
SOLVE_TOL = 1e-12


class NumpyQuarterCarBatch:
    """``N`` envs over given road samples (``roads[i, k]`` at ``k`` control periods)."""

    def __init__(
        self,
        config: dict[str, dict[str, Any]],
        cars: dict[str, np.ndarray],
        roads: np.ndarray,
        road_classes: list[str] | None = None,
    ) -> None:
        d = config["damper"]
        self.d = {k: float(v) for k, v in d.items()}
        self.ms = np.asarray(cars["sprung_mass_kg"], dtype=np.float64)
        self.mu = np.asarray(cars["unsprung_mass_kg"], dtype=np.float64)
        self.ks = np.asarray(cars["suspension_stiffness_npm"], dtype=np.float64)
        self.kt = np.asarray(cars["tire_stiffness_npm"], dtype=np.float64)
        self.roads = np.asarray(roads, dtype=np.float64)
        self.n = self.ms.size
        self.period = float(config["sim"]["control_period_s"])
        self.substeps = int(config["sim"]["substeps"])
        self.levels = np.asarray(config["env"]["current_levels_a"], dtype=np.float64)
        self.warmup = round(float(config["env"]["warmup_s"]) / self.period)
        self.reward = {k: float(v) for k, v in config["reward"].items() if k not in ("form", "scaling")}
        self.squared = config["reward"]["form"] == "squared"
        # [reward] scaling = "road_class": the scales are class C's, doubled per class above it.
        if config["reward"]["scaling"] == "road_class":
            if road_classes is None:
                raise ValueError("road_classes: needed with [reward] scaling = road_class")
            self.class_scale = np.array([2.0 ** ("ABCDEFGH".index(c) - 2) for c in road_classes])
        else:
            self.class_scale = np.ones(self.ms.size)
        kinds = {
            "paper": 4,
            "paper+current": 5,
            "paper+current+wheel_acc": 6,
            "paper+current+wheel_acc+coil_current": 7,
        }
        self.n_obs = kinds[config["env"]["observation"]]
        # [z̈_s, ż_s, ż_u, z_s - z_u, previous current, z̈_u, coil current]: the divisors of docs/model.md.
        self.scale = np.array([5.0, 0.25, 1.0, 0.025, 3.0, 20.0, 3.0])[: self.n_obs]
        # The coil's lag: the current the damper feels follows the commanded one by
        # exp(-h / tau) per integration step, after each step's hysteresis update (none at 0).
        self.tau = self.d["current_lag_s"]
        self.commanded = np.zeros(self.n)
        self.coil = np.zeros(self.n)
        self.previous = np.zeros(0)
        self.zu = np.sqrt(self.d["a_hysteresis"] / (self.d["beta_per_m2"] + self.d["gamma_per_m2"]))
        self.rows = np.arange(self.n)

    # -- model pieces -----------------------------------------------------------------------
    def _set_current(self, current: np.ndarray) -> None:
        d = self.d
        self.alpha = d["alpha_a_npm"] + d["alpha_b_npm_per_a"] * current
        self.c0 = d["c0_a_nspm"] + d["c0_b_nspm_per_a"] * current
        self.c1 = d["c1_a_nspm"] + d["c1_b_nspm_per_a"] * current
        self.inv = 1.0 / (self.c0 + self.c1)

    def _force(self, xdot: np.ndarray, z: np.ndarray) -> np.ndarray:
        return self.c1 * (self.alpha * z + self.c0 * xdot) * self.inv

    def _deriv(self, s: np.ndarray, force: np.ndarray, road: np.ndarray) -> np.ndarray:
        zs, vs, zu, vu = s
        spring = self.ks * (zs - zu)
        tire = self.kt * (zu - road)
        return np.stack([vs, (-spring - force) / self.ms, vu, (spring + force - tire) / self.mu])

    def _car_midpoint(self, h: float, t0: float, r0: np.ndarray, slope: np.ndarray) -> None:
        s, z = self.s, self.z
        k1 = self._deriv(s, self._force(s[1] - s[3], z), r0 + slope * t0)
        mid = s + 0.5 * h * k1
        k2 = self._deriv(mid, self._force(mid[1] - mid[3], z), r0 + slope * (t0 + 0.5 * h))
        self.s = s + h * k2

    def _rate_and_slope(self, z: np.ndarray, xdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = self.d
        v = (self.c1 * xdot - self.alpha * z) * self.inv
        dv = -self.alpha * self.inv
        sv = np.where(v >= 0.0, 1.0, -1.0)
        g = d["a_hysteresis"] - d["gamma_per_m2"] * sv * z * np.abs(z) - d["beta_per_m2"] * z * z
        df = dv * g - 2.0 * d["gamma_per_m2"] * np.abs(v) * np.abs(z) - 2.0 * d["beta_per_m2"] * v * z
        return v * g, df

    def _solve(self, base: np.ndarray, h: float, xdot: np.ndarray, guess: np.ndarray) -> np.ndarray:
        z = guess.copy()
        active = np.ones_like(z, dtype=bool)
        tol = SOLVE_TOL * self.zu
        for _ in range(NEWTON_ITERS):
            f, df = self._rate_and_slope(z, xdot)
            step = (z - base - h * f) / (1.0 - h * df)
            z = np.where(active, z - step, z)
            active &= ~(np.abs(step) <= tol)
            if not active.any():
                break
        return z

    def _damper_advance(self, xdot: np.ndarray, dt: float) -> None:
        z0 = self.z
        hg = SDIRK_GAMMA * dt
        y1 = self._solve(z0, hg, xdot, z0)
        k1 = (y1 - z0) / hg
        base2 = z0 + (1.0 - SDIRK_GAMMA) * dt * k1
        z1 = self._solve(base2, hg, xdot, y1 + (y1 - z0))
        self.z = np.where(np.abs(z0) <= self.zu, np.clip(z1, -self.zu, self.zu), z1)

    def _period(self, current: np.ndarray) -> None:
        self.commanded = current
        if self.tau <= 0.0:
            self.coil = current
            self._set_current(current)
        r0 = self.roads[self.rows, self.k]
        r1 = self.roads[self.rows, self.k + 1]
        slope = (r1 - r0) / self.period
        h = self.period / self.substeps
        # Each output's mean |y| and mean y^2 over the period, by the trapezoid rule over its start
        # (at the coil's current when the period starts: the new command without a lag) and its
        # substep ends (what the reward charges).
        sums = np.zeros((2, 3, self.n))

        def charge(road: np.ndarray, weight: float) -> None:
            zs, vs, zu, vu = self.s
            force = self._force(vs - vu, self.z)
            out = np.stack([(-self.ks * (zs - zu) - force) / self.ms, zs - zu, self.kt * (zu - road)])
            sums[0] += weight * np.abs(out)
            sums[1] += weight * out * out

        charge(r0, 0.5)
        for j in range(self.substeps):
            t0 = j * h
            self._car_midpoint(0.5 * h, t0, r0, slope)
            self._damper_advance(self.s[1] - self.s[3], h)
            if self.tau > 0.0:
                self.coil = self.commanded + (self.coil - self.commanded) * np.exp(-h / self.tau)
                self._set_current(self.coil)
            self._car_midpoint(0.5 * h, t0 + 0.5 * h, r0, slope)
            last = j + 1 == self.substeps
            charge(r1 if last else r0 + slope * (t0 + h), 0.5 if last else 1.0)
        self.period_mean_abs, self.period_mean_square = sums[0] / self.substeps, sums[1] / self.substeps
        self.k += 1

    def _outputs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        zs, vs, zu, vu = self.s
        force = self._force(vs - vu, self.z)
        road = self.roads[self.rows, self.k]
        acc = (-self.ks * (zs - zu) - force) / self.ms
        return acc, zs - zu, self.kt * (zu - road), force

    def observation(self) -> np.ndarray:
        acc, defl, tire, _ = self._outputs()
        # m_s z̈_s + m_u z̈_u = -k_t (z_u - z_r): the wheel accelerometer, from Newton's law.
        wheel_acc = (-tire - self.ms * acc) / self.mu
        raw = np.stack([acc, self.s[1], self.s[3], defl, self.previous, wheel_acc, self.coil], axis=1)[:, : self.n_obs]
        return (raw / self.scale).astype(np.float32)

    # -- env API ----------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        r = self.roads[:, 0]
        self.s = np.stack([r, np.zeros(self.n), r, np.zeros(self.n)])
        self.z = np.zeros(self.n)
        self.k = 0
        self.commanded = np.zeros(self.n)
        self.coil = np.zeros(self.n)
        self._set_current(np.zeros(self.n))
        for _ in range(self.warmup):
            self._period(np.zeros(self.n))
        self.previous = np.zeros(self.n)
        return self.observation()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        self._period(self.levels[actions])
        self.previous = self.levels[actions]
        w = self.reward

        def penalty(i: int, scale: np.ndarray) -> np.ndarray:
            # The period's mean square (or mean |y|) over its substeps, normalised.
            return self.period_mean_square[i] / (scale * scale) if self.squared else self.period_mean_abs[i] / scale

        terms = np.stack(
            [
                np.full(self.n, w["constant"]),
                -w["body_acc_weight"] * penalty(0, w["body_acc_scale_mps2"] * self.class_scale),
                -w["deflection_weight"] * penalty(1, w["deflection_scale_m"] * self.class_scale),
                -w["tire_load_weight"] * penalty(2, w["tire_load_scale_n"] * self.class_scale),
            ],
            axis=1,
        )
        reward = ((terms[:, 0] + terms[:, 1]) + terms[:, 2]) + terms[:, 3]
        return self.observation(), reward, terms
