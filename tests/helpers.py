"""Shared test helpers: the plant vector field and random states."""

from __future__ import annotations

import numpy as np


def plant_rhs(state: np.ndarray, u: tuple[float, float]) -> np.ndarray:
    """The force-controlled unicycle, eqs. (WMR-1), (WMR-2)."""
    _, _, theta, v, omega = state
    return np.array([v * np.cos(theta), v * np.sin(theta), omega, u[0], u[1]])


def directional_derivative(fun, state, u, step: float = 1e-6) -> float:
    """d/dt fun(state(t)) along the plant flow, by a 4th-order central difference."""
    state = np.asarray(state, dtype=float)
    d = plant_rhs(state, u)
    f = [fun(state + k * step * d) for k in (-2, -1, 1, 2)]
    return (f[0] - 8 * f[1] + 8 * f[2] - f[3]) / (12 * step)


def random_states(rng: np.random.Generator, n: int, box: float = 6.0, rho_min: float = 0.2):
    """n states (x, y, theta, v, omega) with rho >= rho_min, away from alpha = +-pi."""
    out = []
    while len(out) < n:
        x, y = rng.uniform(-box, box, 2)
        if np.hypot(x, y) < rho_min:
            continue
        theta = rng.uniform(-np.pi, np.pi)
        alpha = (theta - np.arctan2(y, x) + np.pi) % (2 * np.pi) - np.pi
        if abs(abs(alpha) - np.pi) < 0.05 or abs(abs(np.arctan2(y, x)) - np.pi) < 0.05:
            continue  # keep finite differences off the branch cuts of alpha and phi
        v, omega = rng.uniform(-5, 5, 2)
        out.append(np.array([x, y, theta, v, omega]))
    return out
