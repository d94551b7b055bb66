"""``cosim build``, ``codegen``, ``validate``, ``architecture``: the FMUs and the code."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosim.commands.common import (
    add_fmu_dir,
    fail,
)


def _cmd_build(args: argparse.Namespace) -> int:
    """Build (or reuse up-to-date) every FMU of the project into ``args.out``; with
    ``--scenario`` only the controller copy starting at the scenario's values; with
    ``--platforms`` with binaries cross-compiled for those platforms too."""
    from fmi_runtime.cross import CrossBuildError, parse_platforms

    try:
        platforms = parse_platforms(args.platforms) if args.platforms else ()
    except ValueError as exc:
        return fail("build", exc, 2)
    if args.scenario is not None:
        from cosim.experiments.scenario_fmu import build_scenario_controller
        from cosim.experiments.scenarios import load_scenario

        try:
            path = build_scenario_controller(load_scenario(args.scenario), args.out, platforms)
        except (ValueError, CrossBuildError) as exc:
            return fail("build", exc, 2)
        print(f"{path.stem}: {path}")
        return 0
    from cosim.fmus import build_all

    try:
        built = build_all(args.out, verbose=args.verbose, platforms=platforms)
    except CrossBuildError as exc:
        return fail("build", exc, 2)
    for name, path in built.items():
        print(f"{name}: {path}")
    return 0


def add_build(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("build", help="build the FMUs (plants, controller) into --out")
    p.add_argument("--out", default="build/fmus", help="output directory (default: build/fmus)")
    p.add_argument(
        "--scenario",
        help="build only SafetyController_<name>.fmu, the controller whose parameters start "
        "at the scenario's values (a shipped name or a TOML file)",
    )
    p.add_argument(
        "--platforms",
        metavar="LIST",
        help="also cross-compile the FMUs' sources with zig (pip install ziglang) for these "
        "platforms: all, or a comma-separated list of win64, darwin64 (x86_64 and arm64), "
        "aarch64-linux (default: linux64 only)",
    )
    p.add_argument("--verbose", action="store_true", help="show CMake's output")
    p.set_defaults(func=_cmd_build)


def _cmd_codegen(args: argparse.Namespace) -> int:
    """Check (exit 1 on stale files) or rewrite every generated file."""
    try:
        from cosim import codegen

        files = codegen.update() if args.update else codegen.check()
    except ModuleNotFoundError as exc:  # sympy: a test dependency
        print(f"cosim codegen needs {exc.name}: pip install -e '.[test]'", file=sys.stderr)
        return 2
    for path in files:
        print(f"{'wrote' if args.update else 'stale'}: {codegen.relative(path)}")
    if args.update:
        print(f"{len(files)} file(s) rewritten")
        return 0
    if files:
        print("run `cosim codegen --update` to regenerate", file=sys.stderr)
        return 1
    print("every generated file is up to date")
    return 0


def add_codegen(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "codegen", help="check or rewrite the generated files (kernels, headers, FMU files)"
    )
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument(
        "--check", action="store_true", help="list stale generated files; exit 1 if any"
    )
    mode.add_argument("--update", action="store_true", help="rewrite the stale generated files")
    p.set_defaults(func=_cmd_codegen)


def _cmd_validate(args: argparse.Namespace) -> int:
    """fmpy.validation.validate_fmu on every built FMU (or the given files)."""
    from cosim.fmus import validate_fmus

    if args.fmu:
        paths = [Path(p) for p in args.fmu]
    else:
        from cosim.fmus import build_all

        paths = list(build_all(args.fmu_dir).values())
    problems = validate_fmus(paths)
    for path, found in problems.items():
        print(f"{path}: {'OK' if not found else f'{len(found)} problem(s)'}")
        for problem in found:
            print(f"  {problem}", file=sys.stderr)
    return 1 if any(problems.values()) else 0


def add_validate(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("validate", help="validate the FMUs with fmpy")
    p.add_argument("fmu", nargs="*", help="FMU files (default: every FMU, built if needed)")
    add_fmu_dir(p)
    p.set_defaults(func=_cmd_validate)


def _cmd_architecture(args: argparse.Namespace) -> int:
    """The layer table, the import-graph figures, every problem and where each controller
    setting is spelled; --graph draws the graph."""
    from cosim import architecture, spelling

    root = args.root or architecture.ROOT
    graph = architecture.scan(root)
    print(architecture.table(), end="\n\n")
    print("\n".join(architecture.report(graph)))
    print("\n".join(spelling.report(root)))
    print("\n".join(spelling.entry_points()))
    if args.graph:
        print(f"wrote {architecture.draw(graph, args.graph)}")
    return 1 if args.check and not architecture.clean(graph) else 0


def add_architecture(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "architecture", help="the layer order, the import graph and its violations and cycles"
    )
    p.add_argument("--graph", metavar="FILE.png", help="draw the import graph into FILE.png")
    p.add_argument(
        "--check",
        action="store_true",
        help="exit 1 on any violation of the layer order, cycle or unassigned module",
    )
    p.add_argument("--root", help="project tree to analyse (default: this one)")
    p.set_defaults(func=_cmd_architecture)
