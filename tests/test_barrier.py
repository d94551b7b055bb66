"""Barrier 1 (issue 20, item 3): B = 1/h + s(h) eta^T H eta, s = h_fade / (h_fade + h)
(docs/theory.md, section 8). Its derivatives against finite differences along the plant
flow, its CBF properties, the rows it gives the QP, and the FMU against its Python twin
with several obstacles, input limits, the margin and the predictor."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import random_states
from test_controller_fmu import Slave
from test_obstacles import safe_states, with_obstacles

from fmu_controller.component import SampledController
from fmu_controller.controllers import Controller, kernel_parameters
from fmu_controller.generated import kernel as K
from fmu_controller.params import EXAMPLE1, EXAMPLE2
from fmu_controller.settings import ControllerSettings

EPS = 1e-6


@pytest.fixture(scope="module")
def controller_fmu(fmus):
    return fmus["SafetyController"]


def _fade(params, state, rho_r=1.0, coefficients=None):
    x, y, theta, v, omega = state
    c = coefficients or params.obstacles[0]
    out = K.obstacle_fade(rho_r, x, y, theta, v, omega, *c, kernel_parameters(params))
    return dict(zip(K.OBSTACLE_FADE_OUTPUTS, out, strict=True))


def _flow(state, u):
    x, y, theta, v, omega = state
    return np.array([v * math.cos(theta), v * math.sin(theta), omega, u[0], u[1]])


@pytest.mark.parametrize("params", [EXAMPLE1, EXAMPLE2, with_obstacles(3).replace(H_v=1.0)])
def test_the_lie_derivatives_are_the_time_derivative_of_B(params):
    """Bdot = Lf2 B + Lg2 B u_bar (u = (rho u_bar1, u_bar2)) by central differences of B
    along the plant flow, for every obstacle; Lg2 B = s Lg2 E."""
    rng = np.random.default_rng(5)
    params = params.replace(h_fade=0.7)
    checked = 0
    for s in safe_states(params, rng, 300):
        u = rng.uniform(-3, 3, 2)
        rho = math.hypot(s[0], s[1])
        for c in params.obstacles:
            t = _fade(params, s, rho, c)
            if t["h"] < 0.05:
                continue
            f = _flow(s, u)
            bp = _fade(params, np.asarray(s) + EPS * f, rho, c)["B"]
            bm = _fade(params, np.asarray(s) - EPS * f, rho, c)["B"]
            fd = (bp - bm) / (2 * EPS)
            lie = t["Lf2_B"] + t["Lg2_B_1"] * u[0] / rho + t["Lg2_B_2"] * u[1]
            assert lie == pytest.approx(fd, rel=1e-6, abs=1e-6 * (1 + abs(t["B"])))
            assert t["Lg2_B_1"] == pytest.approx(t["fade"] * t["Lg2_E_1"], rel=1e-14)
            assert t["Lg2_B_2"] == pytest.approx(t["fade"] * t["Lg2_E_2"], rel=1e-14)
            checked += 1
    assert checked > 50


def test_fade_and_barrier_properties():
    """s(0) = 1, s decreasing, B >= 1/h, B = the paper's B where h -> 0, B -> 1/h + h_fade
    E / h far away; with eta = 0 the row is 0 <= alpha_B / B."""
    p = EXAMPLE2.replace(H_v=1.0, H_omega=1.0, h_fade=0.5)
    paper = Controller(p, "qp")
    rng = np.random.default_rng(6)
    for s in safe_states(p, rng, 200):
        t = _fade(p, s)
        h = t["h"]
        assert t["fade"] == pytest.approx(0.5 / (0.5 + h))
        assert t["B"] >= 1.0 / h
        E = s[3] ** 2 + s[4] ** 2
        assert t["B"] == pytest.approx(1.0 / h + 0.5 / (0.5 + h) * E)
        assert t["B"] <= paper.kernel(s)["B"] * (1 + 1e-14)
        rest = _fade(p, (s[0], s[1], s[2], 0.0, 0.0))
        assert rest["Lf2_B"] == 0.0 and rest["Lg2_E_1"] == 0.0 and rest["Lg2_E_2"] == 0.0
        assert rest["alpha_B_term"] > 0.0


@pytest.mark.parametrize("n", [1, 3])
def test_barrier_1_rows_hold_for_every_obstacle(n):
    """The QP's input meets every obstacle's faded CBF condition Lf2 B_i + Lg2 B_i u_bar
    <= alpha_B / B_i (one row of the shared normal), wherever the state is safe."""
    params = with_obstacles(n).replace(H_v=1.0, H_omega=1.0)
    ctl = Controller(params, "qp", barrier=1)
    rng = np.random.default_rng(n)
    for s in safe_states(params, rng, 200):
        out = ctl(s)
        rho = math.hypot(s[0], s[1])
        if rho < 2e-6:
            continue
        for c in params.obstacles:
            t = _fade(params, s, max(rho, params.rho_min), c)
            lhs = t["Lf2_B"] + t["Lg2_B_1"] * out.u1 / rho + t["Lg2_B_2"] * out.u2
            assert lhs <= t["alpha_B_term"] + 1e-9 * (1 + abs(t["alpha_B_term"]) + abs(t["Lf2_B"]))


def test_barrier_0_is_the_paper():
    """barrier = 0 (the default) evaluates the paper's CBF: the same output as before the
    setting existed (the pinned runs hold it bit for bit in the FMU)."""
    rng = np.random.default_rng(7)
    a, b = Controller(EXAMPLE2, "qp"), Controller(EXAMPLE2, "qp", barrier=0)
    for s in random_states(rng, 200):
        assert a(s) == b(s)


@pytest.mark.parametrize("n", [1, 2, 5])
@pytest.mark.parametrize("limits", [(0.0, 0.0), (50.0, 50.0), (5.0, 0.0)])
def test_fmu_equals_python_with_barrier_1(controller_fmu, n, limits):
    params = with_obstacles(n, *limits).replace(H_v=1.0, H_omega=1.0, h_fade=0.8)
    python = Controller(params, "qp", barrier=1)
    slave = Slave(controller_fmu, params, "qp", Ts=1e-3, barrier=1)
    rng = np.random.default_rng(10 + n)
    for state in safe_states(params, rng, 40):
        slave.set_inputs(state)
        got, want = slave.outputs(), python(state)
        for name in ("u1", "u2", "h", "B", "delta1", "delta2", "cbf_slack"):
            scale = 1.0 + abs(getattr(want, name))
            assert abs(got[name] - getattr(want, name)) <= 1e-9 * scale, (name, state)
        assert got["feasible"] == want.feasible and got["safe"] == want.safe


@pytest.mark.parametrize(
    ("n", "delay", "margin", "predict"),
    [(1, 0, 1, False), (3, 1, 1, True), (2, 2, 0, True), (1, 1, 1, True)],
)
def test_fmu_sequence_equals_the_component_with_margin_and_predictor(
    controller_fmu, n, delay, margin, predict
):
    Ts = 0.01
    params = with_obstacles(n).replace(H_v=1.0, H_omega=1.0)
    settings = ControllerSettings(
        controller="qp",
        Ts=Ts,
        delay_samples=delay,
        margin_mode=margin,
        predict_delay=predict,
        barrier=1,
        params=params,
    )
    component = SampledController(settings)
    slave = Slave(controller_fmu, params, "qp", Ts, delay, None, margin, predict, barrier=1)
    rng = np.random.default_rng(20 + n)
    component.initialize(0.0)
    states = safe_states(params, rng, 60)
    nus = 0
    for k, s in enumerate(states):
        component.set_inputs(s)
        slave.set_inputs(s)
        want, got = component.outputs(), slave.outputs()
        for name in ("u1", "u2", "h", "B", "margin_nu"):
            assert abs(got[name] - want[name]) <= 1e-9 * (1 + abs(want[name])), (k, name)
        assert bool(got["margin_ok"]) == bool(want["margin_ok"])
        nus += want["margin_nu"] > 0.0
        component.do_step(k * Ts, Ts)
        slave.do_step(k * Ts, Ts)
    assert not margin or nus > 10
