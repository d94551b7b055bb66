"""``cosim sweep --coupling``: the coupling order of a sweep's runs (in the cache key).

A Jacobi sweep row holds the metrics of ``cosim run --coupling jacobi`` with the same grid
(h = Ts / N, ``RunConfig.plant_steps_per_sample``), on both engines.
"""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from cosim.cli import main
from cosim.experiments.metrics import SUMMARY_KEYS
from cosim.experiments.sweep import RunConfig, SweepGrid, run_one

ARGS = ["--scenario", "example2", "--controller", "qp", "--stop-time", "3"]
TS = 0.01


@pytest.fixture(scope="module")
def jacobi_run(fmus, tmp_path_factory) -> dict:
    """summary.json of ``cosim run --coupling jacobi`` on the sweep's grid."""
    out = tmp_path_factory.mktemp("run")
    steps = RunConfig("example2").plant_steps_per_sample(TS)
    run = ["run", *ARGS, "--ts", str(TS), "--plant-steps-per-sample", str(steps)]
    assert main([*run, "--coupling", "jacobi", "--no-figures", "--out", str(out)]) == 0
    return json.loads((out / "summary.json").read_text())


def test_jacobi_sweep_row_equals_cosim_run(jacobi_run, tmp_path):
    sweep = ["sweep", *ARGS, "--ts", str(TS), "--coupling", "jacobi", "--jobs", "1"]
    assert main([*sweep, "--quiet", "--out", str(tmp_path)]) == 0
    (row,) = json.loads((tmp_path / "sweep.json").read_text())
    assert row["coupling"] == jacobi_run["config"]["coupling"] == "jacobi"
    assert {k: row[k] for k in SUMMARY_KEYS} == {k: jacobi_run[k] for k in SUMMARY_KEYS}


def test_native_engine_takes_the_coupling(jacobi_run, fmus):
    config = RunConfig.of(
        "example2", controller="qp", Ts=TS, stop_time=3.0, engine="native", coupling="jacobi"
    )
    row = run_one(config)
    assert {k: row[k] for k in SUMMARY_KEYS} == {k: jacobi_run[k] for k in SUMMARY_KEYS}
    gauss_seidel = run_one(replace(config, coupling="gauss-seidel"))
    assert gauss_seidel["min_h"] != row["min_h"]  # the order reached the master


def test_coupling_is_in_the_cache_key_and_checked():
    grid = SweepGrid(
        scenarios=["example1"], settings={"controller": ["qp"], "Ts": [TS]}, coupling="jacobi"
    )
    (jacobi,) = grid.configs()
    assert jacobi.coupling == "jacobi"
    assert jacobi.key() != RunConfig.of("example1", controller="qp", Ts=TS).key()
    with pytest.raises(ValueError, match="coupling must be one of gauss-seidel, jacobi"):
        RunConfig.of("example1", controller="qp", Ts=TS, coupling="both")
