"""Helpers shared by the subcommands: scenario overrides, option groups, errors."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from fmu_controller.settings import SETTING, SETTINGS

#: Scenario fields besides the controller settings that a command's options override.
SCENARIO_OPTIONS = ("latency_steps", "plant_steps_per_sample", "stop_time")


def add_settings(
    p: argparse.ArgumentParser,
    *,
    many: bool = False,
    only: Sequence[str] | None = None,
    defaults: Mapping[str, Sequence[Any]] | None = None,
) -> None:
    """One option per controller setting (``fmu_controller.settings``: ``--controller``,
    ``--ts``, ``--delay-samples`` ...), its type, choices and help from the setting.

    ``many``: each takes several values (a sweep axis), default ``defaults[name]`` or the
    setting's default; else one value, default the scenario's. ``only``: these settings.
    The value lands in ``args.<setting name>`` (``args.Ts``).
    """
    for s in SETTINGS:
        if only is not None and s.name not in only:
            continue
        if s.choices is not None:
            kind: dict[str, Any] = {"choices": s.choices}
        elif s.bounds is None:  # a Boolean: 0/1 as an axis, a flag alone
            kind = {"type": int, "choices": (0, 1)} if many else {"action": "store_true"}
        elif s.bounds.integer and s.bounds.high is not None and s.bounds.high - s.bounds.low <= 9:
            kind = {"type": int, "choices": range(int(s.bounds.low), int(s.bounds.high) + 1)}
        elif s.bounds.integer:
            kind = {"type": int, "metavar": "N"}
        else:
            kind = {"type": float, "metavar": "X"}
        if many:
            shown = (defaults or {}).get(s.name, [s.default])
            default = " ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in shown)
            extra = {"nargs": "+", "default": list(shown)}
            note = f"; several values: one run each (default: {default})"
        else:
            extra, note = {"default": None}, " (default: the scenario's)"
        help_text = f"{s.description}; {s.requirement()}{note}".replace("%", "%%")
        p.add_argument(s.option, dest=s.name, help=help_text, **kind, **extra)


def setting_axes(args: argparse.Namespace) -> dict[str, list[Any]]:
    """The sweep axes of the setting options a command has (``add_settings(many=True)``)."""
    return {s.name: list(getattr(args, s.name)) for s in SETTINGS if hasattr(args, s.name)}


def check_setting_axes(args: argparse.Namespace, names: Sequence[str]) -> str | None:
    """The first value of the options ``names`` out of its setting's range, as a message
    naming the option; None if all are fine."""
    for name in names:
        s = SETTING[name]
        for value in getattr(args, name):
            try:
                s.check(value)
            except ValueError as exc:
                return f"{s.option}: {exc}"
    return None


def scenario_from_args(args: argparse.Namespace):
    """``args.scenario`` loaded, with every override the command has: its setting options
    (``add_settings``), SCENARIO_OPTIONS it defines and sets (None: not given) and
    ``--param NAME=VALUE``."""
    from cosim.experiments.scenarios import load_scenario

    names = [*(s.name for s in SETTINGS), *SCENARIO_OPTIONS]
    changes: dict = {n: getattr(args, n) for n in names if getattr(args, n, None) is not None}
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


def execution(args: argparse.Namespace):
    """How a study command's runs execute (``cosim.experiments.pipeline.Execution``):
    the options of ``add_engine_options`` and ``--quiet``."""
    from cosim.experiments.pipeline import Execution

    tls = None
    files = (args.tls_ca_file, args.tls_cert, args.tls_key)
    if any(f is not None for f in files):
        from cosim.experiments.cluster import TLS

        tls = TLS(*files)
    return Execution(
        fmu_dir=args.fmu_dir,
        cache=args.cache,
        jobs=args.jobs,
        batch_size=getattr(args, "batch_size", None),
        run_timeout=args.run_timeout,
        progress=not args.quiet,
        scheduler=args.scheduler,
        tls=tls,
    )


def page_targets(args: argparse.Namespace, page: str, figures: str) -> tuple[Path, Path]:
    """(page, figure directory) of a study command: ``--doc`` or ``OUT/<page>``, and
    ``--figures`` or ``figures/<figures>`` next to the page."""
    doc = Path(args.doc) if args.doc else Path(args.out) / page
    return doc, Path(args.figures) if args.figures else doc.parent / "figures" / figures


def page_info(data: dict) -> dict:
    """What a study page states about its invocation, from the pipeline's data."""
    info = data["info"]
    keys = ("runs", "computed", "failed", "jobs", "engine")
    return {k: info[k] for k in keys} | {"wall_time_s": info["sweep_wall_time_s"]}


def summary_line(data: dict, target: object) -> str:
    """``N runs (C cached), F failed, T s -> target`` of an executed plan."""
    info = data["info"]
    return (
        f"{info['runs']} runs ({info['cached']} cached), {info['failed']} failed, "
        f"{info['sweep_wall_time_s']:.1f} s -> {target}"
    )


def report_failures(data: dict) -> int:
    """Print every failed run of an executed plan, naming it and its reason, on stderr;
    the exit code: 1 if any failed, else 0."""
    from cosim.experiments.pipeline import failure_lines

    for line in failure_lines(data["failed"]):
        print(line, file=sys.stderr)
    return 1 if data["failed"] else 0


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
    --batch-size, --run-timeout, --scheduler and its --tls-* files."""
    from cosim.engine import ENGINES

    p.add_argument(
        "--jobs",
        type=int,
        help="worker processes of the local pool (default: the machine's cores; not with "
        "--scheduler)",
    )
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
    add_cluster_options(p)


def add_cluster_options(p: argparse.ArgumentParser) -> None:
    """``--scheduler`` and the ``--tls-*`` files (part of ``add_engine_options``; read
    by ``execution``)."""
    cluster = p.add_argument_group(
        "cluster", "run on dask.distributed instead of the local pool (docs/cluster.md)"
    )
    cluster.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="local:N starts N local worker processes (listening on 127.0.0.1 only); "
        "tls://HOST:PORT is a running dask scheduler, reached over TLS (tcp:// only to "
        "127.0.0.1 or localhost); the workers need the package only: the FMUs and "
        "scenario files are sent to them with their SHA-256",
    )
    for option, what in (
        ("--tls-ca-file", "the CA certificate the scheduler's certificate is checked against"),
        ("--tls-cert", "this client's certificate"),
        ("--tls-key", "this client's private key"),
    ):
        cluster.add_argument(
            option,
            metavar="PEM",
            help=f"with a tls:// scheduler: {what} (default: dask's configuration, "
            "distributed.comm.tls.*)",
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
    add_settings(p)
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
