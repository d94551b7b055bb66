"""Budgets of the continuous-time reference and the stiff creep in front of an obstacle."""

from __future__ import annotations

import json
import time

import pytest

from cosim.cli import main
from cosim.experiments.reference import simulate_reference
from cosim.experiments.scenarios import load_scenario
from cosim.experiments.sweep import RunConfig, _Progress, flat_config, run_sweep

#: The QP holds the robot in front of a keep-out ellipse across its straight path; it
#: creeps with both constraints active (v ~ 1e-3 m/s) and the closed loop turns stiff.
STUCK = """
name = "stuck"
stop_time = 15.0
controller = "qp"

[initial_state]
x = -4.0
y = 0.0
theta = 0.0
v = 0.0
omega = 0.0

[[obstacles]]
ellipse = { center = [-2.0, 0.0], semi_axes = [0.6, 3.0], angle_deg = 20.0 }
"""


@pytest.fixture(scope="module")
def stuck_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("stuck") / "stuck.toml"
    path.write_text(STUCK)
    return path


def test_stuck_qp_reference_switches_to_radau_and_finishes(stuck_file):
    """DOP853 alone needs > 60 s here (its step falls to ~2e-5 s); with the switch ~5 s
    on an idle machine. The wall-clock budget is generous (the machine may be loaded: a
    speed is a benchmark's to measure, not a test's); finishing within it is the check."""
    r = simulate_reference(load_scenario(stuck_file), max_wall=120.0)
    assert r.complete and r.stopped is None and r.t[-1] == pytest.approx(15.0)
    assert r.solver["method"] == "DOP853+Radau" and 5.0 < r.solver["t_stiff"] < 12.0
    s = r.summary()
    assert s["complete"] and not s["violated"] and not s["converged"]
    assert s["undesirable_equilibrium"] and s["final_rho"] == pytest.approx(2.74, abs=0.02)


def test_example_runs_keep_the_explicit_method():
    r = simulate_reference(load_scenario("example1"), stop_time=2.0)
    assert r.solver["method"] == "DOP853" and r.solver["t_stiff"] is None


def test_rhs_budget_gives_a_partial_result_marked_incomplete(stuck_file):
    r = simulate_reference(load_scenario(stuck_file), max_nfev=2000)
    assert not r.complete and "2000 right-hand sides" in r.stopped
    assert 0.0 < r.t[-1] < 15.0 and len(r.t) == len(r.states) == len(r.h)
    s = r.summary()
    assert s["complete"] is False and s["stopped"] == r.stopped


def test_cli_reference_wall_budget_writes_a_partial_file_set(stuck_file, tmp_path, capsys):
    out = tmp_path / "ref"
    code = main(
        ["reference", "--scenario", str(stuck_file), "--max-wall", "0.3", "--out", str(out)]
    )
    err = capsys.readouterr().err
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert "wall-clock budget of 0.3 s exhausted" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["stop_time"] < 15.0
    assert (out / "reference.npz").is_file() and all(
        (out / f).is_file() for f in summary["figures"].values()
    )


def _slow_run(config: RunConfig) -> dict:
    """A run that takes longer than any timeout of the tests for controller qp."""
    time.sleep(5.0 if config.setting_values["controller"] == "qp" else 0.0)
    return flat_config(config)


def test_sweep_run_timeout_fails_the_run_uncached_and_retries_it(tmp_path):
    configs = [RunConfig.of("example1", controller=c, Ts=0.01) for c in ("qp", "nominal")]
    first = run_sweep(configs, tmp_path, jobs=1, run=_slow_run, progress=False, run_timeout=0.5)
    assert [r["controller"] for r in first.rows] == ["nominal"]
    assert [f["controller"] for f in first.failed] == ["qp"]
    assert first.failed[0]["error"] == "RunTimeout: run exceeded 0.5 s"
    second = run_sweep(configs, tmp_path, jobs=1, run=_slow_run, progress=False, run_timeout=0.5)
    assert second.cached == 1 and len(second.failed) == 1  # tried again, not cached


def test_sweep_progress_logs_lines_when_not_on_a_terminal(capsys):
    progress = _Progress(4, 1, True, interval=0.0)
    progress.update(1, 0)
    progress.update(0, 1)
    progress.close()
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 2 and lines[0].startswith("sweep: 2/4 runs, 0 failed, ")
    assert "elapsed, ETA " in lines[0] and lines[1].startswith("sweep: 2/4 runs, 1 failed")


def test_reference_progress_lines(stuck_file, monkeypatch, capsys):
    monkeypatch.setattr("cosim.experiments.reference.LOG_INTERVAL", 0.0)
    simulate_reference(load_scenario(stuck_file), max_nfev=500, progress=True)
    lines = capsys.readouterr().err.splitlines()
    assert lines and all(line.startswith("reference: at t = ") for line in lines)
    assert lines[-1].endswith(" s elapsed") and "right-hand sides" in lines[-1]
