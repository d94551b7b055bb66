"""The prose of docs/sample-rate-study.md, filled in from the study's stored data.

Every number in the page comes from the data (the sweep's rows and the invocation's
``info``, stored in ``docs/sample-rate-study.json``); the sentences that interpret them
are chosen by the numbers (e.g. "safe at every Ts of the grid" versus "first unsafe at").
Nothing about the machine the study ran on is typed in.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cosim.experiments.metrics import RHO_STUCK, STUCK_PROGRESS, STUCK_WINDOW
from cosim.reports.study_rows import (
    STUDY_DELAYS,
    STUDY_TS,
    VARIANTS,
    Row,
    findings_table,
    largest_converging_ts,
    largest_safe_ts,
    ms,
    num,
    reference,
    runs_table,
    series,
    variant,
)
from fmu_controller.settings import variant_assignment
from fmu_controller.vocabulary import EXAMPLES as PAPER
from fmu_controller.vocabulary import MODES

#: How the page names the co-simulation engine recorded in its data.
ENGINES = {
    "fmpy": "the fmpy master, `docs/usage.md`",
    "native": "the native batch master, `cosim/engine/native`, whose rows equal the fmpy "
    "master's (`tests/test_native.py`)",
}
EXAMPLES = {
    "example1": "Example 1 (stay in h = 1 + x − 8y² > 0, the region right of a parabola)",
    "example2": "Example 2 (parking around the obstacle x > 1 + 8y², h = 1 − x + 8y²)",
    "example2_limits": "Example 2 with the input limits |u1| ≤ 50 m/s², |u2| ≤ 50 rad/s² "
    "(`cosim/scenarios/example2_limits.toml`, `docs/theory.md` §6)",
    "blocked": "One keep-out ellipse across the way to the goal, the paper's QP and the "
    "deadlock remedy `qp+detour` (`cosim/scenarios/blocked.toml`, `docs/theory.md` §7)",
}
#: The scenario of the deadlock remedy (``qp`` against ``qp+detour``).
BLOCKED = "blocked"
REMEDY = "qp+detour"


def scenario_order(keys) -> list[str]:
    """Scenario keys in the page's order: those of ``EXAMPLES`` first, then the others."""
    present = set(keys)
    return [k for k in EXAMPLES if k in present] + sorted(present - set(EXAMPLES))


NONE = "none of the grid"  # a limit no Ts of the grid reaches


def _sentence(rows, scenario, ctl) -> str:
    """One plain sentence per delay of the rows: where safety and parking are lost."""
    parts = []
    for d in sorted({r["delay_samples"] for r in series(rows, scenario, ctl)}):
        safe, unsafe = largest_safe_ts(rows, scenario, ctl, d)
        conv = largest_converging_ts(rows, scenario, ctl, d)
        if unsafe is None:
            s = f"d = {d}: safe at every Ts up to {ms(safe, NONE)}"
        elif safe is None:
            s = f"d = {d}: unsafe already at {ms(unsafe, NONE)}"
        else:
            s = f"d = {d}: safe up to {ms(safe, NONE)}, unsafe from {ms(unsafe, NONE)}"
        s += (
            f"; parks (ρ < 10⁻³ at the stop time) up to {ms(conv, NONE)}"
            if conv
            else "; never parks"
        )
        parts.append(s)
    return "; ".join(parts) + "."


def _limit(rows, scenario: str, ctl: str, d: int) -> str:
    """Largest Ts of the grid up to which every run was safe, as text."""
    safe, unsafe = largest_safe_ts(rows, scenario, ctl, d)
    if unsafe is None:
        return f"every Ts of the grid (≤ {ms(safe, NONE)})"
    return (
        f"{ms(safe, NONE)} (unsafe from {ms(unsafe, NONE)})"
        if safe
        else f"no Ts (unsafe from {ms(unsafe, NONE)})"
    )


def _ref_min_h(rows, scenario: str) -> str:
    ref = reference(rows, scenario, "qp")
    return "n/a" if ref is None else f"{num(ref['min_h']):.3g}"


def _compare(rows, ctl: str, delays) -> str:
    """'example1, d = 1: safe up to A with qp, B with <ctl>; ...'"""
    parts = []
    for scenario in EXAMPLES:
        for d in delays:
            if not series(rows, scenario, ctl, d):
                continue
            a, _ = largest_safe_ts(rows, scenario, "qp", d)
            b, _ = largest_safe_ts(rows, scenario, ctl, d)
            verdict = "better" if (b or 0) > (a or 0) else "the same" if b == a else "worse"
            parts.append(
                f"{scenario}, d = {d}: safe up to {ms(a, NONE)} with `qp`, {ms(b, NONE)} with "
                f"`{ctl}` ({verdict})"
            )
    return "; ".join(parts)


def _order(rows, scenario, ctl) -> str:
    """Observed order of |min h(Ts) - min h(reference)| for the undelayed runs."""
    ref = reference(rows, scenario, ctl)
    sel = [r for r in series(rows, scenario, ctl, 0) if r["Ts"] <= 5e-3]
    if ref is None or len(sel) < 3:
        return "n/a"
    ts = np.array([r["Ts"] for r in sel])
    err = np.array([abs(num(r["min_h"]) - num(ref["min_h"])) for r in sel])
    if np.any(err <= 0) or not np.all(np.isfinite(err)):
        return "n/a"
    return f"{np.polyfit(np.log(ts), np.log(err), 1)[0]:.2f}"


def _cost_table(rows) -> str:
    lines = [
        "| example | variant | d | largest safe Ts | runs parked | stuck (no progress) | "
        "median time to ρ < 0.01 | median max\\|u1\\| |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for scenario in scenario_order(r["scenario"] for r in rows):
        for ctl in (v for v in VARIANTS[2:] if series(rows, scenario, v)):
            for d in STUDY_DELAYS:
                sel = series(rows, scenario, ctl, d)
                if not sel:
                    continue
                safe, _ = largest_safe_ts(rows, scenario, ctl, d)
                parked = sum(bool(r["converged"]) for r in sel)
                stuck = sum(bool(r.get("stuck")) for r in sel)
                t = [r["t_rho_001"] for r in sel if r["t_rho_001"] is not None]
                t_median = f"{np.median(t):.2f} s" if t else "—"
                u = [num(r["max_abs_u1"]) for r in sel]
                lines.append(
                    f"| {scenario} | {ctl} | {d} | {ms(safe, NONE)} | {parked}/{len(sel)} | "
                    f"{stuck}/{len(sel)} | {t_median} | {np.median(u):.3g} |"
                )
    return "\n".join(lines)


def _yes(flag: Any) -> str:
    return "yes" if flag else "no"


def _reference_table(rows, labels: Mapping[str, str] | None = None) -> str:
    """The continuous-time references (Ts = 0), by scenario (page order) and variant;
    ``labels``: how to name a scenario key (default: the key)."""
    lines = [
        "| example | variant | min h | violated | parks | t(ρ < 0.01) | final ρ | stuck |",
        "|---|---|---|---|---|---|---|---|",
    ]
    refs = [r for r in rows if r["Ts"] == 0.0]
    rank = {k: i for i, k in enumerate(scenario_order(r["scenario"] for r in refs))}
    known = {v: i for i, v in enumerate(VARIANTS)}
    for r in sorted(
        refs, key=lambda r: (rank[r["scenario"]], known.get(variant(r), len(known)), variant(r))
    ):
        t = "—" if r["t_rho_001"] is None else f"{r['t_rho_001']:.2f} s"
        lines.append(
            f"| {(labels or {}).get(r['scenario'], r['scenario'])} | {variant(r)} "
            f"| {num(r['min_h']):.3g} | {_yes(r['violated'])} "
            f"| {_yes(r['converged'])} | {t} | {_rho(r.get('final_rho'))} "
            f"| {_yes(r.get('stuck'))} |"
        )
    return "\n".join(lines)


def _rho(value: Any) -> str:
    """A distance ρ (m) for the page: 3 significant digits, scientific below 0.01."""
    if value is None or not math.isfinite(num(value)):
        return "—"
    v = num(value)
    return f"{v:.1e} m" if abs(v) < 0.01 else f"{v:.3g} m"


def _parks_up_to(rows, scenario: str, ctl: str, d: int) -> str:
    conv = largest_converging_ts(rows, scenario, ctl, d)
    return f"parks at every Ts up to {ms(conv)}" if conv else "parks at no Ts of the grid"


def _remedy(rows) -> list[str]:
    """The paragraph on the deadlock remedy: ``qp`` against ``qp+detour`` in ``blocked``,
    in continuous time and per delay, every number from the rows."""
    if not (series(rows, BLOCKED, "qp") and series(rows, BLOCKED, REMEDY)):
        return []

    def ref_text(ctl: str) -> str:
        ref = reference(rows, BLOCKED, ctl)
        if ref is None:
            return f"`{ctl}`: no reference"
        state = (
            f"parks (ρ < 0.01 at {ref['t_rho_001']:.2f} s)"
            if ref["converged"] and ref["t_rho_001"] is not None
            else "parks"
            if ref["converged"]
            else f"ends at ρ = {_rho(ref.get('final_rho'))}"
            + (", stuck" if ref.get("stuck") else "")
        )
        safety = "violated" if ref["violated"] else "safe"
        return f"`{ctl}` {state}, min h {num(ref['min_h']):.3g} ({safety})"

    per_delay = []  # "**d = 0**: ..." per delay
    shorter = False
    for d in STUDY_DELAYS:
        qp, det = series(rows, BLOCKED, "qp", d), series(rows, BLOCKED, REMEDY, d)
        if not (qp and det):
            continue

        def counts(sel, ctl):
            parked = [r for r in sel if r["converged"]]
            safe = sum(not r["violated"] for r in parked)
            stuck = sum(bool(r.get("stuck")) for r in sel)
            note = f" ({safe} of them safe)" if parked else ""
            return (
                f"`{ctl}` parks in {len(parked)}/{len(sel)} runs{note}, stuck in {stuck}/{len(sel)}"
            )

        a, _ = largest_safe_ts(rows, BLOCKED, "qp", d)
        b, _ = largest_safe_ts(rows, BLOCKED, REMEDY, d)
        shorter = shorter or (b or 0) < (a or 0)
        safety = (
            f"safe up to {ms(a, NONE)} with both"
            if a == b
            else f"safe up to {ms(a, NONE)} with `qp`, {ms(b, NONE)} with `{REMEDY}`"
        )
        per_delay.append(
            f"**d = {d}**: {counts(qp, 'qp')}; {counts(det, REMEDY)}, and "
            f"{_parks_up_to(rows, BLOCKED, REMEDY, d)}; {safety}"
        )
    why = (
        " Where the remedy is safe up to a shorter Ts than `qp`, it is moving past the "
        "ellipse where the paper's QP has come to rest in front of it, and the "
        "inter-sample drift of F2 (§5) grows with the speed."
        if shorter
        else ""
    )
    return [
        "### The deadlock remedy: `qp+detour`",
        "",
        "In `blocked` one keep-out ellipse lies across the way from the start to the goal. "
        "The paper's QP puts safety before stability: where the CLF row asks the robot to "
        "move into the ellipse the CBF row forbids it, the relaxation absorbs the CLF row, "
        "and the robot creeps to the boundary and stays there (an undesirable equilibrium "
        f"of the CLF–CBF QP, `docs/theory.md` §7.1). The remedy (`{variant_assignment(REMEDY)}`, "
        "§7.2) takes the CLF about a hybrid target — the goal, or a detour waypoint beside "
        "the ellipse — with hysteresis; the CBF rows are the paper's, unchanged, so "
        "safety is the QP's as before.",
        "",
        f"- **Continuous time** (Ts = 0): {'; '.join(ref_text(c) for c in ('qp', REMEDY))}.",
        *(f"- {p}." for p in per_delay),
        "",
        "`stuck` counts the runs without progress at the end (held in front of the "
        "ellipse, or chattering); a run may also park after crossing the ellipse (h ≤ 0), "
        f"which is why the safe ones are counted.{why} The time to park and the effort are "
        "in the cost table above. For the paper's two examples (no keep-out ellipse) "
        f"`{variant_assignment(REMEDY)}` is the paper's controller exactly "
        "(`tests/test_detour.py`), "
        "so they are not run again.",
        "",
    ]


def _total_run_time(rows: Sequence[Row]) -> float:
    return float(sum(num(r.get("wall_time_s")) for r in rows if r.get("wall_time_s")))


def _invocation(rows: Sequence[Row], info: Mapping[str, Any]) -> str:
    """What the stored ``info`` says about the invocation: runs, cache, wall times."""
    n = info.get("runs", len(rows))
    workers = f" (worker processes: {info['jobs']})" if info.get("jobs") else ""
    return (
        f"{n} runs, {info.get('computed', n)} of them computed by this invocation (the rest "
        f"came from the cache); wall time of the invocation: "
        f"{info.get('wall_time_s', math.nan):.0f} s{workers}; the runs' own wall times add "
        f"up to {_total_run_time(rows):.0f} s."
    )


def render_data(data: Mapping[str, Any]) -> str:
    """The page from its stored data: ``{"rows": [...], "figures": {...}, "info": {...}}``."""
    return render(data["rows"], data["figures"], data["info"])


def render(rows: Sequence[Row], figures: Mapping[str, str], info: Mapping[str, Any]) -> str:
    """The page (Markdown) from the study's rows, its figures (name: relative path) and
    ``info`` about the invocation (``runs``, ``computed``, ``jobs``, ``wall_time_s``)."""
    ts_list = ", ".join(f"{t * 1e3:g}" for t in STUDY_TS)
    out = [
        "# Sample-rate study: what sampling and delay do to the paper's safety guarantee",
        "",
        "Generated by `cosim study` from its sweep (one row per run); every number below "
        "is measured, none is typed in. The rows and the facts about the invocation the "
        "page is rendered from are stored next to it (`docs/sample-rate-study.json`). "
        "Re-run the study with `cosim study --doc docs/sample-rate-study.md` (finished "
        "runs are cached in `out/study/cache`); re-render this page from the stored data "
        "alone with `cosim study --render-only --doc docs/sample-rate-study.md`.",
        "",
        "## What was run",
        "",
        f"- Both examples of the paper × the three controllers × Ts ∈ {{{ts_list}}} ms × "
        f"computation delay d ∈ {{{', '.join(map(str, STUDY_DELAYS))}}} samples, co-simulated "
        "as `SafetyController.fmu` against `ForceUnicycle.fmu` ("
        + ENGINES[info.get("engine", "fmpy")]
        + "), from the paper's initial states, with the scenario stop times.",
        "- The robust variants of the QP (`docs/theory.md` §5): the sampled-data margin "
        "(`qp+margin`, every d), the delay predictor (`qp+predict`, d ≥ 1) and both.",
        "- The QP of Example 2 with input limits |u1|, |u2| ≤ 50 over the same Ts × d "
        "(`example2_limits`; the relaxation of `docs/theory.md` §6 where the limits leave "
        "the CBF row no room).",
        "- The paper's QP and the deadlock remedy "
        f"(`qp+detour`: `{variant_assignment('qp+detour')}`, "
        "`docs/theory.md` §7) over the same Ts × d in `blocked`, one keep-out ellipse across "
        "the way to the goal (`cosim/scenarios/blocked.toml`).",
        "- The continuous-time reference of each example and controller, and of "
        "`qp+detour` in `blocked` (Ts = 0: `cosim.experiments.reference`, solve_ivp at "
        "rtol = atol = 1e-10; the remedy's guards are events of the integration).",
        "- The plant is observed on a grid finer than Ts (h = Ts/N, N ≥ 4, h ≤ 1 ms), so "
        "**min h is the minimum between samples too**; `violated` means h ≤ 0 somewhere on "
        "that grid. `parks` means ρ < 10⁻³ at the stop time; `stuck` means no progress "
        f"over the last {STUCK_WINDOW:g} s with ρ ≥ {RHO_STUCK:g} (the means of ρ over the "
        f"first and last quarter of that window within {STUCK_PROGRESS:.0%}, and the CLF "
        f"not {STUCK_PROGRESS:.0%} lower: `cosim.experiments.metrics.stuck`; a sampled QP "
        "chattering in front of the obstacle is stuck although never at rest).",
        f"- {_invocation(rows, info)}",
        "",
        "## Findings",
        "",
    ]
    for scenario, title in EXAMPLES.items():
        if not any(r["scenario"] == scenario for r in rows):
            continue
        out += [f"**{title}.**", ""]
        for ctl in VARIANTS:
            if series(rows, scenario, ctl):
                out.append(f"- `{ctl}` — {_sentence(rows, scenario, ctl)}")
        out.append("")
    out += [
        "Summary of the limits (largest Ts of the grid up to which every run was safe; "
        "largest Ts up to which every run parked):",
        "",
        findings_table(rows, order=scenario_order(r["scenario"] for r in rows)),
        "",
        "### Why, in the paper's terms",
        "",
        "- **The guarantee is a continuous-time one.** Proposition 5 needs the CBF "
        "condition F2 = Ḃ − α_B(1/B) ≤ 0 at every instant. The sampled controller imposes "
        "it at the sample instants only; over the hold the input is frozen while x, y, θ, "
        "v, ω move, so F2 drifts. The drift grows with Ts (it is first order in Ts: the "
        "observed order of |min h(Ts) − min h(continuous)| is given below), and safety "
        "is lost when the drift over one hold exceeds the slack the QP left — which is "
        "zero whenever the CBF constraint is active.",
        "- **Where the CBF constraint is active matters.** In Example 1 the robot starts "
        "far inside the safe set and the QP keeps it there with room to spare (its min h "
        f"is {_ref_min_h(rows, 'example1')}, in continuous time), and without delay the "
        f"sampled QP stays safe up to {_limit(rows, 'example1', 'qp', 0)}. In Example 2 "
        "the QP drives along the obstacle with the CBF constraint active "
        f"(`docs/examples.md`; continuous-time min h {_ref_min_h(rows, 'example2')}): the "
        "inter-sample drift goes straight into h, and the sampled QP stays safe only up "
        f"to {_limit(rows, 'example2', 'qp', 0)}.",
        "- **A delay is worse than a long hold.** With d > 0 the QP solves for the state "
        "d·Ts ago; near the boundary the input then pushes the robot the wrong way for d "
        "samples. The reciprocal CBF reacts with large inputs as h → 0 (B ~ 1/h), which "
        "with delay overshoots — hence the blow-ups (min h ≪ 0) at larger Ts·d.",
        "- **The nominal and PMN controllers ignore the safe set** (they violate it in "
        "continuous time in Example 1, and PMN in Example 2); sampling changes their "
        "min h little, and they park until the delay makes the polar-coordinate loop "
        "unstable (large Ts·d).",
        "- **Parking is lost with safety** for the QP, and with the delay d·Ts for all "
        "three: the strict Lyapunov function decreases only as fast as the sampled "
        "control lets it, and a delay of a few times the fastest closed-loop time "
        "constant (1/k_z, 1/k_ω) destabilizes the tracking loop.",
        "",
        "Observed convergence order of min h to the continuous-time value as Ts → 0 "
        "(fit over Ts ≤ 5 ms, d = 0): "
        + ", ".join(f"{sc} {ctl}: {_order(rows, sc, ctl)}" for sc in PAPER for ctl in MODES)
        + ".",
        "",
        "### The robust variants: what they buy and what they cost",
        "",
        _cost_table(rows),
        "",
        "- The **margin** (`qp+margin`) tightens the CBF constraint by a certified bound "
        "of F2's drift over one hold; where it is met at every sample, F2 ≤ 0 holds at all "
        "times and the paper's argument applies again. Measured, without delay: "
        + _compare(rows, "qp+margin", [0])
        + ". It does not model a delay: with d > 0, "
        + _compare(rows, "qp+margin", [1, 2])
        + ". Where h may reach 0 within one hold "
        "whatever the input (long Ts near the boundary) it cannot be met, and the "
        "controller falls back to the plain QP (`margin_ok = false`). Its price is in "
        "the cost table: time to park and max |u1| against `qp`.",
        "- The **predictor** (`qp+predict`) evaluates the QP at the predicted state "
        "x̂(t_{k+d}); with the exact plant model the delayed loop becomes the undelayed "
        "one shifted by d samples, except that nothing acts during the first d samples. "
        "Measured: "
        + _compare(rows, "qp+predict", [1, 2])
        + "; with the margin too: "
        + _compare(rows, "qp+margin+predict", [1, 2])
        + ". For reference, the undelayed "
        f"limits are {_limit(rows, 'example1', 'qp', 0)} (`qp`) and "
        f"{_limit(rows, 'example1', 'qp+margin', 0)} (`qp+margin`) in Example 1, "
        f"{_limit(rows, 'example2', 'qp', 0)} and {_limit(rows, 'example2', 'qp+margin', 0)} "
        "in Example 2.",
        "",
        *_remedy(rows),
        "### Continuous-time reference",
        "",
        _reference_table(rows),
        "",
        "## Runs",
        "",
        "Each cell: min h (✗: violated) / time to ρ < 0.01 (— : never).",
        "",
    ]
    for scenario in EXAMPLES:
        for ctl in VARIANTS:
            if series(rows, scenario, ctl):
                out += [f"**{scenario}, `{ctl}`**", "", runs_table(rows, scenario, ctl), ""]
    out += ["## Figures", ""]
    for name, path in figures.items():
        out += [f"![{name}]({path})", ""]
    return "\n".join(out) + "\n"


def scenario_title(scenario: str, description: str = "") -> str:
    """The paper's title of an example (``EXAMPLES``), else the scenario and its
    description."""
    if scenario in EXAMPLES:
        return EXAMPLES[scenario]
    return f"`{scenario}`" + (f" ({description})" if description else "")


def render_sweep(
    rows: Sequence[Row], figures: Mapping[str, str], scenarios: Mapping[str, Mapping[str, str]]
) -> str:
    """The study page of any sweep (``cosim study --scenario``, ``cosim report``): what was
    run, the findings per scenario and variant, the safety and parking limits, the runs
    and the figures, all computed from the rows.

    Parameters
    ----------
    rows : sequence of dict
        The sweep's rows.
    figures : mapping
        Figure name to its path relative to the page.
    scenarios : mapping
        Scenario key (as in the rows) to ``{"name", "description"}``.
    """
    sampled = [r for r in rows if r["Ts"] > 0]
    keys = sorted({r["scenario"] for r in rows})
    engines = sorted({r.get("engine", "fmpy") for r in rows})
    ts = sorted({r["Ts"] for r in sampled})
    ds = sorted({r["delay_samples"] for r in sampled})
    names = ", ".join(f"`{scenarios.get(k, {}).get('name', k)}`" for k in keys)
    refs = [r for r in rows if r["Ts"] == 0.0]
    out = [
        f"# Sample-rate study: {names}",
        "",
        "Generated from the sweep's rows (`sweep.json` next to this page; `cosim report "
        "DIR` renders this page again from it); every number below is measured.",
        "",
        "## What was run",
        "",
        f"- {len(rows)} runs ({len(refs)} continuous-time references, Ts = 0) on "
        + ", ".join(engines)
        + f"; Ts ∈ {{{', '.join(f'{t * 1e3:g}' for t in ts)}}} ms × computation delay d ∈ "
        f"{{{', '.join(map(str, ds))}}} samples; failed or incomplete runs: "
        f"{sum(not r.get('complete', True) for r in rows)}.",
        "- `violated` means h ≤ 0 somewhere on the plant grid (finer than Ts), `parks` "
        f"ρ < 10⁻³ at the stop time, `stuck` no progress over the last {STUCK_WINDOW:g} s "
        "(`cosim.experiments.metrics.stuck`).",
        "",
        "## Findings",
        "",
    ]
    for key in keys:
        title = scenario_title(
            scenarios.get(key, {}).get("name", key), scenarios.get(key, {}).get("description", "")
        )
        out += [f"**{title}.**", ""]
        for ctl in (v for v in VARIANTS if series(rows, key, v)):
            stuck = sum(bool(r.get("stuck")) for r in series(rows, key, ctl))
            note = f" Stuck in {stuck} of {len(series(rows, key, ctl))} runs." if stuck else ""
            out.append(f"- `{ctl}` — {_sentence(rows, key, ctl)}{note}")
        out.append("")
    out += [
        "## Safety and parking limits",
        "",
        "Largest Ts of the grid up to which every run was safe; first unsafe Ts; largest Ts "
        "up to which every run parked.",
        "",
        findings_table(rows, {k: scenarios.get(k, {}).get("name", k) for k in keys}),
        "",
    ]
    if refs:
        names = {k: scenarios.get(k, {}).get("name", k) for k in keys}
        out += ["### Continuous-time reference", "", _reference_table(rows, names), ""]
    out += ["## Runs", "", "Each cell: min h (✗: violated) / time to ρ < 0.01 (— : never).", ""]
    for key in keys:
        for ctl in (v for v in VARIANTS if series(rows, key, v)):
            name = scenarios.get(key, {}).get("name", key)
            out += [f"**{name}, `{ctl}`**", "", runs_table(rows, key, ctl), ""]
    out += ["## Figures", ""]
    for name, path in figures.items():
        out += [f"![{name}]({path})", ""]
    return "\n".join(out) + "\n"
