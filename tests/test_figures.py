"""Honest figures: every swept dimension shown, diverged runs apart, file names from the
scenario's name, held inputs as steps; on synthetic rows and traces (no simulation)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.colors import to_rgba

from cosim.experiments.sweep import SweepGrid, flat_config
from cosim.reports.plots import COLORS, FIGURES, Trace, save_figures, u_figure
from cosim.reports.study import (
    DIVERGED_MARK,
    map_figure,
    min_h_figure,
    slug,
    write_figures,
)
from cosim.reports.study_rows import series
from fmu_controller.settings import variant_axes


def row(ts, d, min_h=0.5, **kw):
    """A sweep row of example2's QP with the given outcome."""
    out = {
        "scenario": "example2",
        "controller": "qp",
        "Ts": ts,
        "delay_samples": d,
        "latency_steps": 0,
        "eps": None,
        "margin_mode": 0,
        "predict_delay": False,
        "ic_index": None,
        "min_h": min_h,
        "violated": min_h <= 0,
        "converged": True,
        "t_rho_001": 5.0,
        "stuck": False,
        "final_rho": 1e-4,
        "initial_rho": 6.8,
        "final_v": 0.0,
        "final_omega": 0.0,
        "complete": True,
        "error": None,
    }
    return out | kw


def test_grid_runs_the_reference_once_and_no_predictor_without_delay():
    configs = SweepGrid(
        scenarios=["example2"],
        settings=variant_axes("qp", "qp+margin", "qp+predict")
        | {"Ts": [0.0, 0.01], "delay_samples": [0, 1, 2]},
    ).configs()
    rows = [flat_config(c) for c in configs]
    refs = [r for r in rows if r["Ts"] == 0.0]
    assert len(refs) == 1 and refs[0]["delay_samples"] == 0 and not refs[0]["predict_delay"]
    sampled = [r for r in rows if r["Ts"] > 0]
    assert not [r for r in sampled if r["predict_delay"] and r["delay_samples"] == 0]
    assert len(sampled) == 2 * (3 + 2)  # margin modes x (d = 0, 1, 2 plain; d = 1, 2 predicted)


def test_diverged_runs_are_grey_never_a_value():
    rows = [row(0.01, 0), row(0.02, 0, min_h=9.0, final_v=3e7), row(0.05, 0, min_h=float("nan"))]
    fig = map_figure(rows, "example2", "safety")
    ax = fig.axes[0]
    image = ax.images[0].get_array()
    assert np.ma.is_masked(image[0, 1]) and np.ma.is_masked(image[0, 2])
    assert [t.get_text() for t in ax.texts].count(DIVERGED_MARK) == 2
    fig = min_h_figure(rows, "example2")
    points = [ln for ln in fig.axes[0].lines if ln.get_label() == "d = 0"]
    assert list(points[0].get_xdata()) == [10.0] and points[0].get_linestyle() == "None"


def test_predictor_panels_have_no_delay_zero():
    rows = [row(0.01, d, predict_delay=True) for d in (0, 1)] + [row(0.01, 0)]
    assert [r["delay_samples"] for r in series(rows, "example2", "qp+predict")] == [1]


def test_figure_names_from_the_scenario_name_and_every_group(tmp_path):
    scenario = tmp_path / "my scenarios" / "ellipse.toml"
    rows = [row(ts, d) | {"scenario": str(scenario)} for ts in (0.01, 0.02) for d in (0, 1)]
    rows += [row(0.01, 0, latency_steps=2) | {"scenario": str(scenario)}]
    rows += [
        row(0.01, 0, ic_index=i, violated=i == 0) | {"scenario": str(scenario)} for i in (0, 1)
    ]
    paths = write_figures(tmp_path / "out", rows)
    assert all(p.parent == tmp_path / "out" for p in paths)
    names = {p.name for p in paths}
    assert {"safety_map_ellipse.png", "min_h_vs_Ts_ellipse_lat2.png"} <= names
    assert "fraction_safe_ellipse.png" in names
    assert slug("my/ellipse v2") == "my_ellipse_v2"


@pytest.fixture
def traces():
    t = np.linspace(0.0, 3.0, 301)
    states = np.zeros((t.size, 5))
    states[:, 0] = 3.0 - t
    u = np.column_stack([np.sign(np.sin(40 * t)), np.cos(t)])
    qp = {"active_set": np.where(t > 1, 3, 1), "delta1": 0 * t, "delta2": np.sin(t)}
    return [
        Trace("continuous", t, states, u, 1.0 + t),
        Trace("Ts = 20 ms", t, states, u, 1.0 + t, sampled=True, diagnostics=qp),
    ]


def test_run_figures_steps_for_held_inputs_and_fixed_colours(traces, tmp_path):
    from fmu_controller.params import EXAMPLE1

    paths = save_figures(traces, EXAMPLE1, tmp_path, prefix="x_")
    assert set(paths) == set(FIGURES) >= {"states", "qp"}
    fig = u_figure(traces)
    lines = fig.axes[0].lines
    assert [ln.get_drawstyle() for ln in lines] == ["default", "steps-post"]
    assert [to_rgba(ln.get_color()) for ln in lines] == [to_rgba(c) for c in COLORS[:2]]
    assert to_rgba("red") not in {to_rgba(c) for c in COLORS}
