"""``cosim demo``: both paper examples, three controllers, sampled vs continuous, and the
deadlock remedy; report.md.

The demo builds the FMUs if needed, computes the continuous-time reference of every
(example, controller) pair (``cosim.experiments.reference``, in worker processes), co-simulates the
controller FMU against the plant FMU at a few sample periods (plant observed every
``DEMO_STEP`` = 1 ms, i.e. between samples), does the same for the paper's QP and the
deadlock remedy (``qp+detour``, docs/theory.md section 7) in the ``blocked`` scenario,
and writes into the output directory::

    report.md                       the page a newcomer reads
    summary.json                    every summary (reference and co-simulation)
    figures/<example>_<controller>_{path,polar,h,u,states,qp}.png
    figures/blocked_path.png        both variants' paths, the remedy's waypoints marked
    figures/blocked_<variant>_{path,polar,h,u,states,qp}.png
    runs/<example>/<controller>/Ts_<ms>ms/{result.csv,summary.json}
    runs/blocked/<variant>/Ts_<ms>ms/{result.csv,summary.json}
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.engine.results import atomic_writer, write_json
from cosim.experiments.demo_defaults import DEMO_STEP, REMEDY_SCENARIO, REMEDY_VARIANTS
from cosim.experiments.metrics import RHO_CONVERGED, STUCK_WINDOW, THETA_PARKED
from cosim.experiments.records import Record, load_record, run_name
from fmu_controller.settings import variant_assignment, variant_of
from fmu_controller.vocabulary import EXAMPLES
from fmu_controller.vocabulary import MODES as CONTROLLERS

# matplotlib (~0.6 s), fmpy (the runs, the FMUs) and multiprocessing are imported where
# they are used.
if TYPE_CHECKING:
    from matplotlib.figure import Figure


TABLE_KEYS = (
    "min_h",
    "t_violation",
    "converged",
    "final_rho",
    "t_rho_001",
    "max_abs_u1",
    "max_abs_u2",
)


def _waypoints(detour: Any, target_x: Any, target_y: Any) -> list[list[float]]:
    """The detour waypoints a run steered to, in order: the targets while ``detour``."""
    on = np.asarray(detour, dtype=float) > 0.5
    xy = np.column_stack([np.asarray(target_x, float), np.asarray(target_y, float)])[on]
    points: list[list[float]] = []
    for p in xy:
        if np.all(np.isfinite(p)) and (not points or np.hypot(*(p - points[-1])) > 1e-9):
            points.append([float(p[0]), float(p[1])])
    return points


def cosim_waypoints(run: Record) -> list[list[float]]:
    """The waypoints of a co-simulation (the controller outputs ``detour``, ``target_*``)."""
    names = [f"controller.{k}" for k in ("detour", "target_x", "target_y")]
    if not all(n in run.cosim.names for n in names):
        return []
    return _waypoints(*(run.cosim[n] for n in names))


def _reference(record_dir: Path, row: dict[str, Any], failed: dict[str, str]) -> tuple:
    """(summary, trace, waypoints) of a recorded reference, or of its failure."""
    from cosim.reports.plots import Trace

    name = run_name(row)
    if name in failed:
        return {"error": failed[name], "complete": False}, None, []
    rec = load_record(record_dir / name)
    d = rec.diagnostics
    points = _waypoints(d["detour"], d["target_x"], d["target_y"]) if "detour" in d else []
    return rec.summary, Trace.of(rec, "continuous"), points


def write_demo(out_dir: str | os.PathLike = "out", log: Any = print) -> Path:
    """``report.md``, ``summary.json`` and the figures of an executed demo plan
    (``cosim.experiments.plans.demo_configs``), from its data ``OUT/demo.json`` and the
    recorded runs ``OUT/runs`` alone; returns the report.

    Raises
    ------
    FileNotFoundError
        If the plan was not executed into ``out_dir``.
    """
    from cosim.experiments.pipeline import RECORDS, read_data
    from cosim.reports.run_files import save_figures_atomically

    out = Path(out_dir)
    data = read_data(out, "demo")
    records = out / RECORDS
    failed = {run_name(r): str(r["error"]) for r in data["failed"]}
    rows = data["rows"] + data["failed"]
    periods = data["info"]["periods"]

    def select(scenario: str, variant: str, continuous: bool) -> list[dict[str, Any]]:
        return [
            r
            for r in rows
            if r["scenario"] == scenario
            and variant_of(r) == variant
            and (r["Ts"] == 0.0) == continuous
        ]

    def cosims(scenario: str, variant: str) -> list[Record]:
        picked = sorted(select(scenario, variant, False), key=lambda r: r["Ts"])
        return [load_record(records / run_name(r)) for r in picked if run_name(r) not in failed]

    pairs = [(e, c) for e in EXAMPLES for c in CONTROLLERS]
    references = {(e, c): _reference(records, select(e, c, True)[0], failed)[:2] for e, c in pairs}
    runs = {(e, c): cosims(e, c) for e, c in pairs}
    figures: dict[tuple[str, str], dict[str, Path]] = {}
    for e, c in pairs:
        _, trace = references[(e, c)]
        figures[(e, c)] = save_figures_atomically(
            ([trace] if trace is not None else []) + runs[(e, c)],
            runs[(e, c)][0].scenario,
            out / "figures",
            prefix=f"{e}_{c}_",
            title=f"{e}, {c}: continuous vs sampled",
        )
    remedy = Remedy(
        {
            v: _reference(records, select(REMEDY_SCENARIO, v, True)[0], failed)
            for v in REMEDY_VARIANTS
        },
        {v: cosims(REMEDY_SCENARIO, v) for v in REMEDY_VARIANTS},
    )
    remedy.figures = remedy_figures(remedy, out / "figures")
    wall = data["info"]["total_time_s"]
    summaries = {
        f"{e}/{c}": {
            "reference": references[(e, c)][0],
            "cosim": {f"Ts={r.scenario.Ts:g}": r.summary for r in runs[(e, c)]},
        }
        for e, c in pairs
    }
    write_json(
        out / "summary.json",
        {"wall_time_s": wall, "runs": summaries, "remedy": remedy.summaries()},
    )
    path = out / "report.md"
    fmus = data["info"].get("fmus") or {}
    text = render_report(references, runs, figures, out, periods, wall, fmus, remedy=remedy)
    with atomic_writer(path) as f:
        f.write(text)
    log(f"demo report -> {path}")
    return path


# -- the deadlock remedy ----------------------------------------------------------------------
class Remedy:
    """The ``blocked`` runs: per variant the reference (summary, trace, waypoints), the
    co-simulations, and (once drawn) the figures."""

    def __init__(
        self,
        references: dict[str, tuple[dict[str, Any], Any, list[list[float]]]],
        runs: dict[str, list[Record]],
    ) -> None:
        self.references = references
        self.runs = runs
        self.figures: dict[str, Any] = {}

    def rows(self, variant: str) -> list[tuple[str, dict[str, Any], list[list[float]]]]:
        """(run label, summary, waypoints): the reference, then every co-simulation."""
        summary, _, points = self.references[variant]
        out = [("continuous", summary, points)]
        for r in self.runs[variant]:
            out.append((f"Ts = {r.scenario.Ts * 1e3:g} ms", r.summary, cosim_waypoints(r)))
        return out

    def summaries(self) -> dict[str, Any]:
        """For summary.json: per variant the reference and the co-simulations."""
        return {
            f"{REMEDY_SCENARIO}/{v}": {
                "reference": self.references[v][0] | {"waypoints": self.references[v][2]},
                "cosim": {
                    f"Ts={r.scenario.Ts:g}": r.summary | {"waypoints": cosim_waypoints(r)}
                    for r in self.runs[v]
                },
            }
            for v in REMEDY_VARIANTS
        }


def remedy_path_figure(remedy: Remedy) -> Figure:
    """The paths of ``blocked``, one panel per variant (the continuous reference and every
    co-simulation), the keep-out ellipse shaded, the remedy's waypoints marked (+)."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from cosim.reports.plots import bounded_unsafe_boxes, color

    fig = Figure(figsize=(11.0, 5.6), layout="constrained")
    axes = fig.subplots(1, len(REMEDY_VARIANTS), sharex=True, sharey=True, squeeze=False)[0]
    scenario = next(iter(remedy.runs.values()))[0].scenario
    params = scenario.params
    paths: dict[str, list[tuple[str, np.ndarray, list[list[float]]]]] = {}
    for v in REMEDY_VARIANTS:
        _, trace, points = remedy.references[v]
        paths[v] = [("continuous", np.asarray(trace.states), points)] if trace is not None else []
        paths[v] += [
            (f"Ts = {r.scenario.Ts * 1e3:g} ms", np.asarray(r.states), cosim_waypoints(r))
            for r in remedy.runs[v]
        ]
    corners = [st[:, :2] for v in paths for _, st, _ in paths[v]]
    corners += [np.zeros((1, 2))] + [np.array(box) for box in bounded_unsafe_boxes(params)]
    corners += [np.array(pts) for v in paths for _, _, pts in paths[v] if pts]
    xy = np.concatenate(corners)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    pad = 0.08 * (hi - lo) + 0.2
    lo, hi = lo - pad, hi + pad
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 400), np.linspace(lo[1], hi[1], 400))
    hg = params.h(gx, gy)
    legend: dict[str, Any] = {"h <= 0": Patch(facecolor="0.8", edgecolor="k", label="h <= 0")}
    for ax, v in zip(axes, REMEDY_VARIANTS, strict=True):
        ax.contourf(gx, gy, hg, levels=[hg.min() - 1.0, 0.0], colors=["0.8"])
        ax.contour(gx, gy, hg, levels=[0.0], colors=["k"], linewidths=1.2)
        for i, (label, st, pts) in enumerate(paths[v]):
            (line,) = ax.plot(st[:, 0], st[:, 1], lw=1.3, color=color(i), label=label)
            legend.setdefault(label, line)
            ax.plot(*st[-1, :2], "s", color=color(i), ms=5, mfc="none")
            if pts:
                p = np.array(pts)
                ax.plot(p[:, 0], p[:, 1], "P", color=color(i), ms=9, mec="k", mew=0.6)
        ax.plot(*paths[v][0][1][0, :2], "ko", ms=5)
        ax.plot(0.0, 0.0, "k*", ms=10)
        if any(pts for _, _, pts in paths[v]):
            legend["waypoint"] = Line2D(
                [], [], color="0.5", marker="P", mec="k", ls="none", label="detour waypoint"
            )
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(v)
    handles = list(legend.values()) + [
        Line2D([], [], color="k", marker="o", ls="none", label="start"),
        Line2D([], [], color="k", marker="s", mfc="none", ls="none", label="end"),
        Line2D([], [], color="k", marker="*", ms=10, ls="none", label="goal"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=5, fontsize="small")
    fig.suptitle(f"{scenario.name}: the paper's QP and the deadlock remedy")
    return fig


def remedy_figures(remedy: Remedy, out: Path) -> dict[str, Any]:
    """``blocked_path.png`` and the figure set of each variant; name -> path (per variant:
    name -> dict of paths)."""
    from cosim.reports.plots import DPI
    from cosim.reports.run_files import save_figures_atomically

    figs: dict[str, Any] = {}
    for v in REMEDY_VARIANTS:
        ref = remedy.references[v][1]
        figs[v] = save_figures_atomically(
            ([ref] if ref is not None else []) + remedy.runs[v],
            remedy.runs[v][0].scenario,
            out,
            prefix=f"{REMEDY_SCENARIO}_{v.replace('+', '_')}_",
            title=f"{REMEDY_SCENARIO}, {v}: continuous vs sampled",
        )
    fig = remedy_path_figure(remedy)
    path = out / f"{REMEDY_SCENARIO}_path.png"
    with atomic_writer(path, "wb") as f:
        fig.savefig(f, format="png", dpi=DPI)
    figs["path"] = path
    return figs


# -- the report -------------------------------------------------------------------------------
def _fmt(value: Any, key: str = "") -> str:
    if value is None:
        return "never" if key.startswith("t_") else "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if key == "final_rho":
            return f"{value:.1e}"
        if key.startswith("t_"):
            return f"{value:.2f}"
        if key == "min_h":
            return f"{value:.4g}"
        return f"{value:.3g}" if abs(value) < 1000 else f"{value:.0f}"
    return str(value)


def _row(example: str, controller: str, run: str, s: dict[str, Any]) -> str:
    if not s.get("complete", True) and s.get("min_h") is None:
        return f"| {example} | {controller} | {run} | failed: {s.get('error')} |" + " |" * 6
    h = s.get("min_h")
    safe = "**violated**" if s.get("violated") else "safe"
    cells = [example, controller, run, f"{_fmt(h, 'min_h')} ({safe})"]
    cells += [_fmt(s.get(k), k) for k in TABLE_KEYS[1:]]
    if not s.get("complete", True):
        cells[2] += f" (stopped: {s.get('error')})"
    return "| " + " | ".join(cells) + " |"


def summary_table(
    references: dict[tuple[str, str], tuple[dict[str, Any], Any]],
    runs: dict[tuple[str, str], list[Record]],
) -> str:
    """The markdown table of every summary."""
    lines = [
        "| example | controller | run | min h | first h <= 0 (s) | converged | final rho (m) "
        "| rho < 0.01 at (s) | max \\|u1\\| (m/s²) | max \\|u2\\| (rad/s²) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (e, c), rs in runs.items():
        lines.append(_row(e, c, "continuous", references[(e, c)][0]))
        for r in rs:
            lines.append(_row(e, c, f"Ts = {r.scenario.Ts * 1e3:g} ms", r.summary))
    return "\n".join(lines)


def observations(
    references: dict[tuple[str, str], tuple[dict[str, Any], Any]],
    runs: dict[tuple[str, str], list[Record]],
) -> list[str]:
    """Sentences computed from the summaries (so they stay true when the numbers move)."""
    notes = []
    for e in EXAMPLES:
        ref_unsafe = [c for c in CONTROLLERS if references[(e, c)][0].get("violated")]
        ref_qp = references[(e, "qp")][0]
        notes.append(
            f"**{e}, continuous time:** "
            + (
                f"{' and '.join(ref_unsafe)} {'leave' if len(ref_unsafe) > 1 else 'leaves'} "
                "the safe set; "
                if ref_unsafe
                else "every controller stays in the safe set; "
            )
            + f"the QP keeps min h = {_fmt(ref_qp.get('min_h'), 'min_h')}"
            + (
                ", and reaches the origin."
                if ref_qp.get("converged")
                else ", but does not reach the origin within the stop time (it stops "
                "near the boundary: safety before stability)."
            )
        )
        qp_runs = runs[(e, "qp")]
        parts = []
        for r in qp_runs:
            s = r.summary
            ms = f"{r.scenario.Ts * 1e3:g} ms"
            h_min, u_max = _fmt(s.get("min_h"), "min_h"), _fmt(s.get("max_abs_u1"))
            if s.get("violated"):
                t_v = _fmt(s.get("t_violation"), "t_")
                parts.append(
                    f"at Ts = {ms} it **leaves the safe set** (min h = {h_min}, "
                    f"first at t = {t_v} s, max abs u1 = {u_max})"
                )
            else:
                parts.append(f"at Ts = {ms} min h = {h_min}, max abs u1 = {u_max}")
        notes.append(f"**{e}, sampled QP:** " + "; ".join(parts) + ".")
    return notes


def remedy_table(remedy: Remedy) -> str:
    """The markdown table of the ``blocked`` runs: safety, parking, progress, waypoints."""
    lines = [
        f"| variant | run | min h | converged (rho < {RHO_CONVERGED:g} m) | parked (and theta ≈ 0) "
        "| final rho (m) | stuck | rho < 0.01 at (s) | waypoints |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for v in REMEDY_VARIANTS:
        for label, s, points in remedy.rows(v):
            if s.get("min_h") is None:
                lines.append(f"| {v} | {label} | failed: {s.get('error')} |" + " |" * 6)
                continue
            safe = "**violated**" if s.get("violated") else "safe"
            cells = [v, label, f"{_fmt(s.get('min_h'), 'min_h')} ({safe})"]
            cells += [_fmt(s.get(k), k) for k in ("converged", "parked", "final_rho", "stuck")]
            cells += [_fmt(s.get("t_rho_001"), "t_rho_001"), str(len(points))]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _outcome(s: dict[str, Any], points: list[list[float]]) -> str:
    """How one ``blocked`` run ends, in words, from its summary."""
    if s.get("min_h") is None:
        return f"fails ({s.get('error')})"
    if s.get("converged"):
        end = f"reaches the goal (rho < 0.01 m at {_fmt(s.get('t_rho_001'), 't_')} s)"
    else:
        end = f"ends at rho = {_fmt(s.get('final_rho'))} m" + (", stuck" if s.get("stuck") else "")
    via = f" via {len(points)} waypoint{'s' if len(points) != 1 else ''}" if points else ""
    safe = "leaving the safe set" if s.get("violated") else "safe"
    return f"{end}{via}, min h = {_fmt(s.get('min_h'), 'min_h')} ({safe})"


def remedy_notes(remedy: Remedy) -> list[str]:
    """Sentences on the ``blocked`` runs, computed from their summaries."""
    notes = []
    for label in [row[0] for row in remedy.rows("qp+detour")]:
        parts = []
        for v in REMEDY_VARIANTS:
            found = [(s, pts) for lab, s, pts in remedy.rows(v) if lab == label]
            if found:
                parts.append(f"`{v}` {_outcome(*found[0])}")
        notes.append(f"**{label}:** " + "; ".join(parts) + ".")
    return notes


def _figure_block(example: str, controller: str, paths: dict[str, Path], base: Path) -> str:
    rel = {k: os.path.relpath(p, base) for k, p in paths.items()}
    return (
        f"#### {example}, {controller}\n\n"
        f"![path]({rel['path']}) ![h]({rel['h']})\n\n"
        f"More: [polar coordinates]({rel['polar']}), [inputs u(t)]({rel['u']}), "
        f"[velocities v, ω]({rel['states']}), [QP active set and relaxations]({rel['qp']}).\n"
    )


def render_report(
    references: dict[tuple[str, str], tuple[dict[str, Any], Any]],
    runs: dict[tuple[str, str], list[Record]],
    figures: dict[tuple[str, str], dict[str, Path]],
    out: Path,
    periods: Sequence[float],
    wall: float,
    fmus: dict[str, Path] | None = None,
    remedy: Remedy | None = None,
) -> str:
    """The text of report.md; ``fmus`` (name: path) are listed with their SHA-256;
    ``remedy``: the section on the deadlock remedy (``blocked``)."""
    from cosim.experiments.run import file_sha256, provenance

    ms = ", ".join(f"{Ts * 1e3:g} ms" for Ts in periods)
    e1, e2 = (runs[(e, CONTROLLERS[0])][0].scenario for e in EXAMPLES)
    blocks = "\n".join(_figure_block(e, c, figures[(e, c)], out) for (e, c) in figures)
    notes = "\n".join(f"- {n}" for n in observations(references, runs))
    remedy_section = _remedy_section(remedy, out) if remedy is not None else ""
    prov = provenance()
    digests = "".join(
        f"\n- `{Path(p).name}`: SHA-256 `{file_sha256(p) or 'unknown'}`"
        for _, p in sorted((fmus or {}).items())
    )
    return f"""# Safety-critical stabilization, sampled: what the demo shows

Generated by `cosim demo` in {wall:.0f} s. Paper: Han & Wang, "Safety-Critical
Stabilization of Force-Controlled Nonholonomic Mobile Robots".

Project version {prov["safecosim"] or "unknown"}, commit {prov["git_commit"] or "unknown"};
FMUs:{digests or " unknown"}

## The problem in one paragraph

The robot is a **force-controlled unicycle**: position (x, y), heading theta, forward
speed v and turn rate omega; the inputs are accelerations, v' = u1 and omega' = u2. It
must drive to the origin (x, y) = (0, 0) while staying in a **safe set**
h(x, y) > 0: in Example 1, h = 1 + x - 8 y^2 (the inside of a parabola
opening to the right), in Example 2, h = 1 - x + 8 y^2 (the outside of a parabola: an
obstacle to drive around). Three controllers:

- **nominal**: the paper's stabilizing law (backstepping in polar coordinates). It reaches
  the origin but knows nothing about h.
- **PMN** (pointwise min-norm): the smallest input that makes the control Lyapunov
  function decrease; also blind to h.
- **QP** (the paper's contribution): at every instant a small quadratic program picks the
  input closest to zero that satisfies a safety (CBF) constraint (keeps h
  away from 0) and a relaxed Lyapunov constraint (goes to the origin when safety allows).
  The paper proves it safe **in continuous time**, i.e. with u recomputed continuously.

Here the controller is a **sampled-data** controller, as on a real robot: it reads the
state every Ts seconds, computes u, and holds it until the next sample (zero-order
hold). It runs as an FMU (`build/fmus/SafetyController.fmu`) co-simulated with fmpy
against the plant FMU (`ForceUnicycle.fmu`); the plant is observed every
{DEMO_STEP * 1e3:g} ms, so h is also checked between samples. The question is what
sampling does to the continuous-time guarantee.

## Results

Co-simulations at Ts = {ms} (no extra delay or latency) beside the continuous-time
reference (solve_ivp DOP853, rtol 1e-10). Initial states and gains are the paper's
(`cosim/scenarios/example1.toml`, `example2.toml`); Example 1 runs {e1.stop_time:g} s,
Example 2 {e2.stop_time:g} s. In short:

{notes}

{summary_table(references, runs)}

How to read the table: **min h** is the smallest value of h along the plant trajectory
(negative = the robot left the safe set; "first h <= 0" is when). **converged** means
rho = sqrt(x^2 + y^2) < 0.001 m at the end; **rho < 0.01 at** is the settling time.
**max |u1|** (m/s², the translational acceleration) and **max |u2|** (rad/s², the
angular acceleration) show the effort (and chattering) of each controller. The summaries
are computed on the plant trajectory at every 1 ms communication point, between samples
too; every row has its `result.csv` and `summary.json` under `runs/`.

## Figures

One set per example and controller, each overlaying the continuous-time reference
("continuous") with the co-simulations at every sample period. In the **path** figure the
grey area is the unsafe set h <= 0 (o marks the start, * the origin); in the **h(t)**
figure (symmetric-log axis) the dashed red line is the boundary h = 0: a curve below it is
a safety violation. Look at how the sampled QP curves depart from the continuous one as
Ts grows: the CBF constraint is only enforced at the samples, and between them the
held input can carry the robot towards (and in Example 2 across) the boundary. The u(t)
plots show the sampled QP chattering where the continuous one is smooth.

{blocks}
{remedy_section}## Reproduce, and go further

- This page: `cosim demo` (writes `out/`); one run: `cosim run --scenario example2
  --controller qp --ts 0.02 --plant-steps-per-sample 20 --out out/qp20`.
- Per-run data: `runs/<example>/<controller>/Ts_<ms>ms/result.csv` (every variable of both
  FMUs on the communication grid) and `summary.json`; all summaries in `summary.json`.
- Delay and latency: `--delay-samples N` (controller computation delay, whole samples)
  and `--latency-steps N` (transport latency, communication steps); see
  `docs/usage.md` for the timing semantics.
- The deadlock remedy: `cosim run --scenario blocked --deadlock-mode 1`; over Ts and d in
  `docs/sample-rate-study.md` (variant `qp+detour`).
"""


def _remedy_section(remedy: Remedy, out: Path) -> str:
    """The report's section on the deadlock remedy (``blocked``: qp and qp+detour)."""
    figs = remedy.figures
    path = os.path.relpath(figs["path"], out) if "path" in figs else None
    more = "; ".join(
        f"`{v}`: [h(t)]({os.path.relpath(figs[v]['h'], out)}), "
        f"[polar coordinates]({os.path.relpath(figs[v]['polar'], out)}), "
        f"[inputs u(t)]({os.path.relpath(figs[v]['u'], out)})"
        for v in REMEDY_VARIANTS
        if v in figs
    )
    scenario = next(iter(remedy.runs.values()))[0].scenario
    notes = "\n".join(f"- {n}" for n in remedy_notes(remedy))
    figure = f"![paths of both variants]({path})\n\n" if path else ""
    assignment = variant_assignment(REMEDY_VARIANTS[1])
    return f"""## The deadlock remedy: an obstacle across the way

The paper's examples have no obstacle between the robot and the goal. In `blocked`
(`cosim/scenarios/blocked.toml`, {scenario.stop_time:g} s) one keep-out ellipse lies
across the way, and the paper's QP, which puts safety before stability, is held in
front of it: the CBF constraint forbids the motion the Lyapunov constraint asks for, the
relaxation absorbs the latter, and the robot creeps to the ellipse and stays there (an
undesirable equilibrium, `docs/theory.md` §7). The remedy, `{assignment}`
(`qp+detour`), steers the same QP to a detour waypoint beside the ellipse while the way
to the goal is blocked, and to the goal again once it is clear (with hysteresis); the
CBF constraint is untouched. Continuous-time reference and co-simulations of the
controller FMU, as above:

{notes}

{remedy_table(remedy)}

**converged** is rho < {RHO_CONVERGED:g} m at the end, **parked** also a final heading
within {THETA_PARKED:g} rad of the goal's; **stuck** is no progress over the last
{STUCK_WINDOW:g} s away from the goal (`cosim.experiments.metrics`); **waypoints**
counts the detour targets the controller steered to (the FMU's outputs `detour`,
`target_x`, `target_y`; the reference's diagnostics of the same names). In the figure
the waypoints are the + marks, in each run's colour.

{figure}More: {more}.

"""
