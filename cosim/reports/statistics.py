"""The statistical sample-rate study: violation probabilities with exact confidence bounds.

For every example, variant, Ts and delay d, ``N`` co-simulations from initial states
drawn in a stated region around the scenario's start
(:mod:`cosim.experiments.ic_region`; the same states for every cell of an example, so
the cells are compared on common random numbers). Per cell: the fraction of runs that
violate safety (h <= 0 on the plant grid, or an FMU error: counted as unsafe) with its
95 % two-sided Clopper–Pearson interval, the fractions parked (rho < 1e-3 at the end,
``converged``) and stuck (``stuck`` of the metrics: no progress over the last 2 s), the
median time to rho < 0.01 of the runs that reach it; per example, variant and d the largest Ts whose
upper bound is <= 1 %.

``write_statistics`` writes the figures, the page's data (``docs/statistical-study.json``:
the counts per cell, the region, the invocation's info; no per-run rows) and the page;
``write_statistics_page`` re-renders the page from that data alone.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.stats import beta  # noqa: E402

from cosim.engine.results import atomic_writer, write_json  # noqa: E402
from cosim.experiments.scenarios import load_scenario  # noqa: E402
from cosim.reports.study_rows import Row, ms, variant  # noqa: E402
from fmu_controller.vocabulary import EXAMPLES  # noqa: E402

LEVEL = 0.95
#: The safety claim: the upper bound of the violation probability at most this.
TARGET = 0.01
DPI = 110


def clopper_pearson(k: int, n: int, level: float = LEVEL) -> tuple[float, float]:
    """Exact two-sided binomial interval of k successes in n trials (Clopper–Pearson)."""
    if n <= 0:
        return (0.0, 1.0)
    a = (1.0 - level) / 2.0
    low = 0.0 if k == 0 else float(beta.ppf(a, k, n - k + 1))
    high = 1.0 if k == n else float(beta.ppf(1.0 - a, k + 1, n - k))
    return low, high


def min_runs(target: float = TARGET, level: float = LEVEL) -> int:
    """Fewest runs whose upper bound with no violation observed is <= ``target``."""
    return math.ceil(math.log((1.0 - level) / 2.0) / math.log(1.0 - target))


def unsafe(row: Row) -> bool:
    """A violation, or a run an FMU error stopped (safety not shown: counted as unsafe)."""
    return bool(row["violated"]) or not row["complete"]


def cells(rows: Sequence[Row]) -> list[dict[str, Any]]:
    """Counts per (example, variant, Ts, d), sorted."""
    groups: dict[tuple, list[Row]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], variant(r), r["Ts"], r["delay_samples"]), []).append(r)
    out = []
    for (sc, var, ts, d), sel in sorted(groups.items()):
        park = [r["t_rho_001"] for r in sel if r["t_rho_001"] is not None]
        out.append(
            {
                "scenario": sc,
                "variant": var,
                "Ts": ts,
                "delay_samples": d,
                "n": len(sel),
                "unsafe": sum(unsafe(r) for r in sel),
                "failed": sum(not r["complete"] for r in sel),
                "parked": sum(bool(r["converged"]) for r in sel),
                "stuck": sum(bool(r.get("stuck")) for r in sel),
                "median_t_park": float(np.median(park)) if park else None,
            }
        )
    return out


def largest_safe_ts(
    cell_list: Sequence[dict[str, Any]], target: float = TARGET
) -> dict[tuple[str, str, int], float | None]:
    """{(example, variant, d): the largest Ts whose upper bound, and that of every smaller
    Ts of the grid, is <= ``target``; None if the smallest Ts already fails}."""
    series: dict[tuple[str, str, int], list[dict[str, Any]]] = {}
    for c in sorted(cell_list, key=lambda c: c["Ts"]):
        series.setdefault((c["scenario"], c["variant"], c["delay_samples"]), []).append(c)
    out: dict[tuple[str, str, int], float | None] = {}
    for key, sel in series.items():
        best = None
        for c in sel:
            if clopper_pearson(c["unsafe"], c["n"])[1] > target:
                break
            best = c["Ts"]
        out[key] = best
    return out


# -- figures ----------------------------------------------------------------------------
def probability_figure(cell_list: Sequence[dict[str, Any]], scenario: str) -> plt.Figure:
    """Violation probability against Ts, one panel per variant, a line and its 95 %
    Clopper–Pearson band per delay; the 1 % target dashed."""
    mine = [c for c in cell_list if c["scenario"] == scenario]
    variants = list(dict.fromkeys(c["variant"] for c in mine))
    fig, axes = plt.subplots(
        1, len(variants), figsize=(5.2 * len(variants), 3.9), squeeze=False, sharey=True
    )
    colors = plt.get_cmap("tab10")
    for ax, var in zip(axes[0], variants, strict=True):
        for j, d in enumerate(sorted({c["delay_samples"] for c in mine})):
            sel = sorted(
                (c for c in mine if c["variant"] == var and c["delay_samples"] == d),
                key=lambda c: c["Ts"],
            )
            ts = np.array([c["Ts"] for c in sel]) * 1e3
            p = np.array([c["unsafe"] / c["n"] for c in sel])
            bounds = np.array([clopper_pearson(c["unsafe"], c["n"]) for c in sel])
            ax.fill_between(ts, bounds[:, 0], bounds[:, 1], color=colors(j), alpha=0.18, lw=0)
            ax.plot(ts, p, marker="o", ms=4, color=colors(j), label=f"d = {d}")
        ax.axhline(TARGET, color="black", ls="--", lw=1, label="1 % target")
        ax.set_xscale("log")
        ax.set_yscale("symlog", linthresh=0.01, linscale=1.0)
        ax.set_ylim(0, 1.05)
        ax.set_xlabel("sample period Ts (ms)")
        ax.set_title(var)
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("P(violation), 95 % band")
    axes[0][-1].legend(fontsize=8, loc="upper left")
    n = mine[0]["n"] if mine else 0
    fig.suptitle(f"{scenario}: probability of violating safety ({n} initial states per point)")
    fig.tight_layout()
    return fig


def write_figures(out_dir: str | os.PathLike, cell_list: Sequence[dict[str, Any]]) -> list[Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for scenario in sorted({c["scenario"] for c in cell_list}):
        fig = probability_figure(cell_list, scenario)
        path = out / f"violation_probability_{scenario}.png"
        with atomic_writer(path, "wb") as f:
            fig.savefig(f, format="png", dpi=DPI)
        plt.close(fig)
        paths.append(path)
    return paths


# -- the page ---------------------------------------------------------------------------
def data_path(doc: str | os.PathLike) -> Path:
    return Path(doc).with_suffix(".json")


def write_statistics(
    doc: str | os.PathLike,
    rows: Sequence[Row],
    figure_dir: str | os.PathLike,
    info: dict[str, Any],
    certified: dict[str, Any] | None = None,
) -> Path:
    """Figures, the page's data (counts, region, info) and the page from the runs' rows;
    ``certified``: the data of ``cosim certify`` on the same grid (its groups' answers are
    the page's headline)."""
    doc = Path(doc)
    cell_list = cells(rows)
    figs = write_figures(figure_dir, cell_list)
    scenarios = {sc: load_scenario(sc) for sc in EXAMPLES}
    regions = {sc: scenario.region.describe(scenario) for sc, scenario in scenarios.items()}
    data = {
        "info": info,
        "region": regions,
        "figures": {p.name: os.path.relpath(p, doc.parent) for p in figs},
        "cells": cell_list,
    }
    if certified is not None:
        data["certified"] = certified["groups"]
        data["certify_test"] = certified["test"]
    write_json(data_path(doc), data)
    return write_statistics_page(doc)


def write_statistics_page(doc: str | os.PathLike) -> Path:
    """Re-render the page from its stored data alone."""
    doc = Path(doc)
    data = json.loads(data_path(doc).read_text(encoding="utf-8"))
    with atomic_writer(doc) as f:
        f.write(render(data))
    return doc


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def render(data: dict[str, Any]) -> str:
    """The page (markdown) from the stored data."""
    info, cell_list = data["info"], data["cells"]
    n = max((c["n"] for c in cell_list), default=0)
    lines = [
        "# Statistical sample-rate study: probability of violating safety",
        "",
        "<!-- generated by `cosim study --random-ics N --doc PAGE.md` from the .json next "
        "to it; re-render with `cosim study --random-ics N --render-only --doc PAGE.md` -->",
        "",
        f"Each point is {n} co-simulations (native engine) from initial states drawn "
        "uniformly, by rejection, from the safe part (h > 0) of a box around the "
        "scenario's start; the same states for every variant, Ts and d of an example. "
        "A run counts as unsafe if h <= 0 at a point of the plant grid (h = Ts/N <= 1 ms) "
        "or if an FMU error stopped it. Intervals are exact two-sided 95 % "
        "Clopper–Pearson intervals.",
        "",
        f"Run: {info['runs']} runs ({info['computed']} computed, {info['failed']} failed to "
        f"start) in {info['wall_time_s']:.0f} s with {info['jobs']} worker(s), engine "
        f"`{info['engine']}`, seed {info['seed']}.",
        "",
        "## Region of initial states",
        "",
        "| example | " + " | ".join(f"{k} range" for k in ("x", "y", "theta", "v", "omega")) + " |",
        "|---|" + "---|" * 5,
    ]
    for sc, region in data["region"].items():
        cols = [f"[{lo:.4g}, {hi:.4g}]" for lo, hi in region["bounds"].values()]
        lines.append(f"| {sc} | " + " | ".join(cols) + " |")
    lines += [
        "",
        "States with h(x, y) <= 0 are rejected (at most "
        + ", ".join(f"{r['max_tries']} ({sc})" for sc, r in data["region"].items())
        + " draws per wanted state, else an error).",
        "",
        "## Largest certified sample period",
        "",
        f"Largest Ts (with every smaller Ts of the grid too) whose upper 95 % bound on "
        f"the violation probability is <= {_pct(TARGET)}. With {n} runs and no violation "
        f"the upper bound is {_pct(clopper_pearson(0, n)[1])}: the claim needs at least "
        f"{min_runs()} runs per point, so with fewer the table shows '—' everywhere and "
        "the next column gives the largest Ts without any observed violation.",
        "",
        "| example | variant | d | largest Ts, upper bound <= 1 % | largest Ts, 0 of N unsafe |",
        "|---|---|---|---|---|",
    ]
    certified = largest_safe_ts(cell_list)
    clean = largest_safe_ts(cell_list, target=clopper_pearson(0, n)[1])
    sequential = {
        (Path(g["scenario"]).stem, g["variant"], g["delay_samples"]): g
        for g in data.get("certified") or []
    }
    for key in sorted(certified):
        sc, var, d = key
        lines.append(f"| {sc} | {var} | {d} | {ms(certified[key])} | {ms(clean.get(key))} |")
    if sequential:
        test = data["certify_test"]
        lines += [
            "",
            "### Certified by the sequential test",
            "",
            f"`cosim certify` on the same grid, states and seed (docs/certify.md): each point "
            f"runs until the upper bound of P(violation) is <= {_pct(test['target'])} "
            f"(certified, looked at after {', '.join(map(str, test['looks']))} runs) or its "
            "lower bound is above it (refuted, looked at every "
            f"{test['batch']} runs), at confidence {test['confidence']:g} across all looks; "
            f"undecided at {test['max_runs']} runs. The runs of this study are its first ones.",
            "",
            "| example | variant | d | largest certified Ts | runs at that Ts | runs in all |",
            "|---|---|---|---|---|---|",
        ]
        for key in sorted(sequential):
            g = sequential[key]
            lines.append(
                f"| {key[0]} | {key[1]} | {key[2]} | {ms(g['largest_certified_Ts'])} | "
                f"{g.get('runs_at_answer') or '—'} | {g['runs']} |"
            )
    for name, rel in data["figures"].items():
        lines += ["", f"![{name}]({rel})"]
    lines += [
        "",
        "## Every point",
        "",
        "| example | variant | Ts | d | unsafe | P(violation) [95 % CI] | parked | stuck | "
        "median time to rho < 0.01 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in cell_list:
        lo, hi = clopper_pearson(c["unsafe"], c["n"])
        t = "—" if c["median_t_park"] is None else f"{c['median_t_park']:.2f} s"
        lines.append(
            f"| {c['scenario']} | {c['variant']} | {ms(c['Ts'])} | {c['delay_samples']} | "
            f"{c['unsafe']}/{c['n']} | {_pct(c['unsafe'] / c['n'])} [{_pct(lo)}, {_pct(hi)}] | "
            f"{_pct(c['parked'] / c['n'])} | {_pct(c['stuck'] / c['n'])} | {t} |"
        )
    return "\n".join(lines) + "\n"
