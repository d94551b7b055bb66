"""The goal-reaching benchmark page: ``DIR/goal-reaching.md`` and its figures from
``DIR/goal_benchmark.json`` alone (``cosim benchmark-goal``, data from
:func:`cosim.experiments.goal_benchmark.run_benchmark`).

:func:`render` is a function of the stored data only (every number of the page comes
from it), so ``cosim benchmark-goal --render-only --out DIR`` writes the same page again;
:func:`write_figures` draws the typical paths (from the stored, decimated paths) and the
fraction parked per variant and obstacle count; :func:`write_page` does both.
"""

from __future__ import annotations

import json
import os
import shlex
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from cosim.engine.results import atomic_writer  # noqa: E402
from cosim.experiments.goal_benchmark import (  # noqa: E402
    BASELINE,
    PARAMS,
    data_path,
    row_variant,
    row_weight,
)
from cosim.experiments.metrics import diverged  # noqa: E402
from cosim.experiments.scenarios import scenario_from_dict  # noqa: E402
from cosim.reports.plots import Trace, color, path_figure  # noqa: E402
from cosim.reports.statistics import LEVEL, clopper_pearson  # noqa: E402
from fmu_controller.settings import variant_assignment, variant_options  # noqa: E402

PAGE = "goal-reaching.md"
FIGURE_DIR = "figures"
PATHS_FIGURE = "goal_paths.png"
PARKED_FIGURE = "goal_parked.png"
DPI = 100
#: The fractions of the table, in its column order: (key, column title).
FRACTIONS = (("safe", "safe"), ("parked", "parked"), ("reached", "reached"), ("stuck", "stuck"))


# -- cells ------------------------------------------------------------------------------


def _rest_text(th: dict[str, Any]) -> str:
    """How a continuous run ends, as the data records it."""
    if th.get("rest"):
        return (
            " A continuous run ends where the closed loop is pure braking for good (rho + "
            "|v| / k_z <= rho_min, inside the blend into braking, docs/theory.md section 4) "
            "and the rest of it is the closed-form braking tail; never on rho alone."
        )
    if "rest_rho" in th:
        return (
            f" A continuous run ends where rho < {th['rest_rho']:g} m (at rest at the goal, "
            f"{th['rho_converged'] / th['rest_rho']:g} times below the parking threshold) and "
            "its state is held to the stop time: the blend into braking near the goal makes "
            "the last microns crawl for the integrator."
        )
    return ""


def _parked_text(th: dict[str, Any]) -> str:
    """The parking rule, as the data records it."""
    if "park_window" in th:
        return (
            f"*parked*: at every sample of the last {th['park_window']:g} s rho <= "
            f"{th['park_rho']:g} m, |theta| <= {th['park_theta']:g} rad (wrapped to (-pi, pi]), "
            f"|v| <= {th['park_v']:g} m/s and |omega| <= {th['park_omega']:g} rad/s (at the goal "
            "pose and at rest); *t_park*: the first time from which these hold to the end; "
        )
    return (
        f"*parked*: reached and |theta| <= {th['theta_parked']:g} rad at the end (theta "
        f"wrapped to (-pi, pi]); *t_park*: the first time from which rho < "
        f"{th['rho_converged']:g} m and |theta| <= {th['theta_parked']:g} rad hold to the end; "
    )


def _obstacle_counts(data: dict[str, Any]) -> dict[str, int]:
    return {s["file"]: s["obstacles"] for s in data["scenarios"]}


def _outcome(row: dict[str, Any]) -> dict[str, bool]:
    """safe (no h <= 0, not diverged), parked, reached, stuck of one row; a failed run
    (no metrics) is none of them."""
    if row.get("error") and "min_h" not in row:
        return {"safe": False, "parked": False, "reached": False, "stuck": False}
    return {
        "safe": not row.get("violated") and not diverged(row),
        "parked": bool(row.get("parked")),
        "reached": bool(row.get("reached")),
        "stuck": bool(row.get("stuck")),
    }


def timing_key(row: dict[str, Any]) -> tuple[float, int]:
    return (float(row["Ts"]), 0 if float(row["Ts"]) == 0.0 else int(row["delay_samples"]))


def timing_label(ts: float, d: int) -> str:
    return "continuous" if ts == 0.0 else f"Ts = {1e3 * ts:g} ms, d = {d}"


def cells(data: dict[str, Any]) -> list[dict[str, Any]]:
    """Counts per (obstacle count, Ts, d, variant), the baseline first in each group; the
    failed runs count as runs that are neither safe nor parked."""
    counts = _obstacle_counts(data)
    rows = [r for r in data["rows"] + data["failed"] if row_weight(r) == PARAMS["H_v"]]
    seen = list(dict.fromkeys(row_variant(r) for r in rows))
    order = sorted(seen, key=lambda v: (v != BASELINE, seen.index(v)))
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        k = counts.get(Path(r["scenario"]).name, -1)
        key = (k, *timing_key(r), order.index(row_variant(r)))
        groups.setdefault(key, []).append(r)
    out = []
    for (k, ts, d, vi), sel in sorted(groups.items()):
        outcomes = [_outcome(r) for r in sel]
        t_park = [r["t_park"] for r, o in zip(sel, outcomes, strict=True) if o["parked"]]
        t_park = [t for t in t_park if t is not None]
        pairs = sorted(
            ((Path(r["scenario"]).name, o) for r, o in zip(sel, outcomes, strict=True)),
            key=lambda pair: _file_order(pair[0]),
        )
        out.append(
            {
                "obstacles": k,
                "Ts": ts,
                "delay_samples": d,
                "variant": order[vi],
                "n": len(sel),
                **{key: sum(o[key] for o in outcomes) for key, _ in FRACTIONS},
                "median_t_park": float(np.median(t_park)) if t_park else None,
                "unsafe": [f for f, o in pairs if not o["safe"]],
                "not_parked": [f for f, o in pairs if not o["parked"]],
            }
        )
    return out


def weight_cells(data: dict[str, Any]) -> list[dict[str, Any]]:
    """Counts per (Ts, d, H, variant) over every obstacle count, for the variants run with
    the other weights (``--weights``) and H = 1 itself, at the sampled points."""
    weights = data["info"].get("weights") or []
    if not weights:
        return []
    other = [r for r in data["rows"] + data["failed"] if row_weight(r) != PARAMS["H_v"]]
    variants = list(dict.fromkeys(row_variant(r) for r in other))
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in data["rows"] + data["failed"]:
        if r["Ts"] == 0.0 or row_variant(r) not in variants:
            continue
        key = (*timing_key(r), row_weight(r), variants.index(row_variant(r)))
        groups.setdefault(key, []).append(r)
    out = []
    for (ts, d, w, vi), sel in sorted(groups.items()):
        outcomes = [_outcome(r) for r in sel]
        t_park = [r["t_park"] for r, o in zip(sel, outcomes, strict=True) if o["parked"]]
        t_park = [t for t in t_park if t is not None]
        out.append(
            {
                "Ts": ts,
                "delay_samples": d,
                "weight": w,
                "variant": variants[vi],
                "n": len(sel),
                **{key: sum(o[key] for o in outcomes) for key, _ in FRACTIONS},
                "median_t_park": float(np.median(t_park)) if t_park else None,
            }
        )
    return out


def _weight_table(data: dict[str, Any]) -> list[str]:
    """The table of H x barrier (and the other options of WEIGHT_VARIANTS): parked and
    safe over every obstacle count, per sampled timing."""
    wc = weight_cells(data)
    if not wc:
        return []
    level = f"{100 * LEVEL:g} %"
    variants = list(dict.fromkeys(c["variant"] for c in wc))
    lines = [
        "",
        "## What the weight H costs",
        "",
        "The same scenarios (every obstacle count together) with H = H_v I = H_omega I "
        "for H in "
        + ", ".join(f"{w:g}" for w in sorted({c["weight"] for c in wc}))
        + ", at the sampled points: parked ["
        + level
        + " CI] and safe, and the median "
        f"t_park. `+fade` is the faded barrier (`{variant_assignment('qp+fade')}`, "
        "docs/theory.md section 8).",
        "",
        "| timing | H | " + " | ".join(f"`{v}` parked / safe / t_park" for v in variants) + " |",
        "|---|---|" + "---|" * len(variants),
    ]
    keys = sorted({(c["Ts"], c["delay_samples"], c["weight"]) for c in wc})
    for ts, d, w in keys:
        cols = []
        for v in variants:
            c = next(
                (
                    c
                    for c in wc
                    if (c["Ts"], c["delay_samples"], c["weight"], c["variant"]) == (ts, d, w, v)
                ),
                None,
            )
            cols.append(
                "—"
                if c is None
                else f"{_pct_ci(c['parked'], c['n'])} / {_pct(c['safe'], c['n'])} / "
                f"{_seconds(c['median_t_park'])} (n = {c['n']})"
            )
        lines.append(f"| {timing_label(ts, d)} | {w:g} | " + " | ".join(cols) + " |")
    return lines


def _file_order(name: str) -> tuple[int, int, str]:
    stem = name.removesuffix(".toml").removeprefix("goal_")
    k, _, i = stem.partition("obs_")
    return (int(k), int(i), name) if k.isdigit() and i.isdigit() else (99, 0, name)


# -- text helpers -----------------------------------------------------------------------
def _pct(k: int, n: int) -> str:
    return f"{100 * k / n:.1f} %" if n else "—"


def _pct_ci(k: int, n: int) -> str:
    lo, hi = clopper_pearson(k, n)
    return f"{_pct(k, n)} [{100 * lo:.1f}, {100 * hi:.1f}]"


def _seconds(t: float | None) -> str:
    return "—" if t is None else f"{t:.3g} s"


def _files(names: Sequence[str], limit: int = 30) -> str:
    shown = ", ".join(f"[{n.removesuffix('.toml')}](scenarios/{n})" for n in names[:limit])
    more = f" and {len(names) - limit} more" if len(names) > limit else ""
    return (shown + more) if names else "none"


def _obstacles_label(k: int) -> str:
    return "0 (control)" if k == 0 else str(k)


# -- the page ---------------------------------------------------------------------------
def render(data: dict[str, Any]) -> str:
    """The page (markdown) from the stored data alone."""
    info, rules, th = data["info"], data["rules"], data["thresholds"]
    cell_list = cells(data)
    level = f"{100 * LEVEL:g} %"
    far = rules["far_obstacle"]
    versions = info.get("versions") or {}
    lines = [
        "# Goal-reaching benchmark: obstacles in the way",
        "",
        "<!-- generated by `cosim benchmark-goal` from goal_benchmark.json; re-render with "
        "`cosim benchmark-goal --render-only --out DIR` -->",
        "",
        "Does the robot reach and park at the goal when keep-out ellipses block the straight "
        "way to it? The paper's QP (`qp`) puts safety first and can stop in front of an "
        "obstacle, safe but stuck; `+detour` is the deadlock remedy (detour waypoints with "
        f"hysteresis, `{variant_assignment('qp+detour')}`); `+margin+predict` the sampled-data "
        "margin and the "
        "delay predictor; `+fade` the faded barrier "
        f"(`{variant_assignment('qp+fade')}`, B = 1/h + s(h) eta^T H eta with s = h_fade / "
        "(h_fade + h), docs/theory.md section 8), which leaves the robot its power away from "
        "the obstacles.",
        "",
        "## What is measured and how",
        "",
        f"- **Scenarios**: {info['n']} per obstacle count "
        f"({', '.join(_obstacles_label(k) for k in info['obstacles'])}), seed {info['seed']}, "
        "from a numpy Generator seeded by (seed, obstacle count). Start at distance "
        f"U({rules['start_distance'][0]:g}, {rules['start_distance'][1]:g}) m from the goal "
        "(the origin) at a uniform bearing, heading uniform in (-pi, pi], v = omega = 0. "
        "Each ellipse is centred on the start-goal segment at fraction "
        f"U({rules['fraction'][0]:g}, {rules['fraction'][1]:g}) plus a perpendicular offset of "
        f"U(-{rules['offset']:g}, {rules['offset']:g}) times its smaller semi-axis, semi-axes "
        f"U({rules['semi_axes'][0]:g}, {rules['semi_axes'][1]:g}) m, angle "
        f"U({rules['angle_deg'][0]:g}, {rules['angle_deg'][1]:g}) deg. An ellipse is kept if "
        "it intersects the segment, the start and the goal have normalized radius "
        f"r = sqrt(h + 1) >= {rules['clearance']:g} for it and it is disjoint from the "
        f"ellipses before it with a gap (r >= {rules['gap']:g} of each at "
        f"{rules['boundary_points']} points of the other's boundary); else it is drawn "
        "again, and after too many draws the whole scenario from a new start (at most "
        f"{rules['max_tries']} starts). Controller `qp` with "
        + ", ".join(f"{k} = {v:g}" for k, v in rules["params"].items())
        + ". Every scenario is a file in [scenarios/](scenarios/).",
        f"- **Control group** (0 obstacles): starts drawn by the same rule, nothing in the way. "
        "A scenario needs at least one obstacle, so these have one keep-out circle of radius "
        f"{far['semi_axes'][0]:g} m centred at ({far['center'][0]:g}, {far['center'][1]:g}) m, "
        "far from every start and path."
        if 0 in info["obstacles"]
        else "- **Control group**: not run (`--obstacles 0` runs it).",
        "- **Runs**: every scenario in continuous time (Ts = 0, the reference, "
        "`cosim.experiments.reference`) for the variants without margin and predictor, and "
        "sampled through the FMUs at "
        + ", ".join(f"Ts = {1e3 * t:g} ms" for t in info["Ts"])
        + " with d = "
        + ", ".join(str(d) for d in info["delay_samples"])
        + f" samples of delay (the predictor only at d > 0); stop time {info['stop_time']:g} s, "
        f"engine `{info['engine']}`." + _rest_text(th),
        "- **Metrics** (`cosim.experiments.metrics`): *safe*: h > 0 at every point of the "
        "plant grid (the reference: no event h = 0) and not diverged (completed, final rho at "
        f"most {th['diverge_factor']:g} times the initial rho, final speeds at most "
        f"{th['diverge_speed']:g}); *reached*: rho < {th['rho_converged']:g} m at the end; "
        + _parked_text(th)
        + f"*stuck*: over the last {th['stuck_window']:g} s the means of rho (and the CLF, where "
        f"recorded) over the first and last quarter differ by less than "
        f"{100 * th['stuck_progress']:g} % while rho >= {th['rho_stuck']:g} m. A run that "
        "failed (error or time-out) counts as neither safe nor parked.",
        f"- **Intervals**: exact two-sided {level} Clopper–Pearson intervals, in brackets "
        "(percent).",
        f"- **Reproduce**: `{info['command']}`; one run: `cosim reference --scenario "
        f"scenarios/FILE --stop-time {info['stop_time']:g} --out OUT` (continuous) or `cosim run "
        f"--scenario scenarios/FILE --stop-time {info['stop_time']:g} --ts TS --delay-samples D "
        "--plant-steps-per-sample N --out OUT` (N = Ts / 1 ms; add `--margin-mode 1 "
        "--predict-delay` for `+margin+predict`), with `--deadlock-mode 1` for `+detour` and "
        f"`{variant_options('qp+fade')}` for `+fade`.",
        f"- **Versions**: safecosim {versions.get('safecosim') or 'unknown'}, commit "
        f"{versions.get('git_commit') or 'unknown'}; FMUs "
        f"`{info.get('fmu_versions') or 'unknown'}`.",
        f"- **Invocation**: {info['runs']} runs ({info['cached']} cached, {info['failed']} "
        f"failed), wall time of the invocation: {info['wall_time_s']:.0f} s; median wall time "
        f"per run: continuous {_seconds(info.get('median_wall_time_continuous_s'))}, sampled "
        f"{_seconds(info.get('median_wall_time_sampled_s'))}.",
        "",
        "## Results",
        "",
        "Per obstacle count and timing, the baseline `qp` first.",
        "",
        f"| obstacles | timing | variant | n | safe [{level} CI] | parked [{level} CI] | "
        f"reached [{level} CI] | stuck [{level} CI] | median t_park |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in cell_list:
        frac = " | ".join(_pct_ci(c[key], c["n"]) for key, _ in FRACTIONS)
        lines.append(
            f"| {_obstacles_label(c['obstacles'])} | {timing_label(c['Ts'], c['delay_samples'])} "
            f"| {c['variant']} | {c['n']} | {frac} | {_seconds(c['median_t_park'])} |"
        )
    lines += ["", "## Findings", "", *_findings(data, cell_list)]
    lines += _weight_table(data)
    lines += ["", "## Why parked and reached differ", "", WHY_HEADING]
    example = data.get("example")
    lines += ["", "## Typical paths", ""]
    if example is None:
        lines.append("No continuous-time rows with obstacles: no example.")
    else:
        paths = example["paths"]
        lines += [
            f"Scenario [{example['scenario'].removesuffix('.toml')}](scenarios/"
            f"{example['scenario']}), continuous time ({example['why']}): `qp` "
            + _path_outcome(paths["qp"])
            + ", `qp+detour` "
            + _path_outcome(paths["qp+detour"])
            + f", through {len(paths['qp+detour']['waypoints'])} detour waypoint(s) (diamonds, "
            "numbered in order).",
            "",
            f"![typical paths]({FIGURE_DIR}/{PATHS_FIGURE})",
        ]
    lines += [
        "",
        "## Parked, per variant and obstacle count",
        "",
        f"![fraction parked]({FIGURE_DIR}/{PARKED_FIGURE})",
        "",
        "## Runs to look at",
        "",
        "Per group, the runs that are not safe or not parked (each links its scenario file).",
        "",
    ]
    for c in cell_list:
        if not (c["unsafe"] or c["not_parked"]):
            continue
        head = (
            f"- {_obstacles_label(c['obstacles'])} obstacle(s), "
            f"{timing_label(c['Ts'], c['delay_samples'])}, `{c['variant']}`"
        )
        lines.append(
            f"{head}: not safe ({len(c['unsafe'])}): {_files(c['unsafe'])}; not parked "
            f"({len(c['not_parked'])}): {_files(c['not_parked'])}"
        )
    if data["failed"]:
        lines += ["", "Failed runs (no metrics; counted as not safe and not parked):", ""]
        for f in data["failed"]:
            lines.append(
                f"- {Path(f['scenario']).name}, {timing_label(*timing_key(f))}, "
                f"`{row_variant(f)}`: {f.get('error')}"
            )
    return "\n".join(lines) + "\n"


def _path_outcome(path: dict[str, Any]) -> str:
    state = "parks" if path["parked"] else ("is stuck" if path["stuck"] else "does not park")
    return f"{state} (final rho {path['final_rho']:.3g} m)"


def _findings(data: dict[str, Any], cell_list: Sequence[dict[str, Any]]) -> list[str]:
    """Sentences from the numbers: per group the baseline against every other variant;
    whether the sampled +detour rows equal their baseline run for run."""
    by_group: dict[tuple, list[dict[str, Any]]] = {}
    for c in cell_list:
        by_group.setdefault((c["obstacles"], c["Ts"], c["delay_samples"]), []).append(c)
    out = []
    for (k, ts, d), sel in by_group.items():
        base = next((c for c in sel if c["variant"] == BASELINE), None)
        if base is None:
            continue
        where = f"{_obstacles_label(k)} obstacle(s), {timing_label(ts, d)}"
        text = (
            f"- {where}: `qp` parks in {_pct(base['parked'], base['n'])} of {base['n']} runs, "
            f"is stuck in {_pct(base['stuck'], base['n'])} and safe in "
            f"{_pct(base['safe'], base['n'])}"
        )
        for c in sel:
            if c is base:
                continue
            change = c["parked"] - base["parked"]
            text += (
                f"; `{c['variant']}` parks in {_pct(c['parked'], c['n'])} "
                f"({'+' if change >= 0 else '−'}{abs(change)} runs), stuck "
                f"{_pct(c['stuck'], c['n'])}, safe {_pct(c['safe'], c['n'])}"
            )
        out.append(text + ".")
    out += _best(cell_list) + _goal_check(cell_list) + _heading_gap(cell_list)
    same = _identical_detour_rows(data)
    if same is not None:
        equal, total = same
        if total and equal == total:
            out.append(
                f"- All {total} sampled `+detour` runs have the metrics of their baseline run "
                "(same scenario, Ts, d, margin and predictor): the controller FMU of this "
                f"invocation did not act on `{variant_assignment('qp+detour').split()[0]}`, so "
                "the sampled `+detour` rows "
                "measure the baseline, not the remedy."
            )
        elif total:
            out.append(
                f"- {equal} of {total} sampled `+detour` runs have the metrics of their "
                "baseline run (the remedy did not switch in them)."
            )
    return out or ["- No rows."]


#: Why a run can reach the goal without its heading (prose without numbers: the numbers
#: are in the table and the findings).
WHY_HEADING = (
    "*Parked* asks for the goal pose at rest over the last second of the run, *reached* "
    "for the goal position at its end. With the paper's barrier the CBF row caps the "
    "power everywhere, far from every obstacle too (docs/theory.md, section 8.1): E dE/dt "
    "<= alpha_B for the kinetic energy E = eta^T H eta, so with H = I the robot cannot "
    "turn fast; the polar law asks for turning at every scale (section 8.2), so the "
    "position converges while the heading does not: the robot spins on the goal in "
    "continuous time, and sampled it reaches the blend into braking (docs/theory.md, "
    "section 4) with the heading unsettled, where braking freezes it. It happens with and "
    "without obstacles in the way (the control group) and with and without the remedy. The "
    "faded barrier (`+fade`) leaves the power free away from the obstacles. The remedy's "
    "own job, no run held in front of an obstacle, is measured by *stuck* and *reached*."
)
#: The issue's goal for the remedy: every run safe, at least this fraction parked.
PARK_GOAL = 0.95


def _goal_check(cell_list: Sequence[dict[str, Any]]) -> list[str]:
    """Per `+detour` row: is the goal (100 % safe, >= PARK_GOAL parked) met, and if not,
    by how much parked, and how much of the shortfall is the heading (reached, not
    parked)."""
    out = []
    for c in cell_list:
        if "+detour" not in c["variant"]:
            continue
        n, where = (
            c["n"],
            f"{_obstacles_label(c['obstacles'])} obstacle(s), "
            + timing_label(c["Ts"], c["delay_samples"]),
        )
        safe_ok, park_ok = c["safe"] == n, c["parked"] >= PARK_GOAL * n
        verdict = "met" if safe_ok and park_ok else "not met"
        text = (
            f"- Goal (all safe, ≥ {100 * PARK_GOAL:g} % parked), `{c['variant']}`, {where}: "
            f"**{verdict}**: safe {c['safe']}/{n}, parked {c['parked']}/{n}"
        )
        if not park_ok:
            text += (
                f", reached {c['reached']}/{n} (so {c['reached'] - c['parked']} runs reach the "
                "goal but not its heading), stuck "
                f"{c['stuck']}/{n}"
            )
        out.append(text + ".")
    return out


def _best(cell_list: Sequence[dict[str, Any]]) -> list[str]:
    """Per obstacle count and timing: the variant that parks most among those safe in
    every run, and whether it meets the goal (100 % safe, >= PARK_GOAL parked)."""
    by_group: dict[tuple, list[dict[str, Any]]] = {}
    for c in cell_list:
        by_group.setdefault((c["obstacles"], c["Ts"], c["delay_samples"]), []).append(c)
    out = []
    for (k, ts, d), sel in by_group.items():
        safe = [c for c in sel if c["safe"] == c["n"]]
        where = f"{_obstacles_label(k)} obstacle(s), {timing_label(ts, d)}"
        if not safe:
            out.append(f"- Best variant, {where}: none is safe in every run.")
            continue
        best = max(safe, key=lambda c: (c["parked"] / c["n"], -sel.index(c)))
        met = best["parked"] >= PARK_GOAL * best["n"]
        out.append(
            f"- Best variant, {where}: `{best['variant']}` parks in "
            f"{best['parked']}/{best['n']} ({_pct_ci(best['parked'], best['n'])}), safe in "
            f"every run: the goal (≥ {100 * PARK_GOAL:g} % parked, all safe) is "
            f"**{'met' if met else 'not met'}**."
        )
    return out


def _heading_gap(cell_list: Sequence[dict[str, Any]]) -> list[str]:
    """Per timing: the runs that reach the goal position but end with |theta| above the
    parking threshold, over every variant and obstacle count."""
    by_timing: dict[tuple, list[int]] = {}
    for c in cell_list:
        gap = by_timing.setdefault((c["Ts"], c["delay_samples"]), [0, 0])
        gap[0] += c["reached"] - c["parked"]
        gap[1] += c["reached"]
    if not by_timing:
        return []
    timings = sorted(by_timing)
    parts = [
        f"{timing_label(ts, d)}: {by_timing[ts, d][0]} of {by_timing[ts, d][1]}"
        for ts, d in timings
    ]
    rate = [by_timing[t][0] / max(1, by_timing[t][1]) for t in timings]
    facts = []
    if timings[0][0] == 0.0 and by_timing[timings[0]][0] == 0:
        facts.append("none in continuous time")
    sampled = [r for t, r in zip(timings, rate, strict=True) if t[0] > 0.0]
    if len(sampled) > 1 and all(a <= b for a, b in zip(sampled, sampled[1:], strict=False)):
        facts.append("more at the longer sample period")
    return [
        "- Heading at the goal: of the runs that reach rho < the parking threshold (all "
        "variants and obstacle counts), those that end with |theta| above it: "
        + "; ".join(parts)
        + (f" ({', '.join(facts)})" if facts else "")
        + ". See 'Why parked and reached differ' below."
    ]


def _identical_detour_rows(data: dict[str, Any]) -> tuple[int, int] | None:
    keys = ("min_h", "final_rho", "final_theta", "t_park")

    def ident(r: dict[str, Any]) -> tuple:
        return Path(r["scenario"]).name, r["Ts"], r["delay_samples"], without_detour(r)

    def without_detour(r: dict[str, Any]) -> str:
        return row_variant(r).replace("+detour", "")

    sampled = [r for r in data["rows"] if r["Ts"] > 0.0]
    base = {ident(r): r for r in sampled if "+detour" not in row_variant(r)}
    pairs = [(r, base.get(ident(r))) for r in sampled if "+detour" in row_variant(r)]
    pairs = [(r, b) for r, b in pairs if b is not None]
    if not pairs:
        return None
    equal = sum(all(r.get(k) == b.get(k) for k in keys) for r, b in pairs)
    return equal, len(pairs)


# -- figures ----------------------------------------------------------------------------
def paths_figure(example: dict[str, Any]) -> Figure:
    """Both continuous-time paths over the obstacles (``plots.path_figure``: equal aspect,
    start, end, goal), with the detour waypoints numbered."""
    params = scenario_from_dict(example["document"], example["scenario"]).params
    traces = []
    for label, p in example["paths"].items():
        n = len(p["t"])
        states = np.zeros((n, 5))
        states[:, 0], states[:, 1] = p["x"], p["y"]
        h = np.asarray(params.h(states[:, 0], states[:, 1]), dtype=float)
        traces.append(Trace(label, np.asarray(p["t"]), states, np.zeros((n, 2)), h))
    fig = path_figure(
        traces, params, f"{example['scenario'].removesuffix('.toml')}: continuous time"
    )
    ax = fig.axes[0]
    labels = list(example["paths"])
    for i, label in enumerate(labels):
        for j, (x, y, _) in enumerate(example["paths"][label]["waypoints"], start=1):
            ax.plot(x, y, "D", color=color(i), ms=6, mec="k")
            ax.annotate(str(j), (x, y), textcoords="offset points", xytext=(4, 4), fontsize=8)
    legend = ax.get_legend()
    handles = list(legend.legend_handles) if legend is not None else []
    if any(p["waypoints"] for p in example["paths"].values()):
        handles.append(
            Line2D([], [], color="k", marker="D", ls="none", mfc="w", label="detour waypoint")
        )
    ax.legend(handles=handles, loc="best", fontsize="small")
    return fig


def parked_figure(cell_list: Sequence[dict[str, Any]]) -> Figure:
    """% parked per variant (bars) and obstacle count (groups), one panel per timing, with
    the Clopper–Pearson intervals as error bars; % reached (the position without the
    heading) as a black bar on top of each."""
    timings = list(dict.fromkeys((c["Ts"], c["delay_samples"]) for c in cell_list))
    timings.sort()
    counts = sorted({c["obstacles"] for c in cell_list})
    variants = list(dict.fromkeys(c["variant"] for c in cell_list))
    fig = Figure(figsize=(max(5.0, 4.2 * len(timings)), 3.8), layout="constrained")
    axes = fig.subplots(1, max(1, len(timings)), squeeze=False, sharey=True)[0]
    width = 0.8 / max(1, len(variants))
    for ax, (ts, d) in zip(axes, timings, strict=False):
        for j, v in enumerate(variants):
            xs, ys, err, reached = [], [], [[], []], []
            for i, k in enumerate(counts):
                c = next(
                    (
                        c
                        for c in cell_list
                        if (c["Ts"], c["delay_samples"], c["obstacles"], c["variant"])
                        == (ts, d, k, v)
                    ),
                    None,
                )
                if c is None:
                    continue
                p = c["parked"] / c["n"]
                lo, hi = clopper_pearson(c["parked"], c["n"])
                xs.append(i + (j - (len(variants) - 1) / 2) * width)
                ys.append(100 * p)
                reached.append(100 * c["reached"] / c["n"])
                err[0].append(100 * (p - lo))
                err[1].append(100 * (hi - p))
            if xs:
                ax.bar(
                    xs,
                    ys,
                    width,
                    yerr=err,
                    capsize=2,
                    color=color(j),
                    label=v,
                    error_kw={"elinewidth": 0.8, "ecolor": "0.3"},
                )
                ax.scatter(xs, reached, marker="_", s=120, color="black", zorder=3)
        ax.set_xticks(range(len(counts)), [_obstacles_label(k) for k in counts])
        ax.set_xlim(-0.5, len(counts) - 0.5)
        ax.set_xlabel("obstacles in the way")
        ax.set_title(timing_label(ts, d), fontsize="medium")
        ax.set_ylim(0, 105)
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].set_ylabel(f"parked (%), {100 * LEVEL:g} % interval")
    handles, labels = axes[0].get_legend_handles_labels()
    for ax in axes[1:]:  # every variant once, also those only in later panels
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    handles.append(Line2D([], [], color="black", marker="_", linestyle="none", markersize=12))
    labels.append("reached (rho < threshold, any heading)")
    fig.legend(
        handles, labels, loc="outside lower center", ncols=min(5, len(labels)), fontsize="small"
    )
    return fig


def write_figures(out_dir: str | os.PathLike, data: dict[str, Any]) -> list[Path]:
    """``DIR/figures/goal_paths.png`` (if there is an example) and ``goal_parked.png``."""
    folder = Path(out_dir) / FIGURE_DIR
    folder.mkdir(parents=True, exist_ok=True)
    figures = [(PARKED_FIGURE, parked_figure(cells(data)))]
    if data.get("example") is not None:
        figures.insert(0, (PATHS_FIGURE, paths_figure(data["example"])))
    paths = []
    for name, fig in figures:
        path = folder / name
        with atomic_writer(path, "wb") as f:
            fig.savefig(f, format="png", dpi=DPI)
        paths.append(path)
    return paths


def write_page(out_dir: str | os.PathLike) -> Path:
    """The figures and ``DIR/goal-reaching.md`` from ``DIR/goal_benchmark.json``."""
    out = Path(out_dir)
    data = json.loads(data_path(out).read_text(encoding="utf-8"))
    write_figures(out, data)
    page = out / PAGE
    with atomic_writer(page) as f:
        f.write(render(data))
    return page


def command_line(argv: Sequence[str]) -> str:
    """The command as typed (shell-quoted)."""
    return " ".join(shlex.quote(a) for a in argv)
