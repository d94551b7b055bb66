"""Measurements behind docs/examples.md: the paper's two examples, continuous time.

Parts (``--part``, default all):

- ``controllers``: nominal, PMN and QP on both examples (summary table) and the figures
  ``docs/figures/{example}_{path,polar,h,u}.png`` with the three controllers overlaid;
- ``eps``: the QP controller for eps in EPS_VALUES on both examples (the paper gives no
  value for eps), and ``docs/figures/example2_eps_path.png``;
- ``accuracy``: every run against one with 10x tighter tolerances.

Prints Markdown tables and writes the raw numbers to ``docs/examples_data.json``.
Runs in a process pool (``--jobs``); about 5 minutes on 2 cores.

Usage::

    .venv/bin/python benchmarks/examples_study.py [--part all|controllers|eps|accuracy]
"""

from __future__ import annotations

import argparse
import json
import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from cosim.plots import Trace, path_figure, save_figures
from cosim.reference import simulate_reference, tolerance_check
from cosim.scenarios import load_scenario

EXAMPLES = ("example1", "example2")
CONTROLLERS = ("nominal", "pmn", "qp")
EPS_VALUES = (0.01, 0.05, 0.1, 0.2, 0.5, 0.9)
# The QP controller settles later in Example 2 for large eps (rho < 0.01 at 10-12 s).
EPS_STOP_TIME = {"example1": 7.0, "example2": 15.0}
DOCS = Path(__file__).resolve().parent.parent / "docs"
COLUMNS = ("min_h", "violated", "t_violation", "converged", "final_rho", "t_rho_001",
           "max_abs_u1", "max_abs_u2", "undesirable_equilibrium", "nfev")  # fmt: skip


def _run(example: str, controller: str, eps: float | None = None):
    scenario = load_scenario(example).replace(controller=controller)
    if eps is not None:
        scenario = scenario.replace(params={"eps": eps}, stop_time=EPS_STOP_TIME[example])
    return simulate_reference(scenario)


def _summary(args: tuple[str, str, float | None]) -> dict[str, Any]:
    result = _run(*args)
    return result.summary() | {"wall_time": result.solver["wall_time"]}


def _accuracy(args: tuple[str, str]) -> dict[str, Any]:
    example, controller = args
    scenario = load_scenario(example).replace(controller=controller)
    return {"scenario": example, "controller": controller} | tolerance_check(scenario)


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.4g}"
    return str(value)


def markdown_table(rows: list[dict[str, Any]], columns: tuple[str, ...]) -> str:
    """A Markdown table of the given columns of the rows."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_fmt(r.get(c)) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def controllers_part(pool: ProcessPoolExecutor) -> list[dict[str, Any]]:
    jobs = [(ex, c, None) for ex in EXAMPLES for c in CONTROLLERS]
    rows = list(pool.map(_summary, jobs))
    print(markdown_table(rows, ("scenario", "controller", *COLUMNS)), "\n")
    for example in EXAMPLES:  # figures: recomputed here, cheap next to the pool runs
        results = [_run(example, c) for c in CONTROLLERS]
        save_figures(
            [Trace.of(r) for r in results],
            results[0].scenario.params,
            DOCS / "figures",
            prefix=f"{example}_",
            title=f"{example}: continuous-time closed loop",
        )
    return rows


def eps_part(pool: ProcessPoolExecutor) -> list[dict[str, Any]]:
    jobs = [(ex, "qp", eps) for ex in EXAMPLES for eps in EPS_VALUES]
    rows = list(pool.map(_summary, jobs))
    print(markdown_table(rows, ("scenario", "eps", *COLUMNS)), "\n")
    traces = [Trace.of(_run("example2", "qp", eps), f"qp, eps = {eps:g}") for eps in (0.1, 0.5)]
    fig = path_figure(traces, load_scenario("example2").params, "example2, QP: eps 0.1 vs 0.5")
    fig.savefig(DOCS / "figures" / "example2_eps_path.png", dpi=100)
    return rows


def accuracy_part(pool: ProcessPoolExecutor) -> list[dict[str, Any]]:
    rows = list(pool.map(_accuracy, [(ex, c) for ex in EXAMPLES for c in CONTROLLERS]))
    for r in rows:
        for key in ("max_diff", "max_diff_away"):
            r.update({f"{key}_{k}": v for k, v in r.pop(key).items()})
    cols = ("scenario", "controller", "max_pos_diff", "max_diff_theta", "max_diff_omega",
            "max_diff_away_theta", "max_diff_away_omega", "min_h_diff", "t_rho_001_diff",
            "nfev", "nfev_tight")  # fmt: skip
    print(markdown_table(rows, cols), "\n")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=("all", "controllers", "eps", "accuracy"),
                        default="all")  # fmt: skip
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    parts = {"controllers": controllers_part, "eps": eps_part, "accuracy": accuracy_part}
    data_file = DOCS / "examples_data.json"
    data = json.loads(data_file.read_text()) if data_file.exists() else {}
    (DOCS / "figures").mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(args.jobs) as pool:
        for name, part in parts.items():
            if args.part in ("all", name):
                data[name] = part(pool)
    data_file.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
