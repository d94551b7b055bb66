"""cosim certify: the grid points decided sequentially, the groups' largest certified Ts,
points above a refuted one skipped, resumable from the cache, and the page rendered from
its data alone."""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor

import pytest

from cosim.cli import main
from cosim.experiments.certify import SKIPPED, Point, _active, certify, largest_certified
from cosim.experiments.pipeline import Execution
from cosim.experiments.sequential import CERTIFIED, REFUTED, RUNNING, SequentialTest
from cosim.experiments.sweep import flat_config
from cosim.reports.certify_page import render

CALLS: list[str] = []


def fake_run(cfg):
    """A stand-in for run_one: safe below Ts = 50 ms; above it every third state violates;
    at Ts = 20 ms with d = 1 one state in 100 violates (an undecidable point)."""
    row = flat_config(cfg)
    CALLS.append(cfg.scenario)
    i, ts = row["ic_index"], row["Ts"]
    violated = (ts >= 0.05 and i % 3 == 0) or (
        ts == 0.02 and row["delay_samples"] == 1 and i % 100 == 7
    )
    return row | {"violated": violated, "complete": True, "stopped": None}


def _how(tmp_path):
    return Execution(
        run=fake_run, executor=ThreadPoolExecutor(2), progress=False, cache=tmp_path / "cache"
    )


def test_groups_get_the_largest_certified_ts_and_skip_what_cannot_matter(tmp_path):
    test = SequentialTest(0.01, 0.95, batch=50, max_runs=400)
    data = certify(
        ["example1"],
        tmp_path,
        variants=["qp"],
        delays=[0, 1],
        ts_grid=[0.01, 0.02, 0.05, 0.1],
        test=test,
        how=_how(tmp_path),
    )
    points = {(p["delay_samples"], p["Ts"]): p for p in data["points"]}
    assert points[0, 0.01]["status"] == points[0, 0.02]["status"] == CERTIFIED
    assert points[0, 0.01]["n"] == test.first_look and points[0, 0.01]["violations"] == 0
    assert points[0, 0.05]["status"] == REFUTED and points[0, 0.05]["n"] == 50
    assert points[0, 0.1]["status"] in (REFUTED, SKIPPED)
    # d = 1: 20 ms has violations at 1 %: neither certified nor refuted within 400 runs
    assert points[1, 0.02]["status"] == "undecided" and points[1, 0.02]["n"] == 400
    groups = {g["delay_samples"]: g for g in data["groups"]}
    assert groups[0]["largest_certified_Ts"] == 0.02 and groups[1]["largest_certified_Ts"] == 0.01
    assert groups[0]["runs"] == sum(p["n"] for (d, _), p in points.items() if d == 0)
    stored = json.loads((tmp_path / "certify.json").read_text())
    assert stored["groups"] == data["groups"]


def test_an_interrupted_certification_resumes_from_its_cache(tmp_path):
    test = SequentialTest(0.01, 0.95, batch=50, max_runs=400)
    kwargs = {"variants": ["qp"], "delays": [0], "ts_grid": [0.01, 0.1], "test": test}
    first = certify(["example1"], tmp_path, how=_how(tmp_path), **kwargs)
    CALLS.clear()
    again = certify(["example1"], tmp_path, how=_how(tmp_path), **kwargs)
    assert CALLS == [] and again["points"] == first["points"]


def test_points_above_a_refuted_one_are_skipped():
    points = [Point("s", "qp", 0, ts) for ts in (0.01, 0.02, 0.05)]
    points[0].status = REFUTED
    assert _active(points, 2) == []
    assert [p.status for p in points] == [REFUTED, SKIPPED, SKIPPED]
    fresh = [Point("s", "qp", 0, ts) for ts in (0.01, 0.02, 0.05)]
    assert [p.Ts for p in _active(fresh, 2)] == [0.01, 0.02]
    fresh[0].status = CERTIFIED
    assert [p.Ts for p in _active(fresh, 2)] == [0.02, 0.05]
    assert largest_certified(fresh) == 0.01 and fresh[1].status == RUNNING


def test_cli_certifies_and_renders_from_the_data_alone(fmus, tmp_path, capsys):
    """Real runs: Example 2 at 100 ms with d = 2 is refuted after one batch."""
    out = tmp_path / "out"
    argv = ["certify", "--scenario", "example2", "--variants", "qp", "--delay-samples", "2"]
    argv += [
        "--ts-grid",
        "0.1",
        "--batch",
        "20",
        "--max-runs",
        "400",
        "--stop-time",
        "3",
        "--quiet",
    ]
    argv += ["--out", str(out), "--jobs", "2"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "example2 qp d = 2: largest certified Ts none (20 runs)" in text
    page = (out / "certify.md").read_text()
    assert "| example2 | qp | 2 | 100 ms | 20 |" in page and "refuted" in page
    assert (out / "figures" / "certify_example2.png").is_file()
    (out / "certify.md").unlink()
    assert main(["certify", "--render-only", "--out", str(out)]) == 0
    assert (out / "certify.md").read_text() == page


@pytest.mark.parametrize(
    "option, message",
    [
        (["--target", "1.5"], "target must be in (0, 1)"),
        (["--variants", "qp+bogus"], "unknown variant 'qp+bogus'"),
        (["--max-runs", "10"], "max_runs must be an integer >= 368"),
    ],
)
def test_bad_options_exit_2_naming_them(tmp_path, capsys, option, message):
    assert main(["certify", *option, "--out", str(tmp_path), "--quiet"]) == 2
    assert message in capsys.readouterr().err


def test_page_states_the_test_and_every_point():
    data = {
        "test": {
            "target": 0.01,
            "confidence": 0.95,
            "batch": 50,
            "max_runs": 3000,
            "looks": [368, 736],
        },
        "info": {"seed": 0, "engine": "native", "runs": 418, "rounds": 8, "wall_time_s": 3.0},
        "groups": [
            {
                "scenario": "example1",
                "variant": "qp",
                "delay_samples": 0,
                "largest_certified_Ts": 0.01,
                "runs": 418,
            }
        ],
        "points": [
            {
                "scenario": "example1",
                "variant": "qp",
                "delay_samples": 0,
                "Ts": 0.01,
                "n": 368,
                "violations": 0,
                "upper": 0.00998,
                "lower": None,
                "status": "certified",
                "failed": [],
            },
        ],
    }
    text = render(data)
    assert "| example1 | qp | 0 | 10 ms | 418 |" in text
    assert "| example1 | qp | 0 | 10 ms | 368 | 0 | 0.0100 | — | certified |" in text
    assert "n = 368, 736 runs" in text
