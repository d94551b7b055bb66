"""The reference's closed-form tail at rest (``rest``): it ends a run only where the closed
loop is pure braking for good, never on rho alone, and the tail is the closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.experiments.reference import (
    braking_tail,
    closed_loop_rhs,
    rest_distance,
    simulate_reference,
)
from cosim.experiments.scenarios import load_scenario
from fmu_controller.controllers import Controller
from fmu_controller.vocabulary import MODES

RHO_MIN = load_scenario("example1").params.rho_min


def _scenario(state, stop_time=2.0, controller="qp"):
    return load_scenario("example1").replace(
        initial_state=tuple(state), stop_time=stop_time, controller=controller
    )


@pytest.mark.parametrize("mode", MODES)
def test_inside_the_rest_set_every_mode_only_brakes(mode):
    """rest_distance <= 0: the parking weight is 0, the output is u = (-k_z v, -k_w w)."""
    sc = _scenario((0.0, 0.0, 0.0, 0.0, 0.0), controller=mode)
    p, ctl = sc.params, Controller.of(sc.settings.continuous())
    rng = np.random.default_rng(3)
    for _ in range(200):
        rho = rng.uniform(0.0, RHO_MIN)
        v = rng.uniform(-1.0, 1.0) * (RHO_MIN - rho) * p.k_z
        s = (rho * math.cos(b := rng.uniform(-3, 3)), rho * math.sin(b), rng.uniform(-3, 3), v,
             rng.uniform(-3.0, 3.0))  # fmt: skip
        assert rest_distance(p, s) <= 0.0
        out = ctl(s)
        assert (out.u1, out.u2) == pytest.approx((-p.k_z * s[3], -p.k_omega * s[4]), abs=1e-15)


def test_the_braking_tail_is_the_closed_loop():
    """From a state in the rest set, the closed form equals the integrated closed loop."""
    s0 = np.array([0.4e-6, -0.2e-6, 2.5, 1.5e-6, 1.35])
    sc = _scenario(s0)
    p = sc.params
    assert rest_distance(p, s0) <= 0.0
    tau = np.linspace(0.0, 2.0, 201)
    rhs = closed_loop_rhs(Controller.of(sc.settings.continuous()))
    sol = solve_ivp(rhs, (0.0, 2.0), s0, t_eval=tau, method="DOP853", rtol=1e-12, atol=1e-16)
    tail = braking_tail(p, s0, tau)
    assert tail.shape == (5, tau.size) and np.array_equal(tail[:, 0], s0)
    assert np.max(np.abs(tail[:2] - sol.y[:2])) < 1e-12  # position (m), rho ~ 1e-6
    assert np.max(np.abs(tail[2:] - sol.y[2:])) < 1e-9
    assert tail[2, -1] == pytest.approx(s0[2] + s0[4] / p.k_omega, abs=1e-5)  # theta settles
    assert np.all(np.hypot(tail[0], tail[1]) <= RHO_MIN)


def test_a_robot_turning_at_the_goal_is_not_ended_on_rho_alone():
    """rho = 1e-7 m but moving and turning: not at rest, the reference goes on (the old
    rule, rho < 1e-5 m, held this state, turning, to the end); it leaves the braking ball,
    the law brings it back, and the run ends where braking holds for good."""
    s0 = (1e-7, 0.0, 0.3, 2e-5, 1.35)
    p = _scenario(s0).params
    assert rest_distance(p, s0) > 0.0
    r = simulate_reference(_scenario(s0, stop_time=3.0), rest=True)
    t_rest = r.solver["t_rest"]
    assert t_rest is not None and t_rest > 0.5
    assert np.hypot(r.states[:, 0], r.states[:, 1]).max() > RHO_MIN  # it left the ball
    event = simulate_reference(_scenario(s0, stop_time=t_rest)).states[-1]
    assert rest_distance(p, event) == pytest.approx(0.0, abs=1e-6)  # ended on the rest set
    s = r.summary()
    assert s["reached"] and abs(s["final_omega"]) < 1e-3 and abs(s["final_v"]) < 1e-9
    assert s["parked"] == (abs(s["final_theta"]) <= s["park_theta"])


def test_rest_and_the_full_integration_agree():
    s0 = (1e-7, 0.0, 0.3, 2e-5, 1.35)
    full = simulate_reference(_scenario(s0, stop_time=3.0))
    tail = simulate_reference(_scenario(s0, stop_time=3.0), rest=True)
    assert full.solver["t_rest"] is None and np.array_equal(full.t, tail.t)
    assert np.max(np.abs(full.states[:, :2] - tail.states[:, :2])) < 1e-9
    assert np.max(np.abs(full.states[:, 2:] - tail.states[:, 2:])) < 1e-6
    a, b = full.summary(), tail.summary()
    assert (a["parked"], a["reached"]) == (b["parked"], b["reached"])
