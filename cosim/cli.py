"""The ``cosim`` command line. Each subcommand lives in a small ``_cmd_*`` function."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _cmd_build(args: argparse.Namespace) -> int:
    """Build (or reuse up-to-date) every FMU of the project into ``args.out``."""
    from fmi_runtime.build import build_all

    for name, path in build_all(args.out).items():
        print(f"{name}: {path}")
    return 0


def _add_build(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("build", help="build the FMUs (plants, controller) into --out")
    p.add_argument("--out", default="build/fmus", help="output directory (default: build/fmus)")
    p.set_defaults(func=_cmd_build)


def _cmd_reference(args: argparse.Namespace) -> int:
    """Continuous-time reference run: figures and summary.json into ``args.out``."""
    import json

    import numpy as np

    from cosim.metrics import SUMMARY_KEYS
    from cosim.plots import Trace, save_figures
    from cosim.reference import SimulationError, simulate_reference
    from cosim.scenarios import load_scenario

    try:
        scenario = load_scenario(args.scenario)
        overrides = dict(_parse_assignment(a) for a in args.param)
        changes: dict = {"params": overrides} if overrides else {}
        if args.controller is not None:
            changes["controller"] = args.controller
        if args.stop_time is not None:
            changes["stop_time"] = args.stop_time
        scenario = scenario.replace(**changes)
    except ValueError as exc:
        print(f"cosim reference: error: {exc}", file=sys.stderr)
        return 2
    try:
        result = simulate_reference(scenario)
    except SimulationError as exc:
        print(f"cosim reference: simulation failed: {exc}", file=sys.stderr)
        return 1
    out = Path(args.out)
    figures = save_figures(
        [Trace.of(result)],
        scenario.params,
        out,
        title=f"{scenario.name}, {scenario.controller} (continuous)",
    )
    np.savez_compressed(
        out / "reference.npz",
        t=result.t,
        states=result.states,
        u=result.u,
        h=result.h,
        **result.diagnostics,
    )
    summary = result.summary() | {
        "params": scenario.params.as_dict(),
        "initial_state": list(scenario.initial_state),
        "solver": result.solver,
        "t_events": result.t_events,
        "figures": {k: str(v) for k, v in figures.items()},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    for key in SUMMARY_KEYS:
        print(f"{key}: {summary[key]}")
    print(f"wrote {out / 'summary.json'}")
    return 0


def _parse_assignment(text: str) -> tuple[str, float]:
    """``NAME=VALUE`` of --param as (name, float), ValueError if malformed."""
    name, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise ValueError(f"--param expects NAME=NUMBER, got {text!r}") from None


def _add_reference(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "reference", help="continuous-time closed-loop reference run (solve_ivp DOP853)"
    )
    p.add_argument(
        "--scenario",
        required=True,
        help="shipped scenario name (example1, example2) or a TOML file",
    )
    p.add_argument(
        "--controller",
        choices=("nominal", "pmn", "qp"),
        help="controller (default: the scenario's)",
    )
    p.add_argument("--stop-time", type=float, help="stop time in s (default: the scenario's)")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a controller parameter, e.g. --param eps=0.5 (repeatable)",
    )
    p.add_argument("--out", required=True, help="output directory")
    p.set_defaults(func=_cmd_reference)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cosim", description=__doc__)
    parser.subparsers = parser.add_subparsers(dest="command", required=True)
    _add_build(parser.subparsers)
    _add_reference(parser.subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
