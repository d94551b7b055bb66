"""Sample-rate sensitivity, pinned: sampled-data co-simulation against the continuous
reference as Ts -> 0, safety of the QP at 1 kHz, crossings between samples, delays."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.experiments.reference import simulate_reference
from cosim.experiments.run import run_scenario
from cosim.experiments.scenarios import load_scenario
from cosim.experiments.sweep import RunConfig, run_one

STOP = 3.0
TS = (8e-3, 4e-3, 2e-3, 1e-3)


@pytest.fixture(scope="module")
def convergence(fmus):
    sc = load_scenario("example1").replace(stop_time=STOP)
    ref = simulate_reference(sc, rtol=1e-12, atol=1e-12)
    ref_h = ref.summary()["min_h"]
    errors, h_errors = [], []
    for ts in TS:
        cfg = RunConfig.of("example1", controller="qp", Ts=ts, stop_time=STOP)
        run = run_scenario(cfg.scenario_object())
        assert run.t[-1] == pytest.approx(STOP)
        errors.append(np.max(np.abs(run.states[-1] - ref.states[-1])))
        h_errors.append(abs(run.summary["min_h"] - ref_h))
    return np.array(errors), np.array(h_errors)


def test_sampled_data_converges_to_reference_with_order_one(convergence):
    """Zero-order hold is a first-order approximation: the final-state error halves
    with Ts (measured order in docs/sample-rate-study.md)."""
    errors, _ = convergence
    assert np.all(np.diff(errors) < 0), errors
    order = np.polyfit(np.log(TS), np.log(errors), 1)[0]
    assert 0.8 < order < 1.3, (order, errors)
    assert errors[-1] < 5e-2


def test_min_h_converges_to_reference(convergence):
    _, h_errors = convergence
    assert h_errors[-1] < 1e-2 and h_errors[-1] < h_errors[0]


@pytest.mark.parametrize("scenario", ["example1", "example2"])
def test_qp_keeps_h_positive_at_1_ms_without_delay(fmus, scenario):
    row = run_one(RunConfig.of(scenario, controller="qp", Ts=1e-3))
    assert row["complete"] and not row["violated"] and row["min_h"] > 0.05


def test_violation_between_two_samples_is_detected(fmus):
    """Example 2, QP, Ts = 100 ms, d = 2: h > 0 at every sample instant, yet the plant,
    observed every 1 ms, crosses h = 0 inside a hold interval."""
    row = run_one(RunConfig.of("example2", controller="qp", Ts=0.1, delay_samples=2))
    assert row["min_h_samples"] > 0 > row["min_h"]
    assert row["violated"] and row["t_violation"] is not None
    k = row["t_violation"] / 0.1
    assert abs(k - round(k)) > 0.01  # strictly between samples


@pytest.mark.parametrize("controller", ["nominal", "qp"])
def test_one_sample_delay_same_in_fmu_and_python_component(fmus, controller):
    sc = load_scenario("example2").replace(
        controller=controller, Ts=5e-3, delay_samples=1, plant_steps_per_sample=5, stop_time=4.0
    )
    fmu = run_scenario(sc)
    python = run_scenario(sc, python_controller=True)
    scale = 1 + np.abs(fmu.states)
    assert np.max(np.abs(fmu.states - python.states) / scale) <= 1e-9
    assert np.max(np.abs(fmu.u - python.u)) <= 1e-9 * (1 + np.max(np.abs(fmu.u)))
