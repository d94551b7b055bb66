"""The continuous-time reference and the paper's claims (Section IV) as measured.

Measured at rtol = atol = 1e-10, eps = 0.5 (docs/examples.md has the full tables):

========  =======  ============================  =========  =========  =========
example   ctrl     safety                        min_h      converged  t_rho_001
========  =======  ============================  =========  =========  =========
1         nominal  violated, first at t=0.2433   -2.071     yes        3.835
1         PMN      violated, first at t=0.3124   -33.70     yes        3.132
1         QP       safe                          1.000      yes        3.927
2         nominal  safe                          0.1376     yes        5.274
2         PMN      violated, first at t=2.781    -0.4151    yes        4.939
2         QP       safe                          0.2314     yes        12.22
2         QP e.1   safe (eps = 0.1)              0.2406     no: stuck at rho = 1.30
========  =======  ============================  =========  =========  =========

The paper's claim that the QP controller parks the robot in Example 2 holds for the
default eps = 0.5; with eps = 0.1 the robot ends at an undesirable equilibrium near the
boundary (docs/theory.md, section 3.3).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import cosim.reference as reference
from cosim.cli import main
from cosim.metrics import SUMMARY_KEYS, first_crossing
from cosim.plots import FIGURES, Trace, save_figures
from cosim.reference import SimulationError, simulate_reference, tolerance_check
from cosim.scenarios import load_scenario

RUNS = [(ex, c) for ex in ("example1", "example2") for c in ("nominal", "pmn", "qp")]


@pytest.fixture(scope="module")
def results():
    """Reference runs of both examples with all three controllers, plus QP eps = 0.1."""
    out = {
        key: simulate_reference(load_scenario(key[0]).replace(controller=key[1])) for key in RUNS
    }
    eps01 = load_scenario("example2").replace(params={"eps": 0.1}, stop_time=9.0)
    out["example2", "qp_eps0.1"] = simulate_reference(eps01)
    return out


@pytest.fixture(scope="module")
def summaries(results):
    return {key: r.summary() for key, r in results.items()}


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


def test_example1_qp_reaches_origin(summaries):
    s = summaries["example1", "qp"]
    assert s["converged"] and s["final_rho"] < 1e-3
    assert s["t_rho_001"] == pytest.approx(3.927, abs=0.02)
    assert s["min_h"] == pytest.approx(1.0, abs=1e-3)  # reached at the origin
    assert not s["undesirable_equilibrium"]


def test_example2_qp_reaches_origin_as_in_the_paper(summaries):
    s = summaries["example2", "qp"]
    assert not s["violated"] and s["min_h"] == pytest.approx(0.2314, abs=2e-3)
    assert s["converged"] and s["t_rho_001"] == pytest.approx(12.22, abs=0.05)
    assert not s["undesirable_equilibrium"]


def test_example2_qp_small_eps_stuck_near_boundary(summaries):
    """eps = 0.1: safe, but an undesirable equilibrium next to the obstacle."""
    s = summaries["example2", "qp_eps0.1"]
    assert not s["violated"] and not s["converged"] and s["t_rho_001"] is None
    assert s["undesirable_equilibrium"]
    assert s["final_rho"] == pytest.approx(1.298, abs=0.01)
    assert 0.0 < s["final_h"] < 0.3


def test_nothing_spins_after_rho_min(results):
    """Below 2 rho_min the control blends into braking: the robot comes to rest."""
    r = results["example2", "nominal"]
    tail = r.t > r.t[-1] - 2.0
    assert np.max(r.diagnostics["rho"][tail]) < 2e-6
    assert np.max(np.abs(r.u[tail])) < 1e-3
    assert np.max(np.abs(r.states[tail, 3:])) < 1e-4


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


def test_controller_failure_is_a_clear_error(monkeypatch):
    class Failing(reference.Controller):
        def __call__(self, state):
            if state[0] < 6.9:
                raise ValueError("state component x must be finite, got nan")
            return super().__call__(state)

    monkeypatch.setattr(reference, "Controller", Failing)
    with pytest.raises(SimulationError, match=r"controller 'qp' failed at t = .* must be finite"):
        simulate_reference(load_scenario("example1"), stop_time=1.0)


def test_nonfinite_input_is_a_clear_error(monkeypatch):
    class Nan(reference.Controller):
        def __call__(self, state):
            out = super().__call__(state)
            return type(out)(float("nan"), out.u2, out.h, out.B, out.V)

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
