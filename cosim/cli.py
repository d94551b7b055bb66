"""The ``cosim`` command line. Each subcommand lives in a small ``_cmd_*`` function."""

from __future__ import annotations

import argparse
import sys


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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cosim", description=__doc__)
    parser.subparsers = parser.add_subparsers(dest="command", required=True)
    _add_build(parser.subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
