"""The master's coupling orders (Gauss-Seidel, Jacobi) and clocks (float, ns).

The semantics are those of the module docstring of ``cosim.engine.master``; that libcosim
itself gives the same numbers is ``tests/test_libcosim.py``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from cosim.cli import main
from cosim.engine.master import CLOCKS, COUPLINGS, Timing, TimingError, cosimulate
from cosim.experiments.run import controller_values, plant_values, timing
from cosim.experiments.scenarios import load_scenario
from fmu_controller.controllers import Controller
from fmu_controller.vocabulary import CONTROL_NAMES, STATE_NAMES


@pytest.fixture(scope="module")
def pair(fmus):
    return fmus["SafetyController"], fmus["ForceUnicycle"]


def _scenario(name="example1", mode="qp", d=0, K=1, L=0, stop=0.3):
    return load_scenario(name).replace(
        controller=mode, delay_samples=d, plant_steps_per_sample=K, latency_steps=L, stop_time=stop
    )


def _run(pair, scenario, coupling, clock="float"):
    return cosimulate(
        *pair,
        timing(scenario, coupling=coupling, clock=clock),
        controller_values=controller_values(scenario),
        plant_values=plant_values(scenario),
    )


def test_defaults_are_gauss_seidel_and_float():
    t = Timing(1.0, 0.01)
    assert (t.coupling, t.clock) == (COUPLINGS[0], CLOCKS[0]) == ("gauss-seidel", "float")
    assert t.as_dict()["coupling"] == "gauss-seidel"


@pytest.mark.parametrize(("K", "L"), [(1, 0), (2, 0), (4, 0), (1, 2), (4, 3)])
def test_jacobi_plant_input_is_the_output_read_before_the_inputs_were_set(pair, K, L):
    """c(t_0) = u(y_0); for n >= 1 at a sample c(t_n) = u(y_{n-1}), between samples the
    committed u(y of the last sample); the plant input at t_n is c(t_{n-L}) (0 for n < L)."""
    s = _scenario(mode="nominal", K=K, L=L)
    r = _run(pair, s, "jacobi")
    law = Controller(s.params, "nominal")
    states, u = r.columns("plant", STATE_NAMES), r.columns("plant", CONTROL_NAMES)
    n = np.arange(len(r))
    seen = np.where(n % K == 0, np.maximum(n - 1, 0), n - n % K)  # the state c(t_n) is from
    expected = np.zeros_like(u)
    for i in np.flatnonzero(n >= L):
        out = law(states[seen[i - L]])
        expected[i] = out.u1, out.u2
    np.testing.assert_allclose(u, expected, rtol=0, atol=1e-9)
    assert np.all(u[:L] == 0.0)
    np.testing.assert_array_equal(r.columns("controller", CONTROL_NAMES)[: len(r) - L], u[L:])


def test_jacobi_propagates_initial_values_at_t0(pair):
    """At t_0 both orders set the controller's inputs first: the same row 0, unlike L = 1."""
    s = _scenario(stop=0.05)
    gs, jac = _run(pair, s, "gauss-seidel"), _run(pair, s, "jacobi")
    for name in gs.names:
        assert gs[name][0] == jac[name][0], name
    assert jac["plant.u1"][0] != 0.0
    late = _run(pair, s.replace(latency_steps=1), "gauss-seidel")
    assert late["plant.u1"][0] == 0.0


@pytest.mark.parametrize(("name", "K"), [("example1", 1), ("example2", 1), ("example2", 3)])
def test_without_feedthrough_both_orders_give_the_same_plant_trajectory(pair, name, K):
    """d >= 1: the outputs are committed samples, independent of the inputs of t_n."""
    s = _scenario(name, d=1, K=K, stop=1.0)
    gs, jac = _run(pair, s, "gauss-seidel"), _run(pair, s, "jacobi")
    for var in STATE_NAMES + CONTROL_NAMES:
        np.testing.assert_array_equal(gs[f"plant.{var}"], jac[f"plant.{var}"], err_msg=var)


def test_with_feedthrough_jacobi_is_one_step_later(pair):
    s = _scenario("example2", stop=0.5)
    gs, jac = _run(pair, s, "gauss-seidel"), _run(pair, s, "jacobi")
    assert np.max(np.abs(gs["plant.u1"] - jac["plant.u1"])) > 1.0


def test_ns_clock_times_are_libcosims_nanoseconds():
    t = Timing(1.0, 0.01, clock="ns", coupling="jacobi")
    n = np.arange(t.n_steps + 1)
    np.testing.assert_array_equal(t.grid(), (n * 10_000_000) / 1e9)
    assert t.step(28) == (0.28, 0.29 - 0.28)
    assert t.step(28)[1] != 0.01 and Timing(1.0, 0.01).step(28) == (28 * 0.01, 0.01)
    assert t.as_dict()["clock"] == "ns"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"coupling": "seidel"}, "coupling must be one of gauss-seidel, jacobi, got 'seidel'"),
        ({"clock": "ms"}, "clock must be one of float, ns, got 'ms'"),
        ({"clock": "ns", "step_size": 1e-10}, "step h 1e-10 s is not a whole number"),
        ({"clock": "ns", "start_time": 0.1 + 1e-12}, "start time .* not a whole number"),
    ],
)
def test_bad_coupling_or_clock_is_refused_by_name(kwargs, message):
    args = {"stop_time": 1.0, "step_size": 0.01} | kwargs
    with pytest.raises(TimingError, match=message):
        Timing(**args)


def test_cli_run_takes_the_coupling_and_writes_it(pair, tmp_path, capsys):
    args = ["run", "--scenario", "example1", "--stop-time", "0.2", "--no-figures"]
    args += ["--controller-fmu", str(pair[0]), "--plant-fmu", str(pair[1])]
    assert main([*args, "--coupling", "jacobi", "--clock", "ns", "--out", str(tmp_path)]) == 0
    config = json.loads((tmp_path / "summary.json").read_text())["config"]
    assert (config["coupling"], config["clock"]) == ("jacobi", "ns")
    assert main([*args, "--coupling", "bogus", "--out", str(tmp_path / "bad")]) == 2
    assert "coupling must be one of gauss-seidel, jacobi" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_coupling_study_page_is_its_stored_data_rendered():
    """docs/coupling-study.md equals its rendering from docs/coupling-study.json
    (regenerate both with `cosim coupling-study --doc docs/coupling-study.md`, the page
    alone with --render-only)."""
    from pathlib import Path

    from cosim.reports.coupling_study import PAGE, data_path, render

    doc = Path(__file__).resolve().parents[1] / "docs" / PAGE
    rows = json.loads(data_path(doc).read_text())["rows"]
    assert doc.read_text() == render(rows), "run `cosim coupling-study --render-only --doc ...`"
    cell = next(r for r in rows if r["example"] == "example2" and r["Ts"] == r["h"] == 0.01)
    assert cell["jacobi"]["min_h"] < 0 < cell["gauss-seidel"]["min_h"]


def test_coupling_study_plan_rows_are_the_pages_rows():
    """The pipeline's rows of the coupling plan reshape into the page's rows: one per
    example, Ts and h, with both coupling orders."""
    from cosim.experiments.plans import STEPS_PER_SAMPLE, coupling_configs
    from cosim.experiments.sweep import flat_config
    from cosim.reports.coupling_study import coupling_rows

    configs = coupling_configs()
    runs = []
    for cfg in configs:
        sc = cfg.scenario_object()
        assert sc.controller == "qp" and sc.plant_steps_per_sample in STEPS_PER_SAMPLE
        row = flat_config(cfg) | {"plant_step": sc.Ts / sc.plant_steps_per_sample}
        runs.append(row | {"min_h": 1.0, "t_violation": None, "complete": True})
    rows = coupling_rows(runs)
    assert len(rows) == len(configs) // len(COUPLINGS)
    assert all(set(COUPLINGS) <= set(r) for r in rows)
