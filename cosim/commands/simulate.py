"""``cosim reference``, ``run``, ``scenario``, ``animate``: one scenario at a time."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosim.commands.common import (
    add_coupling_options,
    add_fmu_dir,
    add_settings,
    coupling_options,
    fail,
    parse_assignment,
    scenario_from_args,
)
from cosim.experiments.stop_defaults import STOP_ON
from fmu_controller.settings import SETTINGS


def _cmd_reference(args: argparse.Namespace) -> int:
    """Continuous-time reference run: figures and summary.json into ``args.out``."""

    import numpy as np

    from cosim.engine.results import atomic_writer, write_json
    from cosim.experiments.metrics import SUMMARY_KEYS
    from cosim.experiments.reference import SimulationError, simulate_reference
    from cosim.experiments.run import provenance
    from cosim.reports.plots import Trace
    from cosim.reports.run_files import save_figures_atomically

    try:
        scenario = scenario_from_args(args)
    except ValueError as exc:
        print(f"cosim reference: error: {exc}", file=sys.stderr)
        return 2
    try:
        budgets = {k: getattr(args, k) for k in ("max_wall", "max_nfev")}
        budgets = {k: v for k, v in budgets.items() if v is not None}
        result = simulate_reference(scenario, progress=True, **budgets)
    except SimulationError as exc:
        print(f"cosim reference: simulation failed: {exc}", file=sys.stderr)
        return 1
    out = Path(args.out)
    figures = save_figures_atomically(
        [Trace.of(result)],
        scenario,
        out,
        title=f"{scenario.name}, {scenario.controller} (continuous)",
    )
    with atomic_writer(out / "reference.npz", "wb") as f:
        np.savez_compressed(
            f, t=result.t, states=result.states, u=result.u, h=result.h, **result.diagnostics
        )
    summary = result.summary() | {
        "params": scenario.params.as_public_dict(),
        "initial_state": list(scenario.initial_state),
        "scenario_document": scenario.as_document(),
        "versions": provenance(),
        "solver": result.solver,
        "t_events": result.t_events,
        "figures": {k: str(v) for k, v in figures.items()},
    }
    write_json(out / "summary.json", summary)
    if not result.complete:
        print(
            f"cosim reference: stopped: {result.stopped}; wrote the partial result to "
            f"{out / 'summary.json'} (complete: false)",
            file=sys.stderr,
        )
        return 1
    for key in SUMMARY_KEYS:
        print(f"{key}: {summary[key]}")
    print(f"wrote {out / 'summary.json'}")
    return 0


def add_reference(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "reference", help="continuous-time closed-loop reference run (solve_ivp DOP853)"
    )
    p.add_argument(
        "--scenario",
        required=True,
        help="shipped scenario name (example1, example2) or a TOML file",
    )
    add_settings(p, only=[s.name for s in SETTINGS if not s.sampled])
    p.add_argument("--stop-time", type=float, help="stop time in s (default: the scenario's)")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a controller parameter, e.g. --param eps=0.5 (repeatable)",
    )
    p.add_argument(
        "--max-wall",
        type=float,
        metavar="SECONDS",
        help="wall-clock budget (default 60 s): stop there and write the partial result "
        "(complete: false)",
    )
    p.add_argument(
        "--max-nfev",
        type=int,
        metavar="N",
        help="budget of right-hand-side evaluations (default 5000000), as --max-wall",
    )
    p.add_argument("--out", required=True, help="output directory")
    p.set_defaults(func=_cmd_reference)


def _cmd_run(args: argparse.Namespace) -> int:
    """One co-simulation: result.csv, summary.json and figures into ``args.out``."""
    from cosim.engine.master import CosimError, FMUCallError, FMULoadError
    from cosim.experiments.run import run_scenario
    from cosim.reports.run_files import write_run

    try:
        scenario = scenario_from_args(args)
        run = run_scenario(
            scenario,
            controller_fmu=args.controller_fmu,
            plant_fmu=args.plant_fmu,
            fmu_dir=args.fmu_dir,
            python_controller=args.python_controller,
            step_size=args.step_size,
            plant_overrides=dict(parse_assignment(a) for a in args.plant_param),
            stop_on=args.stop_on or (),
            out_dir=args.out,  # result.csv is written as the run goes
            **coupling_options(args),
        )
    except (FMULoadError, FMUCallError) as exc:
        return fail("run", exc, 1)
    except (ValueError, CosimError) as exc:
        return fail("run", exc, 2)
    except Exception as exc:  # e.g. a failing FMU build: a message, not a traceback
        return fail("run", f"{type(exc).__name__}: {exc}", 1)
    try:
        paths = write_run(Path(args.out), run, figures=not (args.no_figures or run.interrupted))
    except OSError as exc:
        return fail("run", f"cannot write the results: {exc}", 1)
    s = run.summary
    if run.interrupted:
        print(
            f"cosim run: interrupted at t = {s['stop_time']} s; wrote the {run.rows} points "
            f"simulated to {paths['csv']} and {paths['summary']} (complete: false)",
            file=sys.stderr,
        )
        return 130
    if not run.complete and not s["stopped"]:
        print(f"cosim run: simulation failed: {run.cosim.error}", file=sys.stderr)
        done = f"{run.rows} points simulated before the error"
        print(
            f"cosim run: wrote the {done} to {paths['csv']} and {paths['summary']} "
            "(complete: false)",
            file=sys.stderr,
        )
        return 1
    if s["stopped"]:
        print(f"stopped: {s['stopped']} at t = {s['stop_time']} s (complete: false)")
    for key in (
        "min_h",
        "violated",
        "t_violation",
        "converged",
        "final_rho",
        "t_rho_001",
        "max_abs_u1",
        "max_abs_u2",
        "steps",
        "wall_time_s",
    ):
        print(f"{key}: {s[key]}")
    print(f"wrote {paths['csv']}, {paths['summary']}")
    return 0


def add_run(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "run", help="co-simulate the controller FMU against the plant FMU (fmpy)"
    )
    p.add_argument("--scenario", required=True, help="example1, example2 or a TOML file")
    add_settings(p)
    p.add_argument(
        "--latency-steps", type=int, help="transport latency L (controller to plant) in steps h"
    )
    step = p.add_mutually_exclusive_group()
    step.add_argument(
        "--plant-steps-per-sample", type=int, help="communication steps per sample N: h = Ts / N"
    )
    step.add_argument(
        "--step-size", type=float, help="communication step h in s (Ts must be a multiple of it)"
    )
    p.add_argument("--stop-time", type=float, help="stop time in s (default: the scenario's)")
    p.add_argument(
        "--stop-on",
        metavar="RULES",
        help="end the run as soon as its answer is known: "
        + ", ".join(STOP_ON)
        + " (comma-separated; violation: the first point with h <= 0, divergence: the "
        "metrics' divergence mid-run); recorded as stopped, never safe (default: none)",
    )
    add_coupling_options(p)
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a controller parameter (repeatable)",
    )
    p.add_argument(
        "--plant-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a plant FMU variable, e.g. integratorTolerance=1e-8",
    )
    p.add_argument("--controller-fmu", help="controller FMU (default: the built one)")
    p.add_argument("--plant-fmu", help="plant FMU (default: the built ForceUnicycle)")
    p.add_argument(
        "--python-controller",
        action="store_true",
        help="the Python SampledController instead of the controller FMU",
    )
    add_fmu_dir(p)
    p.add_argument("--no-figures", action="store_true", help="write no figures")
    p.add_argument("--out", default="out/run", help="output directory (default: out/run)")
    p.set_defaults(func=_cmd_run)


def _cmd_scenario(args: argparse.Namespace) -> int:
    """``cosim scenario check FILE``: the resolved scenario, or why it is refused (exit 2)."""
    from cosim.experiments.scenarios import describe_scenario, load_scenario

    try:
        scenario = load_scenario(args.file)
    except ValueError as exc:
        return fail("scenario check", exc, 2)
    print(describe_scenario(scenario), end="")
    return 0


def add_scenario(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("scenario", help="scenario files: check one (docs/scenarios.md)")
    actions = p.add_subparsers(dest="action", required=True)
    check = actions.add_parser(
        "check",
        help="print the resolved scenario (every value, obstacles, limits, region); exit 2 "
        "if it is invalid, its start or its goal (the origin) outside the safe set",
    )
    check.add_argument("file", metavar="FILE", help="a scenario TOML file or a shipped name")
    check.set_defaults(func=_cmd_scenario)


def _cmd_animate(args: argparse.Namespace) -> int:
    """``cosim animate RUN_DIR --out FILE.gif``: the run as an animated GIF."""
    from cosim.reports.animate import animate_run

    try:
        options = {k: v for k, v in (("frames", args.frames), ("fps", args.fps)) if v is not None}
        out = animate_run(args.run_dir, args.out, **options)
    except ValueError as exc:
        return fail("animate", exc, 2)
    except OSError as exc:
        return fail("animate", f"cannot write {args.out}: {exc}", 1)
    print(f"wrote {out}")
    return 0


def add_animate(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "animate", help="animated GIF of a run: the robot among the obstacles, h(t), u(t)"
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="output directory of cosim run")
    p.add_argument("--out", required=True, metavar="FILE.gif", help="the GIF to write")
    p.add_argument("--frames", type=int, help="frames (default 60, evenly spread over the run)")
    p.add_argument("--fps", type=int, help="frames per second (default 15)")
    p.set_defaults(func=_cmd_animate)
