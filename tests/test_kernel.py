"""The generated kernel against finite differences along the plant flow.

Every time derivative and Lie derivative in symbolic.py is checked as d/dt of the
corresponding function of the state, along trajectories of eqs. (WMR-1), (WMR-2).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import directional_derivative, random_states

from fmu_controller.controllers import Controller
from fmu_controller.params import EXAMPLE1, EXAMPLE2

RNG_SEED = 1
N = 200


@pytest.fixture(params=[EXAMPLE1, EXAMPLE2], ids=["example1", "example2"])
def controller(request):
    return Controller(request.param, "nominal")


def _close(a: float, b: float, scale: float, rtol: float = 1e-6) -> bool:
    return abs(a - b) <= rtol * (1.0 + abs(scale))


def test_virtual_control_rates_are_time_derivatives(controller):
    """v*_dot and omega*_dot (used in eq. u) are d/dt v*, omega* along trajectories."""
    rng = np.random.default_rng(RNG_SEED)
    for s in random_states(rng, N):
        k = controller.kernel(s)
        u = rng.uniform(-10, 10, 2)
        for name, rate in (("v_star", "v_star_dot"), ("omega_star", "omega_star_dot")):
            fd = directional_derivative(lambda q, n=name: controller.kernel(q)[n], s, u)
            assert _close(k[rate], fd, fd), (name, s, k[rate], fd)


def test_nominal_control_gives_linear_error_dynamics(controller):
    """Under eq. (u): z' = -k_z z and omega_tilde' = -k_omega omega_tilde (eq. errordyn3)."""
    rng = np.random.default_rng(RNG_SEED + 1)
    p = controller.params
    for s in random_states(rng, N):
        out = controller(s)
        k = controller.kernel(s)
        for name, gain in (("z", p.k_z), ("omega_tilde", p.k_omega)):
            fd = directional_derivative(
                lambda q, n=name: controller.kernel(q)[n], s, (out.u1, out.u2)
            )
            assert _close(fd, -gain * k[name], fd, 1e-5), (name, s, fd, -gain * k[name])


def test_lie_derivatives_of_clf(controller):
    """Lf1 calV + Lg1 calV u_bar = d/dt calV for any input, u_bar = (u1/rho, u2)."""
    rng = np.random.default_rng(RNG_SEED + 2)
    for s in random_states(rng, N):
        k = controller.kernel(s)
        u = rng.uniform(-20, 20, 2)
        u_bar = np.array([u[0] / k["rho_r"], u[1]])
        lie = k["Lf1_calV"] + np.array([k["Lg1_calV_1"], k["Lg1_calV_2"]]) @ u_bar
        fd = directional_derivative(lambda q: controller.kernel(q)["calV"], s, u)
        assert _close(lie, fd, fd), (s, lie, fd)


def test_LfV_is_derivative_along_virtual_closed_loop(controller):
    """LfV = d/dt V along eq. (errordyn), i.e. with (v, omega) = (v*, omega*)."""
    rng = np.random.default_rng(RNG_SEED + 3)
    for s in random_states(rng, N):
        k = controller.kernel(s)
        s_virtual = np.array([*s[:3], k["v_star"], k["omega_star"]])
        k_virtual = controller.kernel(s_virtual)
        fd = directional_derivative(lambda q: controller.kernel(q)["V"], s_virtual, (0.0, 0.0))
        assert _close(k_virtual["LfV"], fd, fd), (s, k_virtual["LfV"], fd)


def test_lie_derivatives_of_cbf(controller):
    """Lf2 B + Lg2 B u_bar = d/dt B (Proposition 4) where h > 0."""
    rng = np.random.default_rng(RNG_SEED + 4)
    checked = 0
    for s in random_states(rng, 20 * N):
        k = controller.kernel(s)
        if k["h"] <= 0.05 or checked == N:
            continue
        u = rng.uniform(-20, 20, 2)
        u_bar = np.array([u[0] / k["rho_r"], u[1]])
        lie = k["Lf2_B"] + np.array([k["Lg2_B_1"], k["Lg2_B_2"]]) @ u_bar
        fd = directional_derivative(lambda q: controller.kernel(q)["B"], s, u, step=1e-7)
        assert _close(lie, fd, fd, 1e-5), (s, lie, fd)
        checked += 1
    assert checked == N


def test_kernel_matches_paper_formulas_at_example1_start():
    """Spot values recomputed by hand from eqs. (virtual), V1, calV and B."""
    c = Controller(EXAMPLE1, "nominal")
    s = (7.0, 0.63, 2.55, -3.73, 4.13)
    k = c.kernel(s)
    rho, phi = np.hypot(7.0, 0.63), np.arctan2(0.63, 7.0)
    alpha = 2.55 - phi
    assert k["rho"] == pytest.approx(rho, rel=1e-15)
    assert k["alpha"] == pytest.approx(alpha, rel=1e-15)
    v_star = -2.0 * np.cos(alpha) * rho
    sinc2a = np.sin(2 * alpha) / (2 * alpha)
    omega_star = -4.0 * alpha - 2.0 * sinc2a * (alpha - 3.0 * phi)
    assert k["v_star"] == pytest.approx(v_star, rel=1e-14)
    assert k["omega_star"] == pytest.approx(omega_star, rel=1e-14)
    assert k["z"] == pytest.approx((-3.73 - v_star) / rho, rel=1e-14)
    assert k["V1"] == pytest.approx(0.5 * (rho**2 + 3.0 * phi**2 + alpha**2), rel=1e-14)
    h = 1.0 + 7.0 - 8.0 * 0.63**2
    assert k["h"] == pytest.approx(h, rel=1e-15)
    assert k["B"] == pytest.approx(1.0 / h + 0.1 * (3.73**2 + 4.13**2), rel=1e-14)
