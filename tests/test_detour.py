"""The deadlock remedy (fmu_controller/detour.py, docs/theory.md section 7): its geometry,
the properties (P1)-(P3) of the theory, and the expected behaviour of ``blocked``."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.experiments.obstacles import ellipse_coefficients
from cosim.experiments.scenarios import load_scenario
from fmu_controller.component import SampledController
from fmu_controller.controllers import Controller, kernel_parameters
from fmu_controller.detour import (
    DWELL,
    GOAL,
    GUARD_BLOCKED,
    GUARD_VISIBLE,
    R_WAYPOINT,
    Supervisor,
    Target,
    keep_out_frames,
    segment_clearance,
)
from fmu_controller.params import EXAMPLE1, EXAMPLE2, ControllerParams
from fmu_controller.settings import ControllerSettings

ELLIPSE = {
    "center": st.tuples(st.floats(-5, 5), st.floats(-5, 5)),
    "semi_axes": st.tuples(st.floats(0.3, 2.0), st.floats(0.3, 2.0)),
    "angle_deg": st.floats(0, 180),
}


def _params(*ellipses) -> ControllerParams:
    obstacles = tuple(ellipse_coefficients(*e) for e in ellipses)
    return ControllerParams(H_v=1.0, H_omega=1.0, obstacles=obstacles)


def _supervisor(params: ControllerParams) -> Supervisor:
    return Supervisor(params, kernel_parameters(params))


@settings(max_examples=60, deadline=None)
@given(**ELLIPSE, point=st.tuples(st.floats(-8, 8), st.floats(-8, 8)))
def test_normalized_radius_is_the_ellipse_norm(center, semi_axes, angle_deg, point):
    """r(p)^2 = 1 - h/h_min: the ellipse's own norm, 1 on its boundary."""
    params = _params((center, semi_axes, angle_deg))
    (frame,) = keep_out_frames(params, kernel_parameters(params))
    qx, qy = frame.to_normalized(*point)
    h = params.h(*point)
    assert qx * qx + qy * qy == pytest.approx(1.0 - h / frame.h_min, rel=1e-9, abs=1e-9)
    back = frame.from_normalized(qx, qy)
    assert back == pytest.approx(point, abs=1e-9)
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    on_boundary = (center[0] + semi_axes[0] * c, center[1] + semi_axes[0] * s)
    assert math.hypot(*frame.to_normalized(*on_boundary)) == pytest.approx(1.0, rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    **ELLIPSE,
    a=st.tuples(st.floats(-8, 8), st.floats(-8, 8)),
    b=st.tuples(st.floats(-8, 8), st.floats(-8, 8)),
)
def test_segment_clearance_is_the_least_radius_along_the_segment(
    center, semi_axes, angle_deg, a, b
):
    params = _params((center, semi_axes, angle_deg))
    (frame,) = keep_out_frames(params, kernel_parameters(params))
    r, s = segment_clearance(frame, a, b, kernel_parameters(params))
    grid = np.linspace(0.0, 1.0, 2001)
    points = np.outer(1 - grid, a) + np.outer(grid, b)
    radii = [math.hypot(*frame.to_normalized(px, py)) for px, py in points]
    assert r <= min(radii) + 1e-6  # sqrt(1 - h/h_min): ~1e-7 absolute at the centre
    length = math.dist(frame.to_normalized(*a), frame.to_normalized(*b))
    assert r >= min(radii) - length / (len(grid) - 1) - 1e-9  # the grid resolution
    assert 0.0 <= s <= 1.0


def test_not_keep_out_sets_are_not_planned_around_so_the_examples_are_the_paper():
    """Example 1 (a parabola's inside) and 2 (a parabola's outside) have no keep-out
    ellipse: with deadlock_mode = 1 the controller is the paper's, bit for bit."""
    rng = np.random.default_rng(3)
    for params in (EXAMPLE1, EXAMPLE2):
        assert keep_out_frames(params, kernel_parameters(params)) == []
        paper, remedy = Controller(params), Controller(params, deadlock_mode=1)
        for _ in range(200):
            state = (*rng.uniform(-6, 6, 2), *rng.uniform(-3, 3, 3))
            if params.h(state[0], state[1]) <= 0:
                continue
            target = remedy.supervisor.advance(GOAL, state, 0.0)
            assert target == GOAL
            assert remedy(state, target) == paper(state)


@settings(max_examples=80, deadline=None)
@given(
    **ELLIPSE,
    radius=st.floats(1.0, 3.0),
    bearing=st.floats(-math.pi, math.pi),
    side=st.sampled_from((-1, 1)),
)
def test_p3_the_way_to_a_waypoint_does_not_approach_its_ellipse(
    center, semi_axes, angle_deg, radius, bearing, side
):
    """(P3): from inside the waypoint circle the normalized radius grows along the whole
    segment to the waypoint; from outside the segment keeps it >= R_WAYPOINT."""
    params = _params((center, semi_axes, angle_deg))
    kp = kernel_parameters(params)
    (frame,) = keep_out_frames(params, kp)
    p = frame.from_normalized(radius * math.cos(bearing), radius * math.sin(bearing))
    aim = frame.from_normalized(-3.0 * math.cos(bearing), -3.0 * math.sin(bearing))
    w = Supervisor.waypoint(frame, p, aim, side)
    radii = [
        math.hypot(*frame.to_normalized(p[0] + t * (w[0] - p[0]), p[1] + t * (w[1] - p[1])))
        for t in np.linspace(0.0, 1.0, 401)
    ]
    if radius <= R_WAYPOINT:
        assert np.all(np.diff(radii) >= -1e-9)
    else:
        assert min(radii) >= R_WAYPOINT - 1e-9


@settings(max_examples=100, deadline=None)
@given(
    x=st.floats(-7, 7),
    y=st.floats(-7, 7),
    theta=st.floats(-math.pi, math.pi),
    v=st.floats(-3, 3),
    omega=st.floats(-3, 3),
    forward=st.booleans(),
)
def test_p1_every_target_meets_the_same_cbf_condition(x, y, theta, v, omega, forward):
    """(P1): the target (and the mirrored unicycle of a forward waypoint) changes the
    CLF row only; the input meets the paper's CBF condition in the real coordinates,
    dB/dt = Lf2 B + dB/dv u1 + dB/domega u2 <= alpha_B / B, for every target."""
    params = _params(((-3.0, 0.2), (1.5, 2.0), 0.0), ((2.0, -3.0), (0.6, 1.0), 30.0))
    if params.h(x, y) <= 1e-3:
        return
    ctl = Controller(params, deadlock_mode=1)
    target = Target(True, -3.0, 3.0, 0.7, forward, 0)
    out = ctl((x, y, theta, v, omega), target)
    for c in params.obstacles:
        c0, cx, cy, cxx, cxy, cyy = c
        h = c0 + cx * x + cy * y + cxx * x * x + cxy * x * y + cyy * y * y
        hx, hy = cx + 2 * cxx * x + cxy * y, cy + 2 * cyy * y + cxy * x
        B = 1 / h + params.H_v * v * v + params.H_omega * omega * omega
        dB = -(hx * v * math.cos(theta) + hy * v * math.sin(theta)) / h**2
        dB += 2 * params.H_v * v * out.u1 + 2 * params.H_omega * omega * out.u2
        assert dB <= params.alpha_B / B + 1e-7 * max(1.0, abs(dB))


def test_p2_no_switch_within_the_dwell_time():
    params = _params(((-3.0, 0.2), (1.5, 2.0), 0.0))
    sup = _supervisor(params)
    near = (-4.9, 0.2, 0.0, 0.0, 0.0)  # in front of the ellipse, the goal behind it
    assert sup.guards(GOAL, near)[GUARD_BLOCKED] <= 0.0
    target = sup.advance(GOAL, near, 1.0)
    assert target.detour and target.since == 1.0
    goal_visible = (0.5, -4.0, 0.0, 0.0, 0.0)  # the goal in view, clear of the ellipse
    assert sup.advance(target, goal_visible, 1.0 + 0.5 * DWELL) is target
    back = sup.advance(target, goal_visible, 1.0 + DWELL)
    assert back == Target(since=1.0 + DWELL, sides=target.sides)


def test_sides_are_kept_across_replans():
    params = _params(((-3.0, 0.2), (1.5, 2.0), 0.0))
    sup = _supervisor(params)
    first = sup.plan(GOAL.sides, (-5.0, 0.25, 0.0, 0.0, 0.0))
    again = sup.plan(first.sides, (-5.0, 0.15, 0.0, 0.0, 0.0))  # across the centre line
    assert first.sides[0] != 0 and again.sides[0] == first.sides[0]
    assert np.sign(again.y - 0.2) == np.sign(first.y - 0.2)


def _sampled_run(scenario, deadlock_mode: int) -> tuple[float, float]:
    """(final rho, min h) of the Python component at the scenario's Ts against an RK4
    plant (10 steps per sample)."""
    c = SampledController(scenario.settings.replace(controller="qp", deadlock_mode=deadlock_mode))
    c.initialize(0.0)
    s, t, min_h = np.array(scenario.initial_state), 0.0, math.inf
    for _ in range(round(scenario.stop_time / scenario.Ts)):
        c.set_inputs(s)
        o = c.outputs()
        c.do_step(t, scenario.Ts)
        t += scenario.Ts
        step = scenario.Ts / 10
        for _ in range(10):

            def f(q, u=(o["u1"], o["u2"])):
                return np.array([q[3] * math.cos(q[2]), q[3] * math.sin(q[2]), q[4], *u])

            k1 = f(s)
            k2 = f(s + step / 2 * k1)
            k3 = f(s + step / 2 * k2)
            k4 = f(s + step * k3)
            s = s + step / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        min_h = min(min_h, scenario.params.h(s[0], s[1]))
    return float(np.hypot(s[0], s[1])), float(min_h)


def test_blocked_scenario_the_paper_is_held_and_the_remedy_parks():
    """cosim/scenarios/blocked.toml at its Ts = 10 ms: the paper's QP is held in front of
    the ellipse (rho > 5 m at the stop time), the remedy parks; both stay safe."""
    sc = load_scenario("blocked")
    rho_paper, h_paper = _sampled_run(sc, 0)
    rho_remedy, h_remedy = _sampled_run(sc, 1)
    assert rho_paper > 5.0 and h_paper > 0.0
    assert rho_remedy < 1e-3 and h_remedy > 0.0


def test_blocked_scenario_continuous_time_remedy_parks():
    from cosim.experiments.reference import simulate_reference

    ref = simulate_reference(load_scenario("blocked").replace(deadlock_mode=1))
    summary = ref.summary()
    assert ref.complete and not summary["violated"] and summary["final_rho"] < 1e-3
    assert abs(math.remainder(ref.states[-1, 2], 2 * math.pi)) < 0.01
    assert ref.solver["switches"] >= 2 and ref.diagnostics["detour"].any()
    assert not ref.diagnostics["detour"][-1]  # the last target is the goal


def test_radii_are_ordered_as_the_theory_needs():
    """docs/theory.md section 7.2: blocked below R_ENTER, visible again above R_LEAVE,
    waypoints on R_WAYPOINT beyond both (the goal is visible at a corner waypoint), and
    a waypoint placed at least TURN_MIN ahead is farther than R_ARRIVE."""
    from fmu_controller import detour

    assert 1.0 < detour.R_ENTER < detour.R_LEAVE < detour.R_WAYPOINT
    assert detour.R_NEAR > 1.0 and 0.0 < detour.TURN_MIN <= detour.TURN_MAX < math.pi / 2
    assert detour.R_WAYPOINT * math.tan(detour.TURN_MIN) > detour.R_ARRIVE


@settings(max_examples=60, deadline=None)
@given(**ELLIPSE)
def test_the_goal_can_become_visible_from_near_it_even_next_to_an_ellipse(
    center, semi_axes, angle_deg
):
    """A segment ending at the goal clears an ellipse by at most the goal's own radius:
    the thresholds shrink for an ellipse near the goal, so just beside the goal (on the
    side away from the ellipse) the goal is visible, however close the ellipse is."""
    params = _params((center, semi_axes, angle_deg))
    if params.h(0.0, 0.0) <= 0.0:
        return
    sup = _supervisor(params)
    (frame,) = sup.frames
    assert 1.0 < frame.r_enter < frame.r_leave < math.hypot(*frame.to_normalized(0.0, 0.0))
    away = np.array([-frame.xc, -frame.yc]) / max(1e-12, math.hypot(frame.xc, frame.yc))
    p = 1e-6 * away
    detour = Target(True, frame.xc, frame.yc, 0.0, False, frame.index)
    assert sup.guards(detour, (*p, 0.0, 0.0, 0.0))[GUARD_VISIBLE] <= 0.0


def test_goal_next_to_an_ellipse_is_reached_with_the_remedy():
    """The goal 0.18 m from a keep-out ellipse (normalized radius 1.18 < R_ENTER): the
    remedy goes round it and parks; before the thresholds shrank near the goal the goal
    could never become visible again and the waypoints circled the ellipse."""
    sc = load_scenario("blocked").replace(
        params=_params(((0.0, 1.0), (0.9, 0.85), 0.0)),
        initial_state=(-2.5, 3.5, 0.0, 0.0, 0.0),
        stop_time=25.0,
    )
    rho, min_h = _sampled_run(sc, 1)
    assert rho < 1e-3 and min_h > 0.0


@pytest.mark.parametrize("bad", [2, -1, 0.5, True, "1"])
def test_bad_deadlock_mode_is_refused_naming_it_and_the_range(bad):
    """In a scenario file, the controller and the component (the FMU: test_detour_fmu)."""
    from cosim.experiments.scenarios import scenario_from_dict

    doc = load_scenario("blocked").as_document() | {"deadlock_mode": bad}
    with pytest.raises(ValueError, match=r"mine\.toml: parameter deadlock_mode .* 0\.\.1, got"):
        scenario_from_dict(doc, "mine.toml")
    with pytest.raises(ValueError, match=r"parameter deadlock_mode .* 0\.\.1, got"):
        Controller(EXAMPLE1, deadlock_mode=bad)
    with pytest.raises(ValueError, match=r"parameter deadlock_mode .* 0\.\.1, got"):
        SampledController(ControllerSettings(deadlock_mode=bad))


def test_bad_deadlock_mode_on_the_command_line_exits_2(capsys):
    from cosim.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(["run", "--scenario", "blocked", "--deadlock-mode", "2"])
    assert exit_info.value.code == 2
    assert "--deadlock-mode: invalid choice: 2" in capsys.readouterr().err
