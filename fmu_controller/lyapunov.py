"""The Lyapunov matrix P of the strict Lyapunov function V2 = xi^T P xi (eq. Lyap)."""

from __future__ import annotations

import numpy as np


def output_injection_A(lam: float, k_rho: float, k_alpha: float) -> np.ndarray:
    """A of eq. (output-injection), acting on xi = (alpha, phi)."""
    return np.array([[-k_alpha, lam * k_rho], [-k_rho, 0.0]])


def lyapunov_P(lam: float, k_rho: float, k_alpha: float) -> np.ndarray:
    """P = P^T > 0 with A^T P + P A = -I, computed with python-control.

    ``control.lyap(M, Q)`` solves M X + X M^T + Q = 0, so M = A^T gives A^T P + P A = -I.
    """
    import control  # python-control pulls in scipy.signal (~1 s): only where it is used

    A = output_injection_A(lam, k_rho, k_alpha)
    P = control.lyap(A.T, np.eye(2))
    return (P + P.T) / 2.0
