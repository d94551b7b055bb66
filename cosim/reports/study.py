"""Sweep outputs (``sweep.csv``, ``sweep.json``, figures) and the sample-rate study.

Figures, per scenario (file names from its ``name``, slugged) and per (latency, eps)
combination of the sweep: the safety map (min h on the fine plant grid over Ts x delay,
one panel per variant, violations marked), the convergence map (time to rho < 0.01; runs
that do not park marked, stuck ones separately), min h versus Ts (markers per delay at
the measured grid points, the continuous-time reference dotted) and, for runs from random
initial states, the fraction that stays safe. Diverged runs
(``cosim.experiments.metrics.diverged``) have their own grey colour and marker and are
never shown as a value; red is kept for h = 0 and violations; one colour per delay.

``write_study`` writes the study's figures, the data its page is rendered from (the
rows, the invocation's ``info`` and the figure paths: ``docs/sample-rate-study.json``
next to ``docs/sample-rate-study.md``) and the page; ``write_study_page`` re-renders the
page from that stored data alone (``cosim.reports.study_text.render_data``).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import textwrap
from collections.abc import Sequence
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from cosim.engine.results import atomic_writer, write_json
from cosim.experiments.metrics import diverged
from cosim.reports.study_rows import (
    Row,
    grid,
    groups,
    num,
    series,
    variant,
    variants,
)
from cosim.reports.study_text import render_data, render_sweep, scenario_order

DPI = 100


def write_sweep(out_dir: str | os.PathLike, rows: Sequence[dict[str, Any]]) -> dict[str, Path]:
    """``sweep.csv`` and ``sweep.json`` (one row per run, every parameter and metric),
    each written atomically."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys, extrasaction="ignore")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: "" if r.get(k) is None else r.get(k) for k in keys})
    with atomic_writer(out / "sweep.csv") as f:
        f.write(buf.getvalue())
    write_json(out / "sweep.json", list(rows))
    return {"csv": out / "sweep.csv", "json": out / "sweep.json"}


#: One colour per delay d in every figure (no red: red is h = 0 and violations).
DELAY_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:cyan")
#: Diverged runs (``cosim.experiments.metrics.diverged``): their own colour and marker.
DIVERGED_COLOR = "0.35"
DIVERGED_MARK = "D"
MISSING_COLOR = "white"


def delay_color(d: int) -> str:
    """The colour of delay d in every study figure."""
    return DELAY_COLORS[d % len(DELAY_COLORS)]


def slug(name: str) -> str:
    """A file-name-safe form of a scenario name: letters, digits, ``-`` and ``_``."""
    return re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_") or "scenario"


@cache
def scenario_info(key: str) -> dict[str, str]:
    """``{"name", "description"}`` of the scenario a row's ``scenario`` key (a shipped name
    or a path) resolves to; the file stem and no description if it can no longer be read."""
    from cosim.experiments.scenarios import load_scenario

    try:
        sc = load_scenario(key)
    except (OSError, ValueError):
        return {"name": Path(key).stem, "description": ""}
    return {"name": sc.name, "description": sc.description or ""}


def scenario_name(key: str) -> str:
    """The ``name`` of a row's scenario (``scenario_info``)."""
    return scenario_info(key)["name"]


def group_label(group: tuple[int, float | None]) -> str:
    """``"latency 2 steps, eps = 0.05"``; empty for the default group."""
    latency, eps = group
    parts = [f"latency {latency} steps"] if latency else []
    parts += [] if eps is None else [f"eps = {eps:g}"]
    return ", ".join(parts)


def group_suffix(group: tuple[int, float | None]) -> str:
    """File-name suffix of a (latency, eps) group: ``""``, ``"_lat2"``, ``"_eps0.05"``."""
    latency, eps = group
    return (f"_lat{latency}" if latency else "") + ("" if eps is None else f"_eps{eps:g}")


def _pyplot():
    """matplotlib.pyplot on the Agg backend, imported when the first figure is drawn
    (matplotlib takes ~0.6 s to import; the sweep outputs and the study page need none)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _panels(n: int, width: float = 4.6, height: float = 3.4, sharey: bool = False):
    """A constrained-layout figure with n panels in rows of at most 3 (extra ones hidden;
    ``sharey``: one y scale, labelled on every panel)."""
    ncols = min(3, n)
    nrows = math.ceil(n / ncols)
    fig, axes = _pyplot().subplots(
        nrows,
        ncols,
        figsize=(width * ncols, height * nrows + 0.6),
        squeeze=False,
        layout="constrained",
        sharey=sharey,
    )
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax in axes.flat:
        ax.tick_params(labelleft=True)
    return fig, list(axes.flat[:n])


def _suptitle(fig, scenario: str, what: str, group: tuple[int, float | None]) -> None:
    """The figure title: scenario, what is shown and the (latency, eps) group, wrapped to
    the figure's width (never clipped)."""
    note = group_label(group)
    text = f"{scenario_name(scenario)}: {what}" + (f" ({note})" if note else "")
    fig.suptitle(textwrap.fill(text, width=int(fig.get_figwidth() * 11)))


def _cell_marks(ax, sel, ts, ds, mark) -> None:
    """Grey diverged cells with their marker, and ``mark(row)`` text on the others."""
    from matplotlib.patches import Rectangle

    for r in sel:
        x, y = ts.index(r["Ts"]), ds.index(r["delay_samples"])
        if diverged(r):
            ax.add_patch(Rectangle((x - 0.5, y - 0.5), 1, 1, color=DIVERGED_COLOR, zorder=2))
            ax.text(
                x,
                y,
                DIVERGED_MARK,
                ha="center",
                va="center",
                color="white",
                fontweight="bold",
                zorder=3,
            )
            continue
        text = mark(r)
        if text:
            ax.text(x, y, text, ha="center", va="center", color="black", fontweight="bold")


def _grid_axes(ax, ts, ds, ctl: str) -> None:
    ax.set_xticks(range(len(ts)), [f"{t * 1e3:g}" for t in ts], rotation=45)
    ax.set_yticks(range(len(ds)), [str(d) for d in ds])
    ax.set_xlabel("Ts (ms)")
    ax.set_ylabel("delay d (samples)")
    ax.set_title(ctl)


def _safety_mark(row: dict[str, Any]) -> str:
    """X on a run that violated safety."""
    return "X" if row["violated"] else ""


def _convergence_mark(row: dict[str, Any]) -> str:
    """S on a stuck run (no progress at the end), X on another run that did not park."""
    if row.get("stuck"):
        return "S"
    return "" if row["converged"] else "X"


def _value(row: dict[str, Any], key: str) -> float:
    """``row[key]`` as a float, NaN for a diverged run (never coloured as a value)."""
    return math.nan if diverged(row) else num(row[key])


def map_figure(rows, scenario: str, kind: str, group: tuple[int, float | None] = (0, None)):
    """Safety (``kind="safety"``) or convergence (``"convergence"``) map of a scenario's
    runs from its own initial state, one panel per variant, for one (latency, eps) group."""
    import matplotlib

    ctls = [c for c in variants(rows, scenario) if series(rows, scenario, c, group=group)]
    fig, axes = _panels(len(ctls))
    for ax, ctl in zip(axes, ctls, strict=True):
        if kind == "safety":
            ts, ds, m, sel = grid(rows, scenario, ctl, lambda r: _value(r, "min_h"), group)
            norm = matplotlib.colors.SymLogNorm(linthresh=0.01, linscale=0.5, vmin=-10, vmax=10)
            cmap, mark, label = "RdYlGn", _safety_mark, "min h (symlog)"
        else:
            ts, ds, m, sel = grid(rows, scenario, ctl, lambda r: _value(r, "t_rho_001"), group)
            norm, cmap, mark, label = None, "viridis_r", _convergence_mark, "time to ρ < 0.01 (s)"
        cmap = matplotlib.colormaps[cmap].with_extremes(bad=MISSING_COLOR)
        im = ax.imshow(m, cmap=cmap, norm=norm, origin="lower", aspect="auto")
        _cell_marks(ax, sel, ts, ds, mark)
        _grid_axes(ax, ts, ds, ctl)
        if np.isfinite(m).any():  # no scale for a panel without values
            fig.colorbar(im, ax=ax, label=label, shrink=0.85)
    what = (
        "min h (X: violated)"
        if kind == "safety"
        else "time to ρ < 0.01 (X: does not park, S: stuck, white: never reaches 0.01)"
    )
    _suptitle(fig, scenario, f"{what}; {DIVERGED_MARK} (grey): diverged", group)
    return fig


def fraction_safe_figure(rows, scenario: str, group: tuple[int, float | None] = (0, None)):
    """The runs from random initial states: per variant, Ts and d the fraction of them that
    stayed safe and did not diverge (text: safe / runs)."""
    import matplotlib

    ctls = [
        c
        for c in variants(rows, scenario)
        if series(rows, scenario, c, group=group, random_ics=True)
    ]
    fig, axes = _panels(len(ctls))
    for ax, ctl in zip(axes, ctls, strict=True):
        sel = series(rows, scenario, ctl, group=group, random_ics=True)
        ts = sorted({r["Ts"] for r in sel})
        ds = sorted({r["delay_samples"] for r in sel})
        m = np.full((len(ds), len(ts)), np.nan)
        for i, d in enumerate(ds):
            for j, t in enumerate(ts):
                cell = [r for r in sel if r["Ts"] == t and r["delay_samples"] == d]
                if cell:
                    ok = sum(not r["violated"] and not diverged(r) for r in cell)
                    m[i, j] = ok / len(cell)
                    ax.text(
                        j,
                        i,
                        f"{ok}/{len(cell)}",
                        ha="center",
                        va="center",
                        fontweight="bold",
                        bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none"},
                    )
        cmap = matplotlib.colormaps["RdYlGn"].with_extremes(bad=MISSING_COLOR)
        im = ax.imshow(m, cmap=cmap, vmin=0.0, vmax=1.0, origin="lower", aspect="auto")
        _grid_axes(ax, ts, ds, ctl)
        fig.colorbar(im, ax=ax, label="fraction safe", shrink=0.85)
    _suptitle(
        fig,
        scenario,
        "fraction of the random initial states that stay safe (diverged: unsafe)",
        group,
    )
    return fig


def min_h_figure(
    rows,
    scenario: str,
    reference_min_h: dict[str, float] | None = None,
    group: tuple[int, float | None] = (0, None),
):
    """min h (fine grid) versus Ts: one panel per variant, markers per delay (grid points
    only, no lines between them), diverged runs as grey diamonds at the bottom edge, the
    continuous-time value dotted."""
    import matplotlib

    ctls = [c for c in variants(rows, scenario) if series(rows, scenario, c, group=group)]
    fig, axes = _panels(len(ctls), height=3.3, sharey=True)
    base = {"qp+margin": "qp", "qp+predict": "qp", "qp+margin+predict": "qp"}
    edge = matplotlib.transforms.blended_transform_factory
    for ax, ctl in zip(axes, ctls, strict=True):
        sel = series(rows, scenario, ctl, group=group)
        ts = sorted({r["Ts"] for r in sel})
        for d in sorted({r["delay_samples"] for r in sel}):
            good = [r for r in sel if r["delay_samples"] == d and not diverged(r)]
            ax.plot(
                [r["Ts"] * 1e3 for r in good],
                [num(r["min_h"]) for r in good],
                ls="none",
                marker="o",
                ms=5,
                color=delay_color(d),
                label=f"d = {d}",
            )
        bad = [r for r in sel if diverged(r)]
        if bad:
            ax.plot(
                [r["Ts"] * 1e3 for r in bad],
                [0.03] * len(bad),
                ls="none",
                marker=DIVERGED_MARK,
                ms=6,
                color=DIVERGED_COLOR,
                transform=edge(ax.transData, ax.transAxes),
                label="diverged (any d)",
            )
        ref = (reference_min_h or {}).get(base.get(ctl, ctl))
        if ref is not None and math.isfinite(ref):
            ax.axhline(ref, ls=":", lw=1.2, color="0.45", label="continuous")
        ax.axhline(0.0, color="red", lw=1, label="h = 0")
        ax.set_xscale("log")
        ax.set_yscale("symlog", linthresh=0.1)
        ax.set_xticks([t * 1e3 for t in ts], [f"{t * 1e3:g}" for t in ts], rotation=45)
        ax.minorticks_off()
        ax.set_title(ctl)
        ax.set_xlabel("Ts (ms)")
        ax.set_ylabel("min h (fine grid)")
        ax.legend(fontsize=7)
    _suptitle(fig, scenario, "min h versus the sample period (measured grid points)", group)
    return fig


def write_figures(out_dir, rows, references=None, order=None) -> list[Path]:
    """Every figure of a sweep, per scenario (file names from its slugged ``name``; in the
    order of the scenario keys ``order``, default sorted) and (latency, eps) group: safety
    and convergence maps, min h versus Ts, and the fraction safe of the random initial
    states if any. ``references`` (min h by scenario and variant) defaults to that of the
    rows' continuous-time references (Ts = 0)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    refs = reference_min_h(rows) if references is None else references
    paths = []
    for scenario in order if order is not None else sorted({r["scenario"] for r in rows}):
        name = slug(scenario_name(scenario))
        for group in groups(rows, scenario):
            tail = f"{name}{group_suffix(group)}.png"
            figs = {}
            if any(series(rows, scenario, c, group=group) for c in variants(rows, scenario)):
                figs |= {
                    f"safety_map_{tail}": map_figure(rows, scenario, "safety", group),
                    f"convergence_map_{tail}": map_figure(rows, scenario, "convergence", group),
                    f"min_h_vs_Ts_{tail}": min_h_figure(rows, scenario, refs.get(scenario), group),
                }
            if any(
                series(rows, scenario, c, group=group, random_ics=True)
                for c in variants(rows, scenario)
            ):
                figs[f"fraction_safe_{tail}"] = fraction_safe_figure(rows, scenario, group)
            for fname, fig in figs.items():
                with atomic_writer(out / fname, "wb") as f:
                    fig.savefig(f, format="png", dpi=DPI)
                _pyplot().close(fig)
                paths.append(out / fname)
    return paths


def reference_min_h(rows: Sequence[Row]) -> dict[str, dict[str, float]]:
    """min h of the continuous-time references (Ts = 0), by scenario and variant."""
    out: dict[str, dict[str, float]] = {}
    for r in rows:
        if r["Ts"] == 0.0:
            out.setdefault(r["scenario"], {})[variant(r)] = num(r["min_h"])
    return out


def study_data_path(doc: str | os.PathLike) -> Path:
    """Where the data of a study page is stored: next to it, ``.json`` for ``.md``."""
    return Path(doc).with_suffix(".json")


def write_study(
    doc: str | os.PathLike,
    rows: Sequence[Row],
    figure_dir: str | os.PathLike,
    info: dict[str, Any],
) -> Path:
    """Write the figures, the page's data and the study page from the study sweep's rows.

    Parameters
    ----------
    doc : path
        The page (``docs/sample-rate-study.md``); its data goes to ``study_data_path(doc)``.
    rows : sequence of dict
        The rows of the study sweep.
    figure_dir : path
        Where the figures go (linked from the page by paths relative to it).
    info : dict
        About the invocation: ``runs``, ``computed``, ``failed``, ``jobs``, ``wall_time_s``.

    Returns
    -------
    Path
        The page.
    """
    doc = Path(doc)
    figs = write_figures(figure_dir, rows, order=scenario_order(r["scenario"] for r in rows))
    figures = {p.name: os.path.relpath(p, doc.parent) for p in figs}
    write_json(study_data_path(doc), {"info": info, "figures": figures, "rows": list(rows)})
    return write_study_page(doc)


def write_study_page(doc: str | os.PathLike) -> Path:
    """Re-render the study page from its stored data (no run, no figure); return it."""
    doc = Path(doc)
    data = json.loads(study_data_path(doc).read_text(encoding="utf-8"))
    with atomic_writer(doc) as f:
        f.write(render_data(data))
    return doc


def report_data_path(out_dir: str | os.PathLike) -> Path:
    """The data of a sweep's study page: ``DIR/study.json`` (rows, figures, scenarios)."""
    return Path(out_dir) / "study.json"


def write_report(out_dir: str | os.PathLike, rows: Sequence[Row]) -> Path:
    """``DIR/study.md`` of any sweep, with its figures in ``DIR/figures`` and its data in
    ``DIR/study.json``; returns the page.

    The page is a function of the rows alone (``study_text.render_sweep``), so
    ``cosim report DIR`` on the sweep's ``sweep.json`` writes it again unchanged.
    """
    out = Path(out_dir)
    doc = out / "study.md"
    figs = write_figures(out / "figures", rows)
    figures = {p.name: os.path.relpath(p, out) for p in figs}
    scenarios = {k: scenario_info(k) for k in sorted({r["scenario"] for r in rows})}
    write_json(
        report_data_path(out), {"figures": figures, "scenarios": scenarios, "rows": list(rows)}
    )
    with atomic_writer(doc) as f:
        f.write(render_sweep(rows, figures, scenarios))
    return doc
