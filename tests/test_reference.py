"""The continuous-time reference and the paper's claims (Section IV) as measured.

Measured with the reference's default (DOP853, rtol = atol = 1e-10, Radau below
rho = 1e-4), eps = 0.5, over the scenario stop times (6 s, 16 s); docs/examples.md has
the full tables. t_rho_0001: first rho < 1e-3 (the `converged` threshold).

========  =======  ============================  =======  =========  =========  ==========
example   ctrl     safety                        min_h    converged  t_rho_001  t_rho_0001
========  =======  ============================  =======  =========  =========  ==========
1         nominal  violated, first at t=0.2433   -2.071   yes        3.835      4.986
1         PMN      violated, first at t=0.3124   -33.70   yes        3.132      4.170
1         QP       safe                          1.000    yes        3.927      5.040
2         nominal  safe                          0.1376   yes        5.274      6.425
2         PMN      violated, first at t=2.781    -0.4151  yes        4.939      5.979
2         QP       safe                          0.2314   yes        12.22      13.28
========  =======  ============================  =======  =========  =========  ==========

The paper's claims for the QP controller hold with the default eps = 0.5: h > 0 in both
examples and the robot parks. eps is not in the paper; below about 0.45 the QP robot in
Example 2 creeps along the boundary (h ~ 1/sqrt(2 t)) for longer than the 16 s stop time
before it parks: eps = 0.1 parks only at t = 222 s (expected behaviour, pinned below).
Below rho = 2 rho_min the control blends into braking and the robot comes to rest.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import cosim.experiments.reference as reference
from cosim.cli import main
from cosim.experiments.metrics import SUMMARY_KEYS, first_crossing
from cosim.experiments.reference import SimulationError, simulate_reference, tolerance_check
from cosim.experiments.scenarios import load_scenario
from cosim.reports.plots import FIGURES, Trace, save_figures
from fmu_controller.qp import ACTIVE_BOTH, ACTIVE_CBF
from fmu_controller.vocabulary import EXAMPLES, MODES

RUNS = [(ex, c) for ex in EXAMPLES for c in MODES]
# The eps study's integrator (benchmarks/examples_study.py): Radau throughout, since the
# QP creeps along the boundary for minutes at small eps, where DOP853 is slow.
EPS_INTEGRATOR = {"method": "Radau", "rtol": 1e-9, "atol": 1e-9}


def _rho_below(result, level):
    return first_crossing(result.t, result.diagnostics["rho"], level)


@pytest.fixture(scope="module")
def results():
    """Reference runs of both examples with all three controllers (scenario stop times)."""
    return {
        key: simulate_reference(load_scenario(key[0]).replace(controller=key[1])) for key in RUNS
    }


@pytest.fixture(scope="module")
def summaries(results):
    return {key: r.summary() for key, r in results.items()}


@pytest.fixture(scope="module")
def eps01():
    """Example 2, QP, eps = 0.1: over the scenario's 16 s and over 300 s."""
    scenario = load_scenario("example2").replace(params={"eps": 0.1})
    return {
        "stop": simulate_reference(scenario, **EPS_INTEGRATOR),
        "long": simulate_reference(scenario, stop_time=300.0, dt_out=0.01, **EPS_INTEGRATOR),
    }


def test_result_arrays_on_uniform_grid(results):
    r = results["example1", "qp"]
    n = round(r.scenario.stop_time / 1e-3) + 1
    assert r.t.shape == (n,) and r.states.shape == (n, 5) and r.u.shape == (n, 2)
    assert np.allclose(np.diff(r.t), 1e-3) and r.t[-1] == r.scenario.stop_time
    assert np.allclose(r.states[0], r.scenario.initial_state)
    assert np.allclose(r.h, r.scenario.params.h(r.states[:, 0], r.states[:, 1]))
    assert set(r.diagnostics) == set(reference.DIAGNOSTICS)
    assert all(v.shape == (n,) for v in r.diagnostics.values())
    assert np.allclose(r.diagnostics["rho"], np.hypot(r.states[:, 0], r.states[:, 1]))
    assert set(np.unique(r.diagnostics["active_set"])) <= {0, 1, 2, 3}
    assert np.any(r.diagnostics["active_set"] > 0)
    assert not np.any(results["example1", "nominal"].diagnostics["active_set"])
    assert r.solver["method"].startswith("DOP853") and r.solver["rtol"] == 1e-10


@pytest.mark.parametrize("example", ["example1", "example2"])
def test_qp_keeps_h_positive(results, summaries, example):
    s = summaries[example, "qp"]
    assert not s["violated"] and s["t_violation"] is None
    assert results[example, "qp"].t_events["h_zero"] == ()
    assert s["min_h"] > 0.2


def test_example1_qp_reaches_origin(results, summaries):
    s = summaries["example1", "qp"]
    assert s["converged"] and s["final_rho"] < 1e-3
    assert s["t_rho_001"] == pytest.approx(3.927, abs=0.02)
    assert _rho_below(results["example1", "qp"], 1e-3) == pytest.approx(5.040, abs=0.03)
    assert s["min_h"] == pytest.approx(1.0, abs=1e-3)  # reached at the origin
    assert not s["undesirable_equilibrium"]


def test_example2_qp_reaches_origin_as_in_the_paper(results, summaries):
    s = summaries["example2", "qp"]
    assert not s["violated"] and s["min_h"] == pytest.approx(0.2314, abs=2e-3)
    assert s["converged"] and s["t_rho_001"] == pytest.approx(12.22, abs=0.05)
    assert _rho_below(results["example2", "qp"], 1e-3) == pytest.approx(13.28, abs=0.05)
    assert not s["undesirable_equilibrium"]


@pytest.mark.parametrize("key", RUNS)
def test_stop_times_leave_a_margin_after_convergence(results, key):
    """Every run reaches rho < 1e-3 at least 1 s before the scenario's stop time.

    (Example 2's QP sampled at Ts = 1 ms needs 15.0 s; the 16 s stop time covers that.)
    """
    r = results[key]
    assert _rho_below(r, 1e-3) < r.scenario.stop_time - 0.9
    assert r.diagnostics["rho"][-1] < 2e-4


def test_example2_qp_small_eps_creeps_past_the_stop_time(eps01):
    """eps = 0.1: safe, but over the 16 s the robot is stuck next to the obstacle."""
    s = eps01["stop"].summary()
    assert not s["violated"] and not s["converged"] and s["t_rho_001"] is None
    assert s["undesirable_equilibrium"]
    assert s["final_rho"] == pytest.approx(1.266, abs=0.01)
    assert 0.0 < s["final_h"] < 0.3


def test_example2_qp_small_eps_parks_only_after_minutes(eps01):
    """Not an equilibrium: a creep along the boundary with the CBF constraint binding.

    B' = 1/B makes B^2 grow by 2 per second, so h ~ 1/sqrt(2 t); the robot slides round
    the nose of the parabola and parks at t ~ 222 s (eps 0.2: 60 s, 0.3: 28 s).
    """
    r = eps01["long"]
    s = r.summary()
    assert not s["violated"] and s["converged"] and not s["undesirable_equilibrium"]
    assert s["t_rho_001"] == pytest.approx(222.4, abs=3.0)
    for t in (50.0, 100.0, 200.0):
        h = r.h[round(t / 0.01)]
        assert h * np.sqrt(2.0 * t) == pytest.approx(1.0, abs=0.05)


def test_example2_qp_cbf_caps_the_speed_far_from_the_obstacle(results):
    """With H = I, B = 1/h + v^2 + omega^2 and B' <= 1/B: the CBF binds while h ~ 180."""
    r, nominal = results["example2", "qp"], results["example2", "nominal"]
    active = r.diagnostics["active_set"]
    i1 = int(np.flatnonzero((active == ACTIVE_CBF) | (active == ACTIVE_BOTH))[0])
    t1, B = r.t[i1], r.diagnostics["B"]
    assert t1 == pytest.approx(0.094, abs=0.005) and r.h[i1] > 150.0
    later = r.t >= t1
    cap = (B[i1] ** 2 + 2.0 * (r.t[later] - t1)) ** 0.25
    speed = np.hypot(r.states[:, 3], r.states[:, 4])
    assert np.all(speed[later] <= cap * (1.0 + 1e-6))
    after = r.t >= 0.5
    assert speed[after].max() < 2.0 < 5.0 < np.hypot(*nominal.states[after, 3:].T).max()


def test_example1_qp_control_changes_fast():
    """Around t = 0.167 s u1 changes at ~1.8e4 m/s^3 for ~3 ms: relevant for sampling."""
    r = simulate_reference(load_scenario("example1"), stop_time=0.3, dt_out=1e-5)
    rate = np.abs(np.gradient(r.u[:, 0], r.t))
    assert rate.max() == pytest.approx(1.79e4, rel=0.05)
    assert r.t[np.argmax(rate)] == pytest.approx(0.1674, abs=2e-3)


@pytest.fixture(scope="module")
def long_runs():
    """Example 1 past rho < rho_min: nominal over 20 s, QP over 12 s."""
    ex1 = load_scenario("example1")
    return {
        c: simulate_reference(ex1.replace(controller=c), stop_time=stop)
        for c, stop in (("nominal", 20.0), ("qp", 12.0))
    }


@pytest.mark.parametrize(("controller", "max_u2"), [("nominal", 1e-5), ("qp", 0.2)])
def test_nothing_spins_after_rho_min(results, long_runs, controller, max_u2):
    """Below 2 rho_min the control blends into braking: the robot comes to rest."""
    r = long_runs[controller]
    rho = r.diagnostics["rho"]
    band = r.t >= _rho_below(r, 2e-6)
    assert r.t[band][0] < 8.5 and rho[band].max() <= 2e-6 and rho[-1] > 5e-7
    assert np.max(np.abs(r.u[band, 0])) < 2e-5 and np.max(np.abs(r.u[band, 1])) < max_u2
    assert np.max(np.abs(r.states[band, 3:])) < 1e-4
    assert np.max(np.abs(r.states[-1, 3:])) < 1e-10  # at rest
    # no spurious large inputs near the origin: the maxima are those of the short run
    assert np.abs(r.u).max(axis=0) == pytest.approx(
        np.abs(results["example1", controller].u).max(axis=0), rel=1e-9
    )


def test_nothing_spins_in_example2(results):
    r = results["example2", "nominal"]
    tail = r.t > r.t[-1] - 2.0
    assert np.max(r.diagnostics["rho"][tail]) < 2e-6
    assert np.max(np.abs(r.u[tail])) < 1e-3
    assert np.max(np.abs(r.states[tail, 3:])) < 1e-4
    assert np.abs(r.u[:, 1]).max() == pytest.approx(112.7, abs=0.1)  # 502 with spinning


@pytest.mark.parametrize(
    ("key", "t_violation", "t_rho_001"),
    [
        (("example1", "nominal"), 0.2433, 3.835),
        (("example1", "pmn"), 0.3124, 3.132),
        (("example2", "nominal"), None, 5.274),
        (("example2", "pmn"), 2.781, 4.939),
    ],
)
def test_nominal_and_pmn_as_measured(summaries, key, t_violation, t_rho_001):
    s = summaries[key]
    assert s["violated"] is (t_violation is not None)
    if t_violation is None:
        assert s["min_h"] == pytest.approx(0.1376, abs=2e-3)
    else:
        assert s["t_violation"] == pytest.approx(t_violation, abs=1e-3)
    assert s["converged"] and s["t_rho_001"] == pytest.approx(t_rho_001, abs=0.02)


@pytest.mark.parametrize("key", [k for k in RUNS if k[1] != "qp"])
def test_event_times_agree_with_grid_interpolation(results, summaries, key):
    r, s = results[key], summaries[key]
    t_grid = first_crossing(r.t, r.diagnostics["rho"], 0.01)
    assert s["t_rho_001"] == pytest.approx(t_grid, abs=1e-4)
    if s["violated"]:
        assert s["t_violation"] == pytest.approx(first_crossing(r.t, r.h), abs=1e-5)
    assert set(SUMMARY_KEYS) <= set(s)
    json.dumps(s)


def test_tighter_tolerance_changes_little():
    check = tolerance_check(load_scenario("example1").replace(stop_time=5.0))
    assert check["max_pos_diff"] < 1e-7
    assert max(check["max_diff"].values()) < 1e-5
    assert check["t_rho_001_diff"] < 1e-7


def test_eps_integrator_agrees_with_the_default(results):
    """The eps study's Radau at 1e-9 against the default, Example 1 QP over 6 s."""
    ref = results["example1", "qp"]
    r = simulate_reference(ref.scenario, **EPS_INTEGRATOR)
    assert np.max(np.hypot(*(r.states[:, :2] - ref.states[:, :2]).T)) < 1e-7
    assert r.summary()["t_rho_001"] == pytest.approx(ref.summary()["t_rho_001"], abs=1e-7)


def test_controller_failure_is_a_clear_error(monkeypatch):
    class Failing(reference.Controller):  # the law and every piece of it
        def _call(self, state, target, piece):
            if state[0] < 6.9:
                raise ValueError("state component x must be finite, got nan")
            return super()._call(state, target, piece)

    monkeypatch.setattr(reference, "Controller", Failing)
    with pytest.raises(SimulationError, match=r"controller 'qp' failed at t = .* must be finite"):
        simulate_reference(load_scenario("example1"), stop_time=1.0)


def test_nonfinite_input_is_a_clear_error(monkeypatch):
    class Nan(reference.Controller):  # the law and every piece of it
        def _call(self, state, target, piece):
            out, natural, guards = super()._call(state, target, piece)
            return type(out)(float("nan"), out.u2, out.h, out.B, out.V), natural, guards

    monkeypatch.setattr(reference, "Controller", Nan)
    with pytest.raises(SimulationError, match="non-finite input"):
        simulate_reference(load_scenario("example1"), stop_time=0.1)


def test_figures_overlay_several_runs(results, tmp_path):
    traces = [Trace.of(results["example2", c]) for c in ("nominal", "qp")]
    paths = save_figures(traces, results["example2", "qp"].scenario.params, tmp_path, "ex2_")
    assert set(paths) == set(FIGURES)
    for path in paths.values():
        assert path.name.startswith("ex2_") and path.stat().st_size > 5000


def test_cli_reference_writes_summary_and_figures(tmp_path, capsys):
    argv = ["reference", "--scenario", "example1", "--controller", "nominal"]
    argv += ["--stop-time", "0.5", "--out", str(tmp_path)]
    assert main(argv) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(SUMMARY_KEYS) <= set(summary)
    assert summary["controller"] == "nominal" and summary["stop_time"] == 0.5
    assert summary["violated"] and summary["t_violation"] == pytest.approx(0.2433, abs=1e-3)
    for name in FIGURES:
        assert (tmp_path / f"{name}.png").is_file()
    assert "min_h" in capsys.readouterr().out
