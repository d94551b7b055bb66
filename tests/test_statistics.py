"""The statistical study: exact intervals, the region of initial states, the page from its
stored data, and the resume of an interrupted study."""

from __future__ import annotations

import json
import shutil
from functools import partial
from pathlib import Path

import pytest
from scipy.stats import binomtest

from cosim.cli import main
from cosim.experiments import plans
from cosim.experiments.ic_region import Region, RegionError, sample_initial_states
from cosim.experiments.pipeline import fmu_versions
from cosim.experiments.scenarios import load_scenario
from cosim.experiments.sweep import run_one, run_sweep
from cosim.reports import statistics

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "statistical-study.md"


@pytest.mark.parametrize("k, n", [(0, 200), (1, 200), (7, 50), (50, 50), (3, 10), (0, 1)])
def test_clopper_pearson_equals_scipy_binomtest(k, n):
    expected = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    low, high = statistics.clopper_pearson(k, n)
    assert low == pytest.approx(expected.low, abs=1e-12)
    assert high == pytest.approx(expected.high, abs=1e-12)


def test_fewest_runs_for_the_one_percent_claim():
    n = statistics.min_runs()
    assert statistics.clopper_pearson(0, n)[1] <= 0.01 < statistics.clopper_pearson(0, n - 1)[1]


def test_largest_safe_ts_stops_at_the_first_unsafe_period():
    cell = {"scenario": "e", "variant": "qp", "delay_samples": 0, "n": 1000}
    cells = [
        cell | {"Ts": ts, "unsafe": k} for ts, k in [(0.01, 0), (0.02, 1), (0.05, 30), (0.1, 0)]
    ]
    assert statistics.largest_safe_ts(cells) == {("e", "qp", 0): 0.02}


def test_region_samples_are_safe_reproducible_and_seeded_by_content_not_path(tmp_path):
    sc = load_scenario("example1")
    states = sample_initial_states(sc, 20, seed=1)
    assert len(set(states)) == 20 and all(sc.params.h(s[0], s[1]) > 0 for s in states)
    assert all(
        abs(a - b) <= w
        for s in states
        for a, b, w in zip(s, sc.initial_state, Region().half_widths, strict=True)
    )
    assert states == sample_initial_states(sc, 20, seed=1) != sample_initial_states(sc, 20, seed=2)
    copy = tmp_path / "another_name.toml"
    shutil.copy(ROOT / "cosim" / "scenarios" / "example1.toml", copy)
    assert sample_initial_states(load_scenario(copy), 20, seed=1) == states


def test_region_without_a_safe_state_is_a_clear_error():
    with pytest.raises(RegionError, match="too few safe states"):
        sample_initial_states(load_scenario("example1"), 3, region=Region(h_min=1e9, max_tries=10))


def test_committed_page_is_the_rendering_of_its_stored_data():
    data = json.loads(statistics.data_path(DOC).read_text(encoding="utf-8"))
    assert DOC.read_text(encoding="utf-8") == statistics.render(data), (
        "docs/statistical-study.md is stale: run `cosim study --random-ics --render-only`"
    )


@pytest.fixture
def small_study(monkeypatch):
    """A small grid: two sample periods, d = 0, one variant."""
    monkeypatch.setattr(plans, "STATS_TS", (2e-2, 1e-1))
    monkeypatch.setattr(plans, "STATS_DELAYS", (0,))
    monkeypatch.setattr(plans, "STATS_VARIANTS", ("qp",))


def test_interrupted_statistical_study_resumes_from_its_cache(small_study, fmus, tmp_path, capsys):
    from cosim.fmus import default_fmus

    paths = {k: str(v) for k, v in default_fmus().items()}
    configs = plans.stats_configs(n=3, seed=5)
    assert len(configs) == 2 * 2 * 3
    # "interrupted": only the first batches finished before the stop
    run_sweep(
        configs[:5],
        tmp_path / "out" / "cache",
        jobs=1,
        run=partial(run_one, fmus=paths),
        versions=fmu_versions(default_fmus()),
        batch_size=2,
        progress=False,
    )
    doc = tmp_path / "stats.md"
    args = ["study", "--random-ics", "3", "--seed", "5", "--out", str(tmp_path / "out")]
    args += ["--doc", str(doc), "--figures", str(tmp_path / "fig"), "--quiet"]
    assert main([*args, "--jobs", "1"]) == 0
    assert "12 runs (5 cached), 0 failed" in capsys.readouterr().out
    data = json.loads(statistics.data_path(doc).read_text())
    assert sum(c["n"] for c in data["cells"]) == 12 and data["info"]["engine"] == "native"
    assert len((tmp_path / "out" / "statistics-rows.jsonl").read_text().splitlines()) == 12
    assert (tmp_path / "fig" / "violation_probability_example2.png").is_file()
    page = doc.read_text()
    doc.unlink()
    assert main([*args, "--render-only"]) == 0 and doc.read_text() == page


def test_page_shows_the_certified_periods_and_the_runs_behind_them():
    """With the sequential test's data the headline has numbers, not only '—'."""
    data = json.loads(statistics.data_path(DOC).read_text(encoding="utf-8"))
    data["certified"] = [
        {
            "scenario": "example1",
            "variant": "qp",
            "delay_samples": 1,
            "largest_certified_Ts": 0.01,
            "runs_at_answer": 368,
            "runs": 1204,
        }
    ]
    data["certify_test"] = {
        "target": 0.01,
        "confidence": 0.95,
        "batch": 50,
        "max_runs": 3000,
        "looks": [368, 736, 1472],
    }
    text = statistics.render(data)
    assert "### Certified by the sequential test" in text
    assert "| example1 | qp | 1 | 10 ms | 368 | 1204 |" in text
    assert "after 368, 736, 1472 runs" in text
