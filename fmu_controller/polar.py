"""Polar coordinates of the unicycle (Section III-A)."""

from __future__ import annotations

import math

import numpy as np


def wrap_angle(angle):
    """Wrap an angle to (-pi, pi] (scalar or array)."""
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)
    return wrapped[()] if wrapped.ndim == 0 else wrapped


def polar_coordinates(x, y, theta):
    """(rho, phi, alpha): rho = |(x, y)|, phi = atan2(y, x), alpha = theta - phi.

    alpha is wrapped to (-pi, pi]; phi = atan2(0, 0) = 0 at the origin.
    """
    rho = np.hypot(x, y)
    phi = np.arctan2(y, x)
    return rho, phi, wrap_angle(np.asarray(theta) - phi)


def polar_rates(rho: float, alpha: float, v: float, omega: float) -> tuple[float, float, float]:
    """(rho', phi', alpha') of the polar kinematics, eq. (WMR-3)."""
    s = math.sin(alpha)
    return v * math.cos(alpha), v / rho * s, omega - v / rho * s
