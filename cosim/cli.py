"""The ``cosim`` command line: the parser and ``main``; the subcommands live in
:mod:`cosim.commands` (one module per group)."""

from __future__ import annotations

import argparse
import sys

from cosim.commands.build import add_architecture, add_build, add_codegen, add_validate
from cosim.commands.certify import add_certify
from cosim.commands.export import add_export
from cosim.commands.goal import add_benchmark_goal
from cosim.commands.simulate import add_animate, add_reference, add_run, add_scenario
from cosim.commands.studies import add_coupling_study, add_demo, add_report, add_study, add_sweep

DESCRIPTION = (
    "Co-simulate Han & Wang's safety-critical controller (an FMU sampled at Ts) against a "
    "force-controlled unicycle plant FMU, beside the continuous-time reference: single runs, "
    "sweeps and studies, FMU builds and checks, exports for other tools. `cosim COMMAND "
    "--help` describes each command; docs/usage.md the files and exit codes."
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cosim", description=DESCRIPTION)
    parser.subparsers = parser.add_subparsers(dest="command", required=True)
    add_build(parser.subparsers)
    add_codegen(parser.subparsers)
    add_reference(parser.subparsers)
    add_sweep(parser.subparsers)
    add_study(parser.subparsers)
    add_report(parser.subparsers)
    add_run(parser.subparsers)
    add_validate(parser.subparsers)
    add_export(parser.subparsers)
    add_coupling_study(parser.subparsers)
    add_demo(parser.subparsers)
    add_architecture(parser.subparsers)
    add_scenario(parser.subparsers)
    add_animate(parser.subparsers)
    add_benchmark_goal(parser.subparsers)
    add_certify(parser.subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "fmu_dir", None) is not None:
        print(f"FMUs: {args.fmu_dir}")
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"cosim {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
