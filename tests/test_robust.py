"""The sampled-data margin and the delay predictor (docs/theory.md, section 5)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import random_states
from scipy.integrate import solve_ivp

from cosim.experiments.sweep import RunConfig, run_one
from fmu_controller.component import predict_state
from fmu_controller.controllers import Controller
from fmu_controller.params import EXAMPLE1, EXAMPLE2
from fmu_controller.settings import ControllerSettings


def _hold(state, u, T, n=41):
    """Exact plant flow with u held for T (solve_ivp, tight), at n points."""

    def f(t, s):
        return [s[3] * np.cos(s[2]), s[3] * np.sin(s[2]), s[4], u[0], u[1]]

    sol = solve_ivp(
        f, (0, T), state, method="DOP853", rtol=1e-12, atol=1e-12, t_eval=np.linspace(0, T, n)
    )
    return sol.y.T


@pytest.mark.parametrize("params", [EXAMPLE1, EXAMPLE2], ids=["example1", "example2"])
@pytest.mark.parametrize("T", [5e-3, 2e-2, 5e-2])
def test_certified_margin_keeps_cbf_condition_over_the_hold(params, T):
    """The theorem of section 5.1: where the margin is certified, F2 = B' - alpha_B/B
    stays <= 0 along the exact trajectory over the whole hold interval."""
    c = Controller(params, "qp", margin_hold=T)
    plain = Controller(params, "qp")
    rng = np.random.default_rng(int(T * 1e4))
    certified = tight = 0
    for s in random_states(rng, 6000, box=4.0):
        k = c.kernel(s)
        if k["h"] <= 0 or certified == 120:
            continue
        out = c(s)
        if not out.margin_ok:
            assert (out.u1, out.u2) == (plain(s).u1, plain(s).u2)  # documented fallback
            continue
        certified += 1
        worst = -np.inf
        for q in _hold(s, (out.u1, out.u2), T):
            kq = c.kernel(q)
            assert kq["h"] > 0
            u_bar = np.array([out.u1 / kq["rho_r"], out.u2])
            F2 = kq["Lf2_B"] + np.array([kq["Lg2_B_1"], kq["Lg2_B_2"]]) @ u_bar
            worst = max(worst, F2 - kq["alpha_B_term"])
        assert worst <= 1e-9 * (1 + abs(k["B"])), (s, worst)
        tight += out.margin_nu > 0
    assert certified >= 50 and tight == certified


def test_plain_qp_violates_cbf_condition_within_holds_somewhere():
    """Without the margin the condition does fail between samples (what 5.1 fixes)."""
    c = Controller(EXAMPLE2, "qp")
    rng = np.random.default_rng(9)
    failures = 0
    for s in random_states(rng, 300, box=4.0):
        if c.kernel(s)["h"] <= 0:
            continue
        out = c(s)
        q = _hold(s, (out.u1, out.u2), 5e-2, n=5)[-1]
        kq = c.kernel(q)
        u_bar = np.array([out.u1 / kq["rho_r"], out.u2])
        F2 = kq["Lf2_B"] + np.array([kq["Lg2_B_1"], kq["Lg2_B_2"]]) @ u_bar
        failures += F2 - kq["alpha_B_term"] > 0
    assert failures > 0


def test_predictor_matches_exact_flow():
    rng = np.random.default_rng(2)
    for s in random_states(rng, 50, box=4.0):
        inputs = [tuple(rng.uniform(-20, 20, 2)) for _ in range(3)]
        exact = np.array(s, dtype=float)
        for u in inputs:
            exact = _hold(exact, u, 0.01, n=2)[-1]
        np.testing.assert_allclose(predict_state(s, inputs, 0.01), exact, rtol=0, atol=1e-10)


# -- the improvements the study reports, pinned at one representative point each -----------
@pytest.mark.parametrize(
    ("scenario", "Ts", "d", "margin", "predict"),
    [
        ("example2", 0.02, 0, 1, False),  # margin: sampling alone breaks the plain QP
        ("example2", 0.01, 2, 0, True),  # predictor: a two-sample delay
        ("example1", 0.02, 2, 0, True),
        ("example2", 0.02, 2, 1, True),  # both: delay and a long hold
    ],
)
def test_robust_variant_keeps_h_positive_where_plain_qp_fails(
    fmus, scenario, Ts, d, margin, predict
):
    stop = 8.0
    plain = run_one(RunConfig.of(scenario, controller="qp", Ts=Ts, delay_samples=d, stop_time=stop))
    robust = run_one(
        RunConfig.of(
            scenario,
            controller="qp",
            Ts=Ts,
            delay_samples=d,
            stop_time=stop,
            margin_mode=margin,
            predict_delay=predict,
        )
    )
    assert plain["violated"] and plain["min_h"] < 0
    assert not robust["violated"] and robust["min_h"] > 0 and robust["complete"]


def test_bad_robust_options_refused():
    from cosim.experiments.scenarios import load_scenario
    from fmu_controller.component import SampledController

    with pytest.raises(ValueError, match=r"margin_mode \(0: the paper.s QP.* must be in 0\.\.1"):
        SampledController(ControllerSettings(margin_mode=2))
    with pytest.raises(ValueError, match="margin_hold must be finite and >= 0"):
        Controller(EXAMPLE1, "qp", margin_hold=-1.0)
    sc = load_scenario("example1")
    with pytest.raises(ValueError, match="margin_mode .* must be in 0..1"):
        sc.replace(margin_mode=3)
    with pytest.raises(ValueError, match="predict_delay must be true or false"):
        sc.replace(predict_delay=1)
