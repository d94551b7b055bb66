"""``cosim benchmark-goal``: the drawn scenarios, the run, the page and its re-rendering."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.cli import main
from cosim.experiments.goal_benchmark import (
    ANGLE_DEG,
    BOUNDARY_POINTS,
    CLEARANCE,
    FAR_OBSTACLE,
    FRACTION,
    GAP,
    OFFSET,
    SEMI_AXES,
    START_DISTANCE,
    benchmark_configs,
    data_path,
    draw_scenarios,
    goal_scenario,
    row_variant,
    row_weight,
    write_scenarios,
)
from cosim.experiments.scenarios import load_scenario
from cosim.experiments.sweep import flat_config

ROOT = Path(__file__).resolve().parents[1]
FMU_DIR = ROOT / "build" / "fmus"


def _segment_min_h(ellipse, start, samples: int = 2001) -> float:
    s = np.linspace(0.0, 1.0, samples)
    return float(np.min(ellipse.h(start[0] * (1 - s), start[1] * (1 - s))))


def _check_draw(draw) -> None:
    x0, y0, theta0 = draw.start
    assert START_DISTANCE[0] <= math.hypot(x0, y0) <= START_DISTANCE[1]
    assert -math.pi < theta0 <= math.pi
    assert len(draw.ellipses) == max(1, draw.obstacles)
    for e in draw.ellipses:
        if draw.obstacles == 0:
            assert math.hypot(*e.center) == pytest.approx(math.hypot(*FAR_OBSTACLE["center"]))
            continue
        assert all(SEMI_AXES[0] <= a <= SEMI_AXES[1] for a in e.semi_axes)
        assert ANGLE_DEG[0] <= e.angle_deg <= ANGLE_DEG[1]
        # the centre: on the segment at a fraction in FRACTION, off it by <= OFFSET * b_min
        length = math.hypot(x0, y0)
        along = 1.0 - (e.center[0] * x0 + e.center[1] * y0) / length**2
        across = abs(e.center[0] * y0 - e.center[1] * x0) / length
        assert FRACTION[0] - 1e-9 <= along <= FRACTION[1] + 1e-9
        assert across <= OFFSET * min(e.semi_axes) + 1e-9
        assert _segment_min_h(e, draw.start) < 0.0  # it blocks the straight way
        assert e.radius(x0, y0) >= CLEARANCE and e.radius(0.0, 0.0) >= CLEARANCE
    for i, e in enumerate(draw.ellipses):
        for f in draw.ellipses[i + 1 :]:
            for one, other in ((e, f), (f, e)):
                pts = one.boundary(BOUNDARY_POINTS)
                assert np.all(other.radius(pts[:, 0], pts[:, 1]) >= GAP)
                # and the two do not overlap between the checked points either
                dense = one.boundary(10 * BOUNDARY_POINTS)
                assert np.all(other.h(dense[:, 0], dense[:, 1]) > 0.0)


@given(seed=st.integers(0, 2**31 - 1), obstacles=st.sampled_from((0, 1, 2)))
@settings(max_examples=25, deadline=None)
def test_drawn_scenarios_follow_the_rules(seed, obstacles):
    draws = draw_scenarios(3, obstacles, seed)
    assert [d.index for d in draws] == [0, 1, 2]
    for d in draws:
        _check_draw(d)


@given(seed=st.integers(0, 2**31 - 1))
@settings(max_examples=3, deadline=None)
def test_three_obstacles_follow_the_rules(seed):
    (draw,) = draw_scenarios(1, 3, seed)
    _check_draw(draw)


def test_drawing_is_seeded_and_a_prefix_of_larger_draws():
    a, b = draw_scenarios(4, 2, seed=7), draw_scenarios(4, 2, seed=7)
    assert a == b
    assert draw_scenarios(2, 2, seed=7) == a[:2]
    assert draw_scenarios(4, 2, seed=8) != a
    assert draw_scenarios(2, 1, seed=7) != draw_scenarios(2, 2, seed=7)[:2]
    with pytest.raises(ValueError, match="obstacles must be one of"):
        draw_scenarios(1, 4)
    with pytest.raises(ValueError, match="n and max_tries must be >= 1"):
        draw_scenarios(0, 1)


def test_scenario_files_load_back_as_the_drawn_scenario(tmp_path):
    draws = draw_scenarios(2, 2, seed=3) + draw_scenarios(1, 0, seed=3)
    paths = write_scenarios(tmp_path, draws, stop_time=7.0)
    assert [p.name for p in paths] == ["goal_2obs_0.toml", "goal_2obs_1.toml", "goal_0obs_0.toml"]
    for draw, path in zip(draws, paths, strict=True):
        sc, expected = load_scenario(path), goal_scenario(draw, 7.0)
        assert sc.replace(source=None) == expected
        assert sc.params.n_obstacles == len(draw.ellipses)
        assert (sc.params.H_v, sc.params.H_omega) == (1.0, 1.0)
        assert sc.initial_state == (*draw.start, 0.0, 0.0)


def test_grid_of_runs(tmp_path):
    paths = write_scenarios(tmp_path, draw_scenarios(1, 1, seed=0))
    configs = benchmark_configs(paths, Ts=(0.01, 0.02), delays=(0, 1))
    rows = [flat_config(c) for c in configs]
    variants = {(r["Ts"], r["delay_samples"], row_variant(r)) for r in rows}
    assert (0.0, 0, "qp") in variants and (0.0, 0, "qp+detour") in variants
    assert not any(ts == 0.0 and "margin" in v for ts, _, v in variants)
    assert (0.01, 1, "qp+margin+predict+detour") in variants
    assert not any(d == 0 and "predict" in v for _, d, v in variants)
    # continuous: the 4 base variants; per Ts: d = 0 the 4 base, d = 1 also the 4 sampled
    assert len(configs) == 4 + 2 * (4 + 8)
    assert (0.0, 0, "qp+detour+fade") in variants and (
        0.02,
        1,
        "qp+margin+predict+fade",
    ) in variants
    explicit = benchmark_configs(paths, Ts=(0.01,), delays=(1,), variants=["qp+margin"])
    assert {row_variant(flat_config(c)) for c in explicit} == {"qp", "qp+margin"}
    with pytest.raises(ValueError, match="unknown variant 'pmn'"):
        benchmark_configs(paths, variants=["pmn"])


@pytest.fixture(scope="module")
def benchmark_dir(tmp_path_factory, request):
    request.getfixturevalue("fmus")
    out = tmp_path_factory.mktemp("goal")
    argv = ["benchmark-goal", "--n", "2", "--obstacles", "1", "--stop-time", "6"]
    argv += ["--ts", "0.01", "--weights", "0.5"]
    argv += ["--engine", "native", "--jobs", "2", "--quiet", "--fmu-dir", str(FMU_DIR)]
    started = time.perf_counter()
    code = main([*argv, "--out", str(out)])
    return out, code, time.perf_counter() - started


def test_benchmark_writes_data_page_figures_and_scenarios(benchmark_dir):
    out, code, wall = benchmark_dir
    assert code == 0
    data = json.loads(data_path(out).read_text(encoding="utf-8"))
    assert {p.name for p in (out / "scenarios").iterdir()} == {
        "goal_1obs_0.toml",
        "goal_1obs_1.toml",
        "H_0.5",
    }
    assert {p.name for p in (out / "scenarios" / "H_0.5").iterdir()} == {
        "goal_1obs_0.toml",
        "goal_1obs_1.toml",
    }
    weighted = load_scenario(out / "scenarios" / "H_0.5" / "goal_1obs_0.toml")
    assert (weighted.params.H_v, weighted.params.H_omega) == (0.5, 0.5)
    assert (out / "figures" / "goal_parked.png").is_file()
    assert (out / "figures" / "goal_paths.png").is_file() == (data["example"] is not None)
    assert data["info"]["seed"] == 0 and data["info"]["n"] == 2
    assert data["info"]["versions"]["safecosim"] is not None
    assert "benchmark-goal --n 2 --obstacles 1" in data["info"]["command"]
    assert len(data["scenarios"]) == 2
    # 2 scenarios x (4 continuous + 8 sampled variants at Ts = 10 ms, d = 1, and the 4
    # variants of the weight table with H = 0.5)
    assert len(data["rows"]) + len(data["failed"]) == 2 * (4 + 8 + 4)
    assert data["info"]["weights"] == [0.5]
    assert {row_weight(r) for r in data["rows"]} == {0.5, 1.0}
    for key in ("park_window", "park_rho", "park_theta", "park_v", "park_omega"):
        assert all(r[key] == data["thresholds"][key] for r in data["rows"])
    for row in data["rows"]:
        assert {"parked", "reached", "t_park", "final_theta", "stuck"} <= set(row)
        assert row["reached"] == row["converged"]
    page = (out / "goal-reaching.md").read_text(encoding="utf-8")
    assert "| obstacles | timing | variant |" in page
    assert "goal_1obs_0" in page and "continuous" in page
    assert "## What the weight H costs" in page and "| Ts = 10 ms, d = 1 | 0.5 |" in page
    assert "| 1 | continuous | qp+detour+fade |" in page


def test_page_is_rendered_from_the_data_alone(benchmark_dir, capsys):
    from cosim.reports.goal_page import render

    out, _, _ = benchmark_dir
    page = out / "goal-reaching.md"
    before = page.read_text(encoding="utf-8")
    data = json.loads(data_path(out).read_text(encoding="utf-8"))
    assert render(data) == before
    page.unlink()
    (out / "figures" / "goal_parked.png").unlink()
    assert main(["benchmark-goal", "--render-only", "--out", str(out)]) == 0
    assert page.read_text(encoding="utf-8") == before
    assert (out / "figures" / "goal_parked.png").is_file()
    capsys.readouterr()


@pytest.mark.parametrize(
    "options, message",
    [
        (["--obstacles", "4"], "--obstacles must be integers in 0..3, got 4"),
        (["--n", "0"], "--n must be an integer >= 1, got 0"),
        (["--ts", "0"], "--ts: parameter Ts (sample period Ts in s) must be > 0, got 0.0"),
        (["--delay-samples", "-1"], "--delay-samples: parameter delay_samples"),
        (["--stop-time", "-2"], "--stop-time must be > 0 s"),
        (["--variants", "qp+bogus"], "--variants: unknown variant 'qp+bogus'"),
        (["--weights", "0"], "--weights must be > 0, got 0.0"),
    ],
)
def test_bad_arguments_exit_2_naming_the_option(tmp_path, capsys, options, message):
    code = main(["benchmark-goal", *options, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err
    assert not (tmp_path / "out").exists()


def test_render_only_without_data_exits_2(tmp_path, capsys):
    assert main(["benchmark-goal", "--render-only", "--out", str(tmp_path)]) == 2
    assert "goal_benchmark.json" in capsys.readouterr().err
