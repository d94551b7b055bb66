"""P of eq. (Lyap): python-control against the closed form used by the C kernel."""

from __future__ import annotations

import numpy as np
import sympy as sp
from hypothesis import given
from hypothesis import strategies as st

from fmu_controller import symbolic as S
from fmu_controller.lyapunov import lyapunov_P, output_injection_A

gain = st.floats(min_value=0.05, max_value=20.0)
_CLOSED_FORM = sp.lambdify((S.lam, S.k_rho, S.k_alpha), S.lyapunov_solution())


@given(gain, gain, gain)
def test_lyapunov_residual_and_positive_definite(lam, k_rho, k_alpha):
    A = output_injection_A(lam, k_rho, k_alpha)
    P = lyapunov_P(lam, k_rho, k_alpha)
    residual = A.T @ P + P @ A + np.eye(2)
    assert np.max(np.abs(residual)) <= 1e-9 * max(1.0, np.max(np.abs(P)) * np.max(np.abs(A)))
    assert np.all(np.linalg.eigvalsh(P) > 0)
    np.testing.assert_allclose(P, P.T, rtol=0, atol=0)


@given(gain, gain, gain)
def test_closed_form_matches_python_control(lam, k_rho, k_alpha):
    p11, p12, p22 = _CLOSED_FORM(lam, k_rho, k_alpha)
    P = lyapunov_P(lam, k_rho, k_alpha)
    np.testing.assert_allclose([p11, p12, p22], [P[0, 0], P[0, 1], P[1, 1]], rtol=1e-8)


def test_example_gains():
    """Paper gains lambda=3, k_rho=2, k_alpha=4: A is Hurwitz and P > 0."""
    A = output_injection_A(3.0, 2.0, 4.0)
    assert np.all(np.linalg.eigvals(A).real < 0)
    assert np.all(np.linalg.eigvalsh(lyapunov_P(3.0, 2.0, 4.0)) > 0)
