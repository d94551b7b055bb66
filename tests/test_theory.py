"""The readings of the paper chosen in docs/theory.md, pinned on random states."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import random_states

from fmu_controller.controllers import Controller
from fmu_controller.params import EXAMPLE1, EXAMPLE2

PARAMS = pytest.mark.parametrize("params", [EXAMPLE1, EXAMPLE2], ids=["example1", "example2"])


def _nominal_clf_terms(c, s):
    k = c.kernel(s)
    u_bar = np.array([k["u1_nom"] / k["rho_r"], k["u2_nom"]])
    L1 = np.array([k["Lg1_calV_1"], k["Lg1_calV_2"]])
    return k, k["Lf1_calV"] + L1 @ u_bar  # calV' under the nominal controller


@PARAMS
def test_LfV_negative_definite(params):
    """L_f V < 0 away from the origin (eq. 34): V is a strict Lyapunov function."""
    c = Controller(params, "nominal")
    for s in random_states(np.random.default_rng(3), 3000):
        assert c.kernel(s)["LfV"] < 0


@PARAMS
def test_alpha_sign_nominal_meets_clf_decrease(params):
    """With alpha = |zeta|^2/2 - eps LfV/(V+1) >= 0 (the negative of the printed term),
    the nominal controller meets calV' <= -alpha, i.e. F1 <= 0 with delta = 0 for
    gamma = 1; with gamma > 1 it meets F1 <= 0 wherever Lf1 calV + alpha < 0."""
    c = Controller(params, "nominal")
    n_inflated = 0
    for s in random_states(np.random.default_rng(4), 5000):
        k, calV_dot = _nominal_clf_terms(c, s)
        alpha = k["alpha_clf"]
        assert alpha > 0
        assert calV_dot + alpha <= 1e-9 * (1 + abs(calV_dot))
        a = k["Lf1_calV"] + alpha
        if a < 0:  # gamma_f(a) = a: F1 = calV' + alpha
            continue
        n_inflated += 1
    assert n_inflated > 0  # the gamma-inflated branch exists; delta absorbs it there


@PARAMS
def test_printed_sign_is_not_a_decrease_condition(params):
    """The printed alpha is <= 0: calV' <= -alpha_printed allows calV to grow."""
    c = Controller(params, "nominal")
    grows = 0
    for s in random_states(np.random.default_rng(6), 2000):
        k = c.kernel(s)
        alpha_printed = -k["alpha_clf"]
        assert alpha_printed < 0
        grows += -alpha_printed > 0
    assert grows == 2000


@PARAMS
def test_clf_constraint_feasible_where_lg_vanishes(params):
    """At z = omega_tilde = 0, Lg1 calV = 0 and Lf1 calV + alpha = (mu-eps) LfV/(V+1) <= 0,
    so the QP (and PMN) are feasible there; this needs eps < mu."""
    c = Controller(params, "qp")
    for s in random_states(np.random.default_rng(8), 500):
        k = c.kernel(s)
        on = np.array([*s[:3], k["v_star"], k["omega_star"]])
        k0 = c.kernel(on)
        assert abs(k0["z"]) < 1e-12 and abs(k0["omega_tilde"]) < 1e-12
        a = k0["Lf1_calV"] + k0["alpha_clf"]
        expected = (params.mu - params.eps) * k0["LfV"] / (k0["V"] + 1)
        assert a == pytest.approx(expected, rel=1e-9, abs=1e-12)
        assert a <= 0


def test_outside_safe_set_qp_brakes_and_reports_unsafe():
    c = Controller(EXAMPLE1, "qp")
    out = c((-5.0, 0.0, 0.3, 1.0, -2.0))  # h = 1 - 5 < 0
    assert not out.safe and out.B == 0.0
    assert (out.u1, out.u2) == (-EXAMPLE1.k_z * 1.0, EXAMPLE1.k_omega * 2.0)


def test_origin_gives_finite_control():
    """rho -> 0: divisions use rho_r = max(rho, rho_min); outputs stay finite."""
    for mode in ("nominal", "pmn", "qp"):
        c = Controller(EXAMPLE1, mode)
        for s in [(0.0, 0.0, 0.1, 0.0, 0.0), (1e-9, -1e-9, 0.2, 1e-3, -1e-3)]:
            out = c(s)
            assert np.isfinite([out.u1, out.u2, out.V, out.h, out.B]).all()
