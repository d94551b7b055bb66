"""Helpers shared by the subcommands: scenario overrides, option groups, errors."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fmu_controller.vocabulary import MODES

#: Scenario fields a command's options override: {Scenario field: argparse dest}.
SCENARIO_OPTIONS = {
    "controller": "controller",
    "Ts": "ts",
    "delay_samples": "delay_samples",
    "latency_steps": "latency_steps",
    "plant_steps_per_sample": "plant_steps_per_sample",
    "stop_time": "stop_time",
    "margin_mode": "margin_mode",
    "predict_delay": "predict_delay",
    "deadlock_mode": "deadlock_mode",
}


def add_deadlock_mode(p: argparse.ArgumentParser, many: bool = False) -> None:
    """``--deadlock-mode``: one value (run, reference) or several (sweep axis)."""
    help_text = (
        "deadlock remedy: 0 the paper's CLF about the goal, 1 detour waypoints around "
        "keep-out ellipses (docs/theory.md, section 7)"
    )
    if many:
        p.add_argument(
            "--deadlock-mode",
            nargs="+",
            type=int,
            choices=(0, 1),
            default=[0],
            help=help_text + "; several values: one run each (default: 0)",
        )
    else:
        p.add_argument(
            "--deadlock-mode",
            type=int,
            choices=(0, 1),
            help=help_text + " (default: the scenario's)",
        )


def scenario_from_args(args: argparse.Namespace):
    """``args.scenario`` loaded, with every override the command has: the options of
    SCENARIO_OPTIONS it defines and sets (None: not given) and ``--param NAME=VALUE``."""
    from cosim.experiments.scenarios import load_scenario

    changes: dict = {
        field: getattr(args, dest)
        for field, dest in SCENARIO_OPTIONS.items()
        if getattr(args, dest, None) is not None
    }
    overrides = dict(parse_assignment(a) for a in getattr(args, "param", ()))
    if overrides:
        changes["params"] = overrides
    return load_scenario(args.scenario).replace(**changes)


def parse_assignment(text: str) -> tuple[str, float]:
    """``NAME=VALUE`` of --param as (name, float), ValueError if malformed."""
    name, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise ValueError(f"--param expects NAME=NUMBER, got {text!r}") from None


def fail(command: str, exc: BaseException, code: int) -> int:
    print(f"cosim {command}: error: {exc}", file=sys.stderr)
    return code


def absolute_path(text: str) -> Path:
    return Path(text).resolve()


def add_fmu_dir(p: argparse.ArgumentParser) -> None:
    """``--fmu-dir`` as an absolute path; ``main`` reports it (``FMUs: PATH``)."""
    p.add_argument(
        "--fmu-dir",
        type=absolute_path,
        default="build/fmus",
        metavar="DIR",
        help="where the project's FMUs are built if needed and read from (default: "
        "build/fmus, relative to the current directory)",
    )


def add_engine_options(p: argparse.ArgumentParser) -> None:
    """How sweep and study execute their runs: --jobs, --cache, --fmu-dir, --engine,
    --batch-size, --run-timeout."""
    from cosim.experiments.sweep import ENGINES

    p.add_argument("--jobs", type=int, help="worker processes (default: the machine's cores)")
    p.add_argument("--cache", help="run cache directory (default: OUT/cache)")
    add_fmu_dir(p)
    p.add_argument(
        "--engine",
        choices=ENGINES,
        help="co-simulation master: fmpy (the reference; the default) or native (the C batch "
        "master; the default of the statistical study)",
    )
    p.add_argument(
        "--batch-size",
        type=int,
        help="runs per worker task (default: 1 for fmpy, more for native)",
    )
    p.add_argument(
        "--run-timeout",
        type=float,
        metavar="SECONDS",
        help="wall-clock budget of each run: a run over it is a failed row, not cached, "
        "tried again by the next identical command (default: none; continuous-time "
        "references stop at 60 s)",
    )


def add_coupling_options(p: argparse.ArgumentParser) -> None:
    """``--coupling`` and ``--clock`` of the master (checked by cosim.engine.master.Timing)."""
    p.add_argument(
        "--coupling",
        help="coupling order: gauss-seidel (default; the plant gets the controller output "
        "computed from the same step's measurement) or jacobi (libcosim's order: outputs "
        "exchanged after both FMUs stepped)",
    )
    p.add_argument(
        "--clock",
        help="times of the grid: float (t_n = n h, default) or ns (libcosim's integer "
        "nanoseconds, for bit-identical comparisons with libcosim)",
    )


def coupling_options(args: argparse.Namespace) -> dict[str, str]:
    """The given ``--coupling`` / ``--clock`` as keyword arguments (the defaults otherwise)."""
    return {k: getattr(args, k) for k in ("coupling", "clock") if getattr(args, k) is not None}


def add_export_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", required=True, help="example1, example2 or a TOML file")
    p.add_argument("--controller", choices=MODES, help="controller (default: the scenario's)")
    p.add_argument("--ts", type=float, help="controller sample period Ts in s")
    p.add_argument("--delay-samples", type=int, help="controller delay d in samples (>= 0)")
    p.add_argument(
        "--plant-steps-per-sample", type=int, help="communication steps per sample N: h = Ts / N"
    )
    p.add_argument("--stop-time", type=float, help="stop time in s (default: the scenario's)")
    p.add_argument(
        "--param", action="append", default=[], metavar="NAME=VALUE", help="controller parameter"
    )
    add_fmu_dir(p)


def export_scenario(args: argparse.Namespace):
    """The scenario of ``export-ssp`` / ``export-ssv`` with the command's overrides."""
    return scenario_from_args(args)
