"""Runs that stop when their answer is known (issue 22, item 2): the stop rules of both
masters and what a stopped run records."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict

import numpy as np
import pytest

from cosim.cli import main
from cosim.engine.master import FMUCallError, cosimulate
from cosim.engine.native import NativeMaster
from cosim.engine.stop import Condition, StopRule
from cosim.experiments import metrics, stopping
from cosim.experiments.native_run import RECORDED, run_scenario_native
from cosim.experiments.run import controller_values, plant_values, run_scenario, timing
from cosim.experiments.scenarios import load_scenario
from cosim.experiments.sweep import CACHE_VERSION, RunConfig, flat_config, run_one

#: Example 2, nominal, Ts = 100 ms, d = 2, h = 1 ms: the slow run of issue 22 (it blows up;
#: the divergence rule ends it at t = 1.666 s).
DIVERGING = {"controller": "nominal", "Ts": 0.1, "delay_samples": 2, "plant_steps_per_sample": 100}
#: Example 2, QP, Ts = 20 ms, d = 1: leaves the safe set at t = 2.397 s, stays finite.
VIOLATING = {"controller": "qp", "Ts": 0.02, "delay_samples": 1, "plant_steps_per_sample": 20}


def _scenario(**changes):
    return load_scenario("example2").replace(**changes)


def _both(fmus, sc, rule, chunk_rows=1000):
    """(fmpy result, native result) of the scenario under ``rule``."""
    g = timing(sc)
    values = {"controller_values": controller_values(sc), "plant_values": plant_values(sc)}
    ctl, plt = fmus["SafetyController"], fmus["ForceUnicycle"]
    out = []
    for run in (
        lambda: cosimulate(ctl, plt, g, stop=rule, chunk_rows=chunk_rows, **values),
        lambda: NativeMaster(ctl, plt, RECORDED).run(g, stop=rule, chunk_rows=chunk_rows, **values),
    ):
        try:
            out.append(run())
        except FMUCallError as exc:
            out.append(exc.result)
    return out


@pytest.mark.parametrize(
    ("changes", "stop_on", "reason", "rows"),
    [
        (VIOLATING, ("violation",), "violation", 2398),
        (DIVERGING, ("divergence",), "diverged", 1667),
        (DIVERGING, ("violation", "divergence"), "diverged", 1667),
    ],
)
def test_both_masters_stop_at_the_same_point_with_the_same_rows(
    fmus, changes, stop_on, reason, rows
):
    sc = _scenario(**changes)
    fmpy, native = _both(fmus, sc, stopping.stop_rule(sc, stop_on))
    assert fmpy.stopped == native.stopped == reason
    assert len(fmpy) == len(native) == rows
    assert not fmpy.complete and not native.complete
    assert fmpy.error is None and native.error is None
    for name in native.data.dtype.names:
        assert np.array_equal(fmpy[name], native[name], equal_nan=True), name
    # the row it stopped at meets the rule, no row before it does
    x, y = fmpy["plant.x"], fmpy["plant.y"]
    if reason == "violation":
        h = sc.params.h(x, y)
        assert h[-1] <= 0 and np.all(h[:-1] > 0)
    else:
        rho0 = math.hypot(*sc.initial_state[:2])
        speed = np.maximum(np.abs(fmpy["plant.v"]), np.abs(fmpy["plant.omega"]))
        far = x * x + y * y > (metrics.DIVERGE_FACTOR * rho0) ** 2
        bad = far | (speed > metrics.DIVERGE_SPEED)
        assert bad[-1] and not bad[:-1].any()


def test_a_stopped_run_is_the_prefix_of_the_whole_run(fmus):
    sc = _scenario(**VIOLATING).replace(stop_time=3.0)
    whole = run_scenario(sc)
    stopped = run_scenario(sc, stop_on="violation")
    n = len(stopped.cosim)
    assert whole.cosim.data[:n].tobytes() == stopped.cosim.data.tobytes()
    # the first violation is the same; the metrics are those of the simulated part
    s, w = stopped.summary, whole.summary
    assert s["violated"] and s["t_violation"] == w["t_violation"]
    assert s["stopped"] == "violation" and s["complete"] is False and s["error"] is None
    assert s["stop_time"] == pytest.approx(2.397) and s["config"]["stop_on"] == ["violation"]
    assert w["stopped"] is None and w["config"]["stop_on"] == []


def test_a_stopped_run_is_never_safe(fmus):
    for changes, stop_on in ((VIOLATING, "violation"), (DIVERGING, "divergence")):
        s = run_scenario_native(_scenario(**changes), stop_on=stop_on).summary
        assert s["stopped"] and not s["complete"]
        # unsafe for every reader: violated, or diverged by the metrics' own definition
        assert s["violated"] or metrics.diverged(s)
    s = run_scenario_native(_scenario(**VIOLATING), stop_on="violation").summary
    assert s["violated"] and not metrics.diverged(s)  # a violation is shown as one
    s = run_scenario_native(_scenario(**DIVERGING), stop_on="divergence").summary
    assert metrics.diverged(s) and not s["violated"]


def test_the_divergence_rule_is_the_metrics_definition():
    """The mid-run rule takes the thresholds of ``metrics.diverged``, defined there once."""
    state = (3.0, 4.0, 0.0, 0.0, 0.0)
    far, *fast = stopping.divergence_conditions(state)
    assert far.threshold == (metrics.DIVERGE_FACTOR * 5.0) ** 2
    assert {c.threshold for c in fast} == {metrics.DIVERGE_SPEED}
    assert {(c.terms[0][0], c.variables) for c in fast} == {
        (s, (n,)) for s in (1.0, -1.0) for n in ("v", "omega")
    }
    assert stopping.STOP_REASONS == {"violation": "violation", "divergence": "diverged"}


def test_violation_conditions_compute_h_as_the_metrics_do():
    sc = load_scenario("corridor")  # several obstacles
    (rule,) = [stopping.stop_rule(sc, ["violation"])]
    assert len(rule.conditions) == len(sc.params.obstacles) >= 2
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-3, 3, 1000), rng.uniform(-3, 3, 1000)
    columns = {"x": x, "y": y}
    each = [c.value(columns.__getitem__) for c in rule.conditions]
    for got, want in zip(each, sc.params.h_each(x, y), strict=True):
        assert got.tobytes() == np.asarray(want).tobytes()  # bit for bit


def test_conditions_hold_on_nan_and_name_the_first_reason():
    le = Condition("low", "plant", ((1.0, ("x",)),), "<=", 0.0)
    gt = Condition("high", "plant", ((1.0, ("x",)), (-2.0, ())), ">", 0.0)
    x = np.array([1.0, 3.0, -1.0, np.nan])
    columns = {"x": x}.__getitem__
    assert le.holds(columns, 4).tolist() == [False, False, True, True]
    assert gt.holds(columns, 4).tolist() == [False, True, False, True]
    rule = StopRule((le, gt))
    assert rule.first(lambda _p, n: columns(n), 4) == (1, "high")
    assert rule.first(lambda _p, n: columns(n)[2:], 2) == (0, "low")  # first condition wins
    with pytest.raises(ValueError, match="op must be one of"):
        Condition("r", "plant", ((1.0, ("x",)),), "<", 0.0)
    with pytest.raises(ValueError, match="participant"):
        Condition("r", "observer", ((1.0, ("x",)),), "<=", 0.0)


def test_a_rule_on_any_recorded_variable_stops_both_masters_alike(fmus):
    """The engine knows no model: here the controller's CLF V (a recorded Real) below 1."""
    sc = load_scenario("example1").replace(controller="qp", Ts=0.01, stop_time=6.0)
    rule = StopRule((Condition("settled", "controller", ((1.0, ("V",)),), "<=", 1.0),))
    fmpy, native = _both(fmus, sc, rule, chunk_rows=37)
    assert fmpy.stopped == native.stopped == "settled"
    assert len(fmpy) == len(native) and 1 < len(fmpy) < 601
    assert fmpy["controller.V"][-1] <= 1.0 < fmpy["controller.V"][-2]
    assert np.array_equal(fmpy["plant.x"], native["plant.x"])


def test_a_rule_on_an_unrecorded_variable_is_refused(fmus):
    sc = load_scenario("example1")
    rule = StopRule((Condition("r", "plant", ((1.0, ("nope",)),), "<=", 0.0),))
    with pytest.raises(ValueError, match="records no Real variable"):
        cosimulate(fmus["SafetyController"], fmus["ForceUnicycle"], timing(sc), stop=rule)


def test_stop_on_is_part_of_the_cache_key_and_of_the_row_only_when_set():
    plain = RunConfig.of("example1", Ts=0.01)
    # the key of a run without stop rules is the one it always had
    sc = asdict(plain.scenario_object())
    sc.pop("source")
    fields = asdict(plain)
    del fields["stop_on"]
    old = json.dumps([fields, sc, "", CACHE_VERSION], sort_keys=True)
    assert plain.key() == hashlib.sha256(old.encode()).hexdigest()
    stopping_run = RunConfig.of("example1", Ts=0.01, stop_on=("divergence", "violation"))
    assert stopping_run.stop_on == ("violation", "divergence")
    assert stopping_run.key() != plain.key()
    assert "stop_on" not in flat_config(plain)
    assert flat_config(stopping_run)["stop_on"] == "violation,divergence"
    with pytest.raises(ValueError, match="unknown stop rule"):
        RunConfig.of("example1", stop_on=("safety",))


def test_a_sweep_row_records_why_it_stopped(fmus):
    cfg = RunConfig.of(
        "example2",
        **{k: v for k, v in DIVERGING.items() if k != "plant_steps_per_sample"},
        engine="native",
        stop_on=("violation", "divergence"),
    )
    row = run_one(cfg)
    assert row["stopped"] == "diverged" and row["complete"] is False and row["error"] is None
    assert row["stop_on"] == "violation,divergence" and metrics.diverged(row)
    plain = run_one(RunConfig.of("example1", Ts=0.01, engine="native", stop_time=1.0))
    assert "stopped" not in plain and "stop_on" not in plain


def test_cosim_run_stop_on(tmp_path, fmus, capsys):
    out = tmp_path / "run"
    options = "--scenario example2 --controller qp --ts 0.02 --delay-samples 1"
    options += " --plant-steps-per-sample 20 --stop-on violation,divergence --no-figures"
    code = main(["run", *options.split(), "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "stopped: violation at t = 2.397" in captured.out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stopped"] == "violation" and summary["complete"] is False
    assert summary["config"]["stop_on"] == ["violation", "divergence"]
    code = main(["run", "--scenario", "example1", "--stop-on", "safety", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "unknown stop rule" in err and "Traceback" not in err
