"""Selection of study rows: variants, limits, tables.

A row is one run of a sweep (``cosim.experiments.sweep``: every parameter and metric).
The figures (``cosim.reports.study``) and the prose (``cosim.reports.study_text``) of the
sample-rate study select and tabulate rows with these functions.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from cosim.experiments.plans import STUDY_DELAYS, STUDY_TS  # noqa: F401 (re-used by the pages)
from fmu_controller.settings import cannot_act, variant_of
from fmu_controller.vocabulary import VARIANTS

Row = dict[str, Any]


def variant(row: Row) -> str:
    """Controller label incl. robust options (``qp+margin``, ``qp+predict``, ``qp+detour``)."""
    return variant_of(row)


def num(value: Any) -> float:
    """``value`` as a float, None as NaN."""
    return math.nan if value is None else float(value)


def ms(ts: float | None, none: str = "—") -> str:
    """A sample period in ms (``"20 ms"``); ``none`` for None."""
    return none if ts is None else f"{ts * 1e3:g} ms"


def predictor_undefined(row: Row) -> bool:
    """A predictor run without delay (d = 0): the predictor is undefined there."""
    return cannot_act(row)


def series(
    rows: Sequence[Row],
    scenario: str,
    ctl: str,
    delay: int | None = None,
    group: tuple[int, float | None] = (0, None),
    random_ics: bool = False,
) -> list[Row]:
    """The grid runs of one variant, by Ts: of one delay (if given), of one (latency steps,
    eps) ``group`` (default: no latency, the scenario's eps), from the scenario's initial
    state (or, ``random_ics``, from the random ones); never a predictor at d = 0."""
    latency, eps = group
    return sorted(
        (
            r
            for r in rows
            if r["Ts"] > 0
            and (r.get("ic_index") is not None) == random_ics
            and r["scenario"] == scenario
            and variant(r) == ctl
            and (delay is None or r["delay_samples"] == delay)
            and (r.get("latency_steps") or 0) == latency
            and r.get("eps") == eps
            and not predictor_undefined(r)
        ),
        key=lambda r: r["Ts"],
    )


def groups(rows: Sequence[Row], scenario: str) -> list[tuple[int, float | None]]:
    """The (latency steps, eps) combinations of a scenario's sampled runs, the default
    (0, None) first."""
    found = {
        ((r.get("latency_steps") or 0), r.get("eps"))
        for r in rows
        if r["scenario"] == scenario and r["Ts"] > 0
    }
    return sorted(found, key=lambda g: (g != (0, None), g[0], -1.0 if g[1] is None else g[1]))


def reference(rows: Sequence[Row], scenario: str, ctl: str) -> Row | None:
    """The continuous-time reference run (Ts = 0) of a scenario and variant, if any."""
    for r in rows:
        if r["Ts"] == 0.0 and r["scenario"] == scenario and variant(r) == ctl:
            return r
    return None


def variants(rows: Sequence[Row], scenario: str) -> list[str]:
    """The variants present for a scenario: those of VARIANTS in its order, then others."""
    present = {variant(r) for r in rows if r["scenario"] == scenario}
    known = [c for c in VARIANTS if c in present]
    return known + sorted(present - set(known))


def grid(
    rows: Sequence[Row],
    scenario: str,
    ctl: str,
    value: Callable[[Row], float],
    group: tuple[int, float | None] = (0, None),
) -> tuple[list[float], list[int], np.ndarray, list[Row]]:
    """(Ts values, delays, matrix[delay, Ts] of ``value(row)``, the rows) of one variant
    and (latency, eps) group (``series``)."""
    sel = series(rows, scenario, ctl, group=group)
    ts = sorted({r["Ts"] for r in sel})
    ds = sorted({r["delay_samples"] for r in sel})
    m = np.full((len(ds), len(ts)), np.nan)
    for r in sel:
        m[ds.index(r["delay_samples"]), ts.index(r["Ts"])] = value(r)
    return ts, ds, m, sel


def largest_safe_ts(
    rows: Sequence[Row], scenario: str, ctl: str, delay: int
) -> tuple[float | None, float | None]:
    """(largest Ts with every smaller-or-equal Ts safe, smallest Ts that violated)."""
    safe = None
    for r in series(rows, scenario, ctl, delay):
        if r["violated"] or not r.get("complete", True):
            return safe, r["Ts"]
        safe = r["Ts"]
    return safe, None


def largest_converging_ts(rows: Sequence[Row], scenario: str, ctl: str, delay: int) -> float | None:
    """Largest Ts with every smaller-or-equal Ts parked (rho < 1e-3 at the stop time)."""
    best = None
    for r in series(rows, scenario, ctl, delay):
        if not r["converged"]:
            return best
        best = r["Ts"]
    return best


def findings_table(
    rows: Sequence[Row],
    labels: Mapping[str, str] | None = None,
    order: Sequence[str] | None = None,
) -> str:
    """Markdown: per scenario, controller and delay, the safety and convergence limits;
    ``labels``: how to name a scenario key (default: the key); ``order``: the scenario
    keys in the table's order (default: sorted)."""
    lines = [
        "| example | controller | d | largest safe Ts | first unsafe Ts | largest Ts that parks |",
        "|---|---|---|---|---|---|",
    ]
    for scenario in order if order is not None else sorted({r["scenario"] for r in rows}):
        for ctl in variants(rows, scenario):
            delays = sorted(
                {
                    r["delay_samples"]
                    for r in rows
                    if r["scenario"] == scenario and variant(r) == ctl
                }
            )
            for d in delays:
                safe, unsafe = largest_safe_ts(rows, scenario, ctl, d)
                conv = largest_converging_ts(rows, scenario, ctl, d)
                name = (labels or {}).get(scenario, scenario)
                lines.append(f"| {name} | {ctl} | {d} | {ms(safe)} | {ms(unsafe)} | {ms(conv)} |")
    return "\n".join(lines)


def runs_table(rows: Sequence[Row], scenario: str, ctl: str) -> str:
    """Markdown table of min h and time to park over Ts (columns) x delay (rows)."""
    ts, ds, _, sel = grid(rows, scenario, ctl, lambda r: num(r["min_h"]))
    by = {(r["Ts"], r["delay_samples"]): r for r in sel}
    head = "| d \\ Ts | " + " | ".join(ms(t) for t in ts) + " |"
    lines = [head, "|---" * (len(ts) + 1) + "|"]
    for d in ds:
        cells = []
        for t in ts:
            r = by.get((t, d))
            if r is None:
                cells.append("")
                continue
            cell = f"{num(r['min_h']):.3g}"
            cell += " ✗" if r["violated"] else ""
            cell += f" / {r['t_rho_001']:.2f} s" if r["t_rho_001"] is not None else " / —"
            cells.append(cell)
        lines.append(f"| {d} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
