"""cosim.experiments.metrics on synthetic data with known answers."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.experiments.metrics import SUMMARY_KEYS, first_crossing, summarize
from fmu_controller.params import EXAMPLE1


def run(x, y, v=None, omega=None, u=None, t=None):
    """Synthetic run: states from x(t), y(t) arrays, zeros elsewhere."""
    n = len(x)
    t = np.linspace(0.0, 1.0, n) if t is None else t
    states = np.zeros((n, 5))
    states[:, 0], states[:, 1] = x, y
    if v is not None:
        states[:, 3] = v
    if omega is not None:
        states[:, 4] = omega
    u = np.zeros((n, 2)) if u is None else u
    return t, states, u


def test_first_crossing_interpolates_linearly():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    assert first_crossing(t, [3.0, 1.0, -1.0, -3.0]) == pytest.approx(1.5)
    assert first_crossing(t, [3.0, 2.0, 0.0, 1.0]) == pytest.approx(2.0)  # touch counts
    assert first_crossing(t, [-1.0, 1.0, 2.0, 3.0]) == 0.0
    assert first_crossing(t, [1.0, 0.5, 0.25, 0.1]) is None
    assert first_crossing(t, [1.0, 0.5, 0.25, 0.1], level=0.4) == pytest.approx(1.0 + 0.1 / 0.25)
    # only the first of several crossings
    assert first_crossing(t, [1.0, -1.0, 1.0, -1.0]) == pytest.approx(0.5)
    # a NaN sample counts as a crossing at its own time
    assert first_crossing(t, [1.0, np.nan, 1.0, 1.0]) == 1.0


def test_violation_time_interpolated():
    # h = 1 - 2 t on t in [0, 1]: crosses 0 at t = 0.5; grid of 0.3 s misses it.
    t = np.array([0.0, 0.3, 0.6, 0.9])
    h = 1.0 - 2.0 * t
    s = summarize(*run(np.ones(4), np.zeros(4), t=t), h)
    assert s["violated"] and s["t_violation"] == pytest.approx(0.5)
    assert s["min_h"] == pytest.approx(1.0 - 1.8)
    assert s["final_h"] == pytest.approx(h[-1])


def test_h_computed_from_params_when_not_given():
    # Example 1: h = 1 + x - 8 y^2; along y = 0, x = 1 - 3 t: h = 2 - 3 t -> 0 at t = 2/3.
    t = np.linspace(0.0, 1.0, 11)
    s = summarize(*run(1.0 - 3.0 * t, np.zeros_like(t), t=t), params=EXAMPLE1)
    assert s["t_violation"] == pytest.approx(2.0 / 3.0)
    with pytest.raises(ValueError, match="h or params"):
        summarize(*run(t, t, t=t))


def test_convergence_and_settling_time():
    # rho = exp(-t) along the x axis: rho < 0.01 at ln(100), interpolated linearly.
    t = np.linspace(0.0, 8.0, 81)
    rho = np.exp(-t)
    s = summarize(*run(rho, np.zeros_like(t), t=t), np.ones_like(t))
    i = int(np.argmax(rho < 0.01))
    expected = t[i - 1] + 0.1 * (rho[i - 1] - 0.01) / (rho[i - 1] - rho[i])
    assert s["t_rho_001"] == pytest.approx(expected)
    assert abs(s["t_rho_001"] - np.log(100.0)) < 2e-3
    assert s["converged"] and s["final_rho"] == pytest.approx(np.exp(-8.0))
    assert not s["violated"] and s["t_violation"] is None
    assert not s["undesirable_equilibrium"]
    assert s["stop_time"] == 8.0


def test_not_converged_and_never_settled():
    t = np.linspace(0.0, 1.0, 5)
    s = summarize(*run(np.full(5, 0.5), np.zeros(5), v=np.full(5, 1.0), t=t), np.ones(5))
    assert not s["converged"] and s["t_rho_001"] is None
    assert not s["undesirable_equilibrium"]  # still moving


def test_undesirable_equilibrium_thresholds():
    t = np.linspace(0.0, 1.0, 3)
    h = np.ones(3)
    stuck = summarize(*run(np.full(3, 1.2), np.full(3, 0.2), v=[1, 0.1, 0.04], t=t), h)
    assert stuck["undesirable_equilibrium"] and not stuck["converged"]
    spinning = summarize(*run(np.full(3, 1.2), np.zeros(3), omega=[0, 0, 0.06], t=t), h)
    assert not spinning["undesirable_equilibrium"]
    near = summarize(*run(np.full(3, 0.02), np.zeros(3), t=t), h)  # rho < RHO_STUCK
    assert not near["undesirable_equilibrium"]
    custom = summarize(*run(np.full(3, 0.02), np.zeros(3), t=t), h, rho_stuck=0.01)
    assert custom["undesirable_equilibrium"]


def test_max_abs_inputs_and_json():
    t = np.linspace(0.0, 1.0, 4)
    u = np.array([[1.0, -2.0], [-5.0, 0.5], [2.0, 3.0], [0.0, 0.0]])
    s = summarize(*run(np.ones(4), np.zeros(4), u=u, t=t), np.ones(4))
    assert (s["max_abs_u1"], s["max_abs_u2"]) == (5.0, 3.0)
    assert set(SUMMARY_KEYS) == set(s)
    json.dumps(s)  # plain Python types only


def test_shapes_checked():
    t = np.linspace(0.0, 1.0, 4)
    with pytest.raises(ValueError, match="expected t"):
        summarize(t, np.zeros((4, 4)), np.zeros((4, 2)), np.ones(4))
    with pytest.raises(ValueError, match="expected h"):
        summarize(t, np.zeros((4, 5)), np.zeros((4, 2)), np.ones(3))


# -- parking: final_theta, parked, t_park, reached ----------------------------------------
def _parking_run(rho, theta, t=None, v=None, omega=None):
    t, states, u = run(rho, np.zeros(len(rho)), v=v, omega=omega, t=t)
    states[:, 2] = theta
    return t, states, u


def test_wrap_angle_is_half_open_at_minus_pi():
    from cosim.experiments.metrics import wrap_angle

    values = wrap_angle([0.0, np.pi, -np.pi, 3 * np.pi, 2 * np.pi + 0.5, -0.5 - 4 * np.pi])
    assert values == pytest.approx([0.0, np.pi, np.pi, np.pi, 0.5, -0.5])


def test_parked_needs_position_and_heading_over_the_last_second():
    from cosim.experiments.metrics import THETA_PARKED

    t = np.linspace(0.0, 4.0, 5)
    rho = np.array([1.0, 0.1, 5e-4, 5e-4, 5e-4])
    ok = summarize(*_parking_run(rho, [1.0, 0.5, 0.3, 0.05, 2 * np.pi + 0.02], t), np.ones(5))
    assert ok["parked"] and ok["reached"] and ok["converged"]
    assert ok["final_theta"] == pytest.approx(0.02)
    assert ok["t_park"] == 3.0  # the heading settles one sample after the position
    turned = summarize(*_parking_run(rho, np.full(5, np.pi), t), np.ones(5))
    assert turned["reached"] and not turned["parked"] and turned["t_park"] is None
    assert turned["final_theta"] == pytest.approx(np.pi)
    edge = summarize(*_parking_run(rho, np.full(5, -THETA_PARKED), t), np.ones(5))
    assert edge["parked"] and edge["t_park"] == 2.0  # |theta| <= THETA_PARKED counts
    far = summarize(*_parking_run(np.full(5, 2e-3), np.zeros(5), t), np.ones(5))
    assert not far["reached"] and not far["parked"] and far["t_park"] is None
    custom = summarize(*_parking_run(rho, np.full(5, 0.3), t), np.ones(5), theta_parked=0.5)
    assert custom["parked"] and custom["t_park"] == 2.0 and custom["park_theta"] == 0.5
    # the pose reached only at the last sample is not parked: the window is one second
    late = summarize(*_parking_run(rho, [1.0, 1.0, 1.0, 1.0, 0.0], t), np.ones(5))
    assert late["reached"] and abs(late["final_theta"]) <= THETA_PARKED
    assert not late["parked"] and late["t_park"] is None


def test_parked_needs_rest_spinning_or_passing_through_is_not_parked():
    from cosim.experiments.metrics import PARK_OMEGA, PARK_SPEED

    t = np.linspace(0.0, 3.0, 31)
    rho = np.full(31, 1e-6)
    spinning = summarize(*_parking_run(rho, np.zeros(31), t, omega=np.full(31, 1.35)), rho)
    assert spinning["reached"] and spinning["final_theta"] == 0.0 and not spinning["parked"]
    moving = summarize(*_parking_run(rho, np.zeros(31), t, v=np.full(31, 0.05)), rho)
    assert moving["reached"] and not moving["parked"]
    edge = summarize(
        *_parking_run(
            rho, np.zeros(31), t, v=np.full(31, -PARK_SPEED), omega=np.full(31, PARK_OMEGA)
        ),
        rho,
    )
    assert edge["parked"] and edge["t_park"] == 0.0
    # the last second only: a spin that stopped 1.5 s before the end does not count
    omega = np.where(t < 1.5, 1.0, 0.0)
    stopped = summarize(*_parking_run(rho, np.zeros(31), t, omega=omega), rho)
    assert stopped["parked"] and stopped["t_park"] == pytest.approx(1.5)


def test_every_summary_records_the_parking_rule():
    from cosim.experiments import metrics as m

    t, states, u = _parking_run(np.full(3, 1.0), np.zeros(3))
    s = summarize(t, states, u, np.ones(3))
    assert {k: s[k] for k in m.parking_rule()} == {
        "park_window": m.PARK_WINDOW,
        "park_rho": m.PARK_RHO,
        "park_theta": m.THETA_PARKED,
        "park_v": m.PARK_SPEED,
        "park_omega": m.PARK_OMEGA,
    }
    assert (m.PARK_WINDOW, m.PARK_RHO, m.THETA_PARKED) == (1.0, 1e-3, 0.1)
    assert (m.PARK_SPEED, m.PARK_OMEGA) == (1e-2, 1e-2)


def test_t_park_is_from_the_last_entry_into_the_parked_set():
    from cosim.experiments.metrics import park_time

    t = np.arange(6.0)

    def states(rho, theta=0.0):
        out = np.zeros((len(t), 5))
        out[:, 0], out[:, 2] = rho, theta
        return out

    rho = np.array([5e-4, 5e-4, 0.2, 5e-4, 5e-4, 5e-4])  # parked, left, parked again
    assert park_time(t, states(rho)) == 3.0
    assert park_time(t, states(np.full(6, 5e-4))) == 0.0
    assert park_time(t, states(np.full(6, 5e-4), 0.5)) is None
    assert park_time(t, states(rho), window=2.5) is None  # entered 2 s before the end
    assert park_time([], np.zeros((0, 5))) is None


@given(
    rho=st.lists(st.floats(0.0, 2e-3), min_size=2, max_size=30),
    theta=st.lists(st.floats(-20.0, 20.0), min_size=30, max_size=30),
    omega=st.lists(st.floats(-0.05, 0.05), min_size=30, max_size=30),
)
@settings(max_examples=200, deadline=None)
def test_parking_metrics_agree_with_their_definitions(rho, theta, omega):
    from cosim.experiments.metrics import PARK_OMEGA, PARK_RHO, RHO_CONVERGED, THETA_PARKED

    n = len(rho)
    theta, omega = np.asarray(theta[:n]), np.asarray(omega[:n])
    t = np.linspace(0.0, 3.0, n)
    s = summarize(*_parking_run(np.asarray(rho), theta, t, omega=omega), np.ones(n))
    assert -np.pi < s["final_theta"] <= np.pi
    assert np.isclose(np.cos(s["final_theta"]), np.cos(theta[-1]))
    assert np.isclose(np.sin(s["final_theta"]), np.sin(theta[-1]), atol=1e-9)
    assert s["reached"] == s["converged"] == (rho[-1] < RHO_CONVERGED)
    wrapped = np.abs(np.angle(np.exp(1j * theta)))
    ok = (np.asarray(rho) <= PARK_RHO) & (wrapped <= THETA_PARKED + 1e-12)
    ok &= np.abs(omega) <= PARK_OMEGA
    # parked: every sample from the last one at or before t_end - 1 s on is in the set
    before = np.flatnonzero(t <= t[-1] - 1.0)
    assert s["parked"] == bool(before.size and ok[before[-1] :].all())
    assert (s["t_park"] is not None) == s["parked"]
    if s["parked"]:
        k = int(np.searchsorted(t, s["t_park"]))
        assert ok[k:].all() and (k == 0 or not ok[k - 1])
    json.dumps(s)
