"""cosim sweep: grid, parallel execution on any Executor (incl. dask), cache, resume."""

from __future__ import annotations

import json
import threading
from concurrent.futures import ThreadPoolExecutor

import pytest

from cosim.cli import main
from cosim.experiments.pipeline import prepare_runner
from cosim.experiments.scenarios import load_scenario
from cosim.experiments.sweep import (
    RunConfig,
    SweepGrid,
    flat_config,
    random_initial_states,
    run_sweep,
)
from cosim.reports.study import write_figures, write_sweep


def test_grid_is_the_cartesian_product_with_random_ics():
    grid = SweepGrid(
        scenarios=["example1"],
        settings={"controller": ["qp", "pmn"], "Ts": [1e-3, 1e-2], "delay_samples": [0, 1]},
        random_ics=2,
        seed=3,
    )
    configs = grid.configs()
    assert len(configs) == 2 * 2 * 2 * 3
    ics = {c.initial_state for c in configs if c.ic_index is not None}
    assert len(ics) == 2
    params = load_scenario("example1").params
    assert all(params.h(s[0], s[1]) > 0.1 for s in ics)
    assert random_initial_states("example1", 2, 3) == random_initial_states("example1", 2, 3)
    assert random_initial_states("example1", 2, 3) != random_initial_states("example1", 2, 4)


def test_plant_grid_is_finer_than_Ts():
    for ts, n in [(5e-4, 4), (1e-3, 4), (2e-3, 4), (1e-2, 10), (0.1, 100)]:
        assert RunConfig("example1").plant_steps_per_sample(ts) == n


def test_bad_configuration_is_refused_before_running(tmp_path, capsys):
    code = main(
        ["sweep", "--scenario", "example1", "--ts", "-1", "--out", str(tmp_path), "--quiet"]
    )
    assert code == 2 and "Ts" in capsys.readouterr().err


class Counting:
    """A fake run function that counts its calls and fails where told."""

    def __init__(self, fail=()):
        self.calls = 0
        self.fail = set(fail)
        self.lock = threading.Lock()

    def __call__(self, cfg: RunConfig) -> dict:
        with self.lock:
            self.calls += 1
        values = cfg.setting_values
        if values["Ts"] in self.fail:
            raise RuntimeError(f"boom at Ts = {values['Ts']}")
        return {
            "scenario": cfg.scenario,
            "controller": values["controller"],
            "Ts": values["Ts"],
            "delay_samples": values["delay_samples"],
            "min_h": values["Ts"],
            "violated": False,
            "converged": True,
            "t_rho_001": 1.0,
        }


def test_cache_and_resume(tmp_path):
    configs = SweepGrid(
        scenarios=["example1"], settings={"controller": ["qp"], "Ts": [1e-3, 2e-3, 5e-3, 1e-2]}
    ).configs()
    run = Counting(fail=[5e-3])
    with ThreadPoolExecutor(2) as ex:
        first = run_sweep(configs, tmp_path, executor=ex, run=run, progress=False)
    assert run.calls == 4 and len(first.rows) == 3 and len(first.failed) == 1
    assert "boom" in first.failed[0]["error"]
    assert len(list(tmp_path.glob("*.json"))) == 3  # failures are not cached
    assert not list(tmp_path.glob("*.tmp*")) and not list(tmp_path.glob(".*"))
    run = Counting()
    with ThreadPoolExecutor(2) as ex:
        second = run_sweep(configs, tmp_path, executor=ex, run=run, progress=False)
    assert run.calls == 1  # only the failed run is computed again
    assert second.cached == 3 and [r["Ts"] for r in second.rows] == [1e-3, 2e-3, 5e-3, 1e-2]
    # another configuration or FMU version is another key
    assert configs[0].key("a") != configs[0].key("b")
    assert (
        configs[0].key()
        != RunConfig.of("example1", controller="qp", Ts=1e-3, delay_samples=1).key()
    )


@pytest.fixture(scope="module")
def runner(fmus):
    return prepare_runner("build/fmus")


def test_real_sweep_in_processes_writes_rows_and_figures(runner, tmp_path):
    run, versions = runner
    configs = SweepGrid(
        scenarios=["example2"],
        settings={"controller": ["qp"], "Ts": [1e-2, 2e-2], "delay_samples": [0, 1]},
        stop_time=3.0,
    ).configs()
    result = run_sweep(
        configs, tmp_path / "cache", jobs=2, run=run, versions=versions, progress=False
    )
    assert not result.failed and len(result.rows) == 4
    for row in result.rows:
        assert (
            row["complete"] and row["plant_step"] <= 1e-3 and row["min_h"] <= row["min_h_samples"]
        )
        assert {"min_h", "violated", "converged", "undesirable_equilibrium"} <= set(row)
    paths = write_sweep(tmp_path, result.rows)
    assert len(json.loads(paths["json"].read_text())) == 4
    assert paths["csv"].read_text().count("\n") == 5
    figures = write_figures(tmp_path, result.rows)
    assert {p.name for p in figures} >= {
        "safety_map_example2.png",
        "convergence_map_example2.png",
        "min_h_vs_Ts_example2.png",
    }


def test_dask_local_cluster_executor_gives_the_same_rows(runner, tmp_path):
    distributed = pytest.importorskip("distributed")
    run, versions = runner
    configs = SweepGrid(
        scenarios=["example1"],
        settings={"controller": ["qp", "nominal"], "Ts": [2e-2]},
        stop_time=2.0,
    ).configs()
    local = run_sweep(
        configs, tmp_path / "local", jobs=1, run=run, versions=versions, progress=False
    )
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        remote = run_sweep(
            configs,
            tmp_path / "dask",
            executor=client.get_executor(),
            run=run,
            versions=versions,
            progress=False,
        )
    assert not remote.failed
    drop = ("wall_time_s",)
    assert [{k: v for k, v in r.items() if k not in drop} for r in remote.rows] == [
        {k: v for k, v in r.items() if k not in drop} for r in local.rows
    ]


def test_a_reference_is_cached_by_content_whatever_asked_for_it(tmp_path):
    """The same continuous-time reference asked for by two engines runs once; each
    configuration gets its row with its own configuration columns."""
    configs = [
        RunConfig.of("example1", controller="qp", Ts=0.0, stop_time=0.5, engine=e)
        for e in ("fmpy", "native")
    ]
    assert configs[0] != configs[1] and configs[0].key("a") == configs[1].key("b")
    calls = []

    def run(cfg):
        calls.append(cfg)
        return flat_config(cfg) | {"min_h": 0.5}

    with ThreadPoolExecutor(2) as ex:
        first = run_sweep(configs, tmp_path, executor=ex, run=run, progress=False)
        again = run_sweep(configs, tmp_path, executor=ex, run=run, progress=False)
    assert len(calls) == 1 and first.failed == []
    assert [r["engine"] for r in first.rows] == [r["engine"] for r in again.rows]
    assert [r["engine"] for r in first.rows] == ["fmpy", "native"] and again.cached == 2
    assert first.rows[0]["min_h"] == first.rows[1]["min_h"] == 0.5
    sampled = RunConfig.of("example1", controller="qp", Ts=0.01, stop_time=0.5)
    assert sampled.key("a") != sampled.key("b")  # a co-simulation depends on the FMUs
