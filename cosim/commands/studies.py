"""``cosim sweep``, ``study``, ``report``, ``coupling-study``, ``demo``: grids of runs."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosim.commands.common import (
    add_engine_options,
    add_fmu_dir,
    add_settings,
    fail,
    setting_axes,
)
from fmu_controller.settings import SETTINGS
from fmu_controller.vocabulary import EXAMPLES, MODES

#: Default sample periods of ``cosim sweep`` (s; 0 is the continuous-time reference).
SWEEP_TS = (1e-3, 1e-2)


def _cmd_sweep(args: argparse.Namespace) -> int:
    """A grid of co-simulations: sweep.csv, sweep.json and figures into ``args.out``."""
    from cosim.engine.timing import COUPLINGS
    from cosim.experiments.sweep import BATCH_SIZE, ENGINES, SweepGrid, run_sweep
    from cosim.reports.study import prepare_runner
    from cosim.reports.sweep_outputs import write_sweep_outputs

    grid = SweepGrid(
        scenarios=args.scenario,
        settings=setting_axes(args),
        latency_steps=args.latency_steps,
        eps=args.eps or (None,),
        random_ics=args.random_ics,
        seed=args.seed,
        stop_time=args.stop_time,
        engine=args.engine or ENGINES[0],
        coupling=args.coupling or COUPLINGS[0],
    )
    try:
        configs = grid.configs()
        for cfg in configs:
            cfg.scenario_object()  # validate every configuration before running any
        run, versions = prepare_runner(args.fmu_dir)
    except (ValueError, OSError) as exc:
        print(f"cosim sweep: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    cache = args.cache or out / "cache"
    result = run_sweep(
        configs,
        cache,
        jobs=args.jobs,
        progress=not args.quiet,
        versions=versions,
        run=run,
        batch_size=args.batch_size or BATCH_SIZE[grid.engine],
        run_timeout=args.run_timeout,
    )
    write_sweep_outputs(out, result.rows, cache)  # the figures drawn again only if changed
    print(
        f"{len(result.rows)} runs ({result.cached} cached), {len(result.failed)} failed, "
        f"{result.wall_time_s:.1f} s -> {out / 'sweep.csv'}"
    )
    for failure in result.failed:
        print(f"failed: {failure}", file=sys.stderr)
    return 1 if result.failed else 0


def add_sweep(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("sweep", help="run a grid of co-simulations (parallel, resumable)")
    p.add_argument(
        "--scenario",
        nargs="+",
        default=list(EXAMPLES),
        help="scenarios: shipped names or TOML files (default: example1 example2)",
    )
    add_settings(p, many=True, defaults={"controller": MODES, "Ts": SWEEP_TS})
    p.add_argument(
        "--latency-steps",
        nargs="+",
        type=int,
        default=[0],
        help="transport latencies L in communication steps (default: 0)",
    )
    p.add_argument("--eps", nargs="+", type=float, help="eps values (default: the scenario's)")
    p.add_argument(
        "--random-ics",
        type=int,
        default=0,
        help="N random initial states inside the safe set per scenario",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random initial states")
    p.add_argument("--stop-time", type=float, help="stop time in s (default: the scenario's)")
    add_engine_options(p)
    p.add_argument(
        "--coupling",
        help="coupling order of every run: gauss-seidel (default) or jacobi (as `cosim run "
        "--coupling`; part of the cache key)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or progress lines")
    p.add_argument("--out", default="out/sweep", help="output directory (default: out/sweep)")
    p.set_defaults(func=_cmd_sweep)


def _cmd_study(args: argparse.Namespace) -> int:
    """The default sweep, docs/sample-rate-study.md and the data it is rendered from
    (``--render-only``: the page from its stored data alone, nothing run)."""
    import os
    from dataclasses import replace

    from cosim.experiments.sweep import BATCH_SIZE, ENGINES, run_sweep
    from cosim.reports.study import (
        prepare_runner,
        study_configs,
        study_data_path,
        write_study,
        write_study_page,
        write_sweep,
    )

    if args.random_ics:
        return _statistical_study(args)
    if args.scenario:
        return _user_study(args)
    if args.render_only:
        try:
            doc = write_study_page(args.doc)
        except (OSError, ValueError, KeyError) as exc:
            return fail("study", exc, 2)
        print(f"{study_data_path(doc)} -> {doc}")
        return 0
    engine = args.engine or ENGINES[0]
    run, versions = prepare_runner(args.fmu_dir)
    out = Path(args.out)
    result = run_sweep(
        [replace(c, engine=engine) for c in study_configs()],
        args.cache or out / "cache",
        jobs=args.jobs,
        progress=not args.quiet,
        versions=versions,
        run=run,
        batch_size=args.batch_size or BATCH_SIZE[engine],
        run_timeout=args.run_timeout,
    )
    write_sweep(out, result.rows)
    computed = len(result.rows) - result.cached
    info = {
        "wall_time_s": result.wall_time_s,
        "runs": len(result.rows),
        "computed": computed,
        "failed": len(result.failed),
        "jobs": (args.jobs or os.cpu_count()) if computed else None,
        "engine": engine,
    }
    doc = write_study(args.doc, result.rows, args.figures, info)
    print(
        f"{len(result.rows)} runs ({result.cached} cached), {len(result.failed)} failed, "
        f"{result.wall_time_s:.1f} s -> {doc}, {study_data_path(doc)}"
    )
    return 1 if result.failed else 0


def add_study(subparsers: argparse._SubParsersAction) -> None:
    from cosim.reports.study_rows import STUDY_DELAYS, STUDY_TS

    p = subparsers.add_parser("study", help="the sample-rate study: sweep + docs page")
    p.add_argument("--out", default="out/study", help="sweep.csv, sweep.json, cache")
    p.add_argument(
        "--doc",
        default="docs/sample-rate-study.md",
        help="the page; its data (rows, info, figure paths) goes next to it as .json",
    )
    p.add_argument(
        "--figures",
        default="docs/figures/study",
        help="figure directory of the page (default: docs/figures/study)",
    )
    p.add_argument(
        "--render-only",
        action="store_true",
        help="re-render the page from its stored .json data (no runs, no figures)",
    )
    add_engine_options(p)
    p.add_argument(
        "--random-ics",
        type=int,
        nargs="?",
        const=200,
        default=0,
        metavar="N",
        help="the statistical study instead: N initial states per example and grid point "
        "(200 if N is omitted), docs/statistical-study.md",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random initial states")
    p.add_argument(
        "--stats-doc",
        default="docs/statistical-study.md",
        help="with --random-ics: the page to write (default: docs/statistical-study.md)",
    )
    p.add_argument(
        "--stats-figures",
        default="docs/figures/statistics",
        help="with --random-ics: its figure directory (default: docs/figures/statistics)",
    )
    p.add_argument(
        "--scenario",
        nargs="+",
        help="the study of these scenarios (shipped names or TOML files) instead: OUT/study.md "
        "with its figures (OUT/figures) and data (OUT/sweep.json, OUT/study.json)",
    )
    add_settings(
        p,
        many=True,
        only=("controller", "Ts", "delay_samples"),
        defaults={"controller": ["qp"], "Ts": STUDY_TS, "delay_samples": STUDY_DELAYS},
    )
    p.add_argument(
        "--variants",
        nargs="+",
        default=[],
        help="with --scenario: the robust variants (qp+margin, qp+predict, "
        "qp+margin+predict) and the deadlock remedy (qp+detour, with its continuous-time "
        "reference) too",
    )
    p.add_argument("--stop-time", type=float, help="with --scenario: override the stop time (s)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or progress lines")
    p.set_defaults(func=_cmd_study)


def _user_study(args: argparse.Namespace) -> int:
    """``cosim study --scenario FILE...``: the sweep of those scenarios and OUT/study.md."""
    from cosim.experiments.sweep import BATCH_SIZE, ENGINES, run_sweep
    from cosim.reports.study import (
        prepare_runner,
        sweep_configs,
        write_report,
        write_sweep,
    )

    engine = args.engine or ENGINES[0]
    try:
        configs = sweep_configs(
            args.scenario,
            args.controller,
            args.Ts,
            args.delay_samples,
            args.variants,
            engine,
            args.stop_time,
        )
        for cfg in configs:
            cfg.scenario_object()  # validate every configuration before running any
        run, versions = prepare_runner(args.fmu_dir)
    except (ValueError, OSError) as exc:
        return fail("study", exc, 2)
    out = Path(args.out)
    result = run_sweep(
        configs,
        args.cache or out / "cache",
        jobs=args.jobs,
        progress=not args.quiet,
        versions=versions,
        run=run,
        batch_size=args.batch_size or BATCH_SIZE[engine],
        run_timeout=args.run_timeout,
    )
    write_sweep(out, result.rows)
    doc = write_report(out, result.rows)
    print(
        f"{len(result.rows)} runs ({result.cached} cached), {len(result.failed)} failed, "
        f"{result.wall_time_s:.1f} s -> {doc}"
    )
    for failure in result.failed:
        print(
            f"failed: {failure['scenario']} {failure['controller']} Ts={failure['Ts']}: "
            f"{failure['error']}",
            file=sys.stderr,
        )
    return 1 if result.failed else 0


def _statistical_study(args: argparse.Namespace) -> int:
    """``cosim study --random-ics N``: the runs (rows streamed to OUT/statistics.jsonl,
    cached per batch), docs/statistical-study.md and its data."""
    import json
    import os

    from cosim.experiments.ic_region import RegionError
    from cosim.experiments.sweep import BATCH_SIZE, run_sweep
    from cosim.reports.statistics import (
        data_path,
        stats_configs,
        write_statistics,
        write_statistics_page,
    )
    from cosim.reports.study import prepare_runner

    if args.render_only:
        try:
            doc = write_statistics_page(args.stats_doc)
        except (OSError, ValueError, KeyError) as exc:
            return fail("study", exc, 2)
        print(f"{data_path(doc)} -> {doc}")
        return 0
    engine = args.engine or "native"
    try:
        configs = stats_configs(args.random_ics, args.seed, engine)
    except RegionError as exc:
        return fail("study", exc, 2)
    run, versions = prepare_runner(args.fmu_dir)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    keep = ("scenario", *(s.name for s in SETTINGS))
    keep += ("violated", "complete", "converged", "undesirable_equilibrium", "stuck", "t_rho_001")
    rows: list[dict] = []
    with (out / "statistics.jsonl").open("w", encoding="utf-8") as stream:

        def sink(_: int, row: dict) -> None:
            stream.write(json.dumps(row) + "\n")
            rows.append({k: row[k] for k in keep})

        result = run_sweep(
            configs,
            args.cache or out / "cache",
            jobs=args.jobs,
            progress=not args.quiet,
            versions=versions,
            run=run,
            batch_size=args.batch_size or 4 * BATCH_SIZE[engine],
            sink=sink,
            run_timeout=args.run_timeout,
        )
    computed = len(rows) - result.cached
    info = {
        "wall_time_s": result.wall_time_s,
        "runs": len(rows),
        "computed": computed,
        "failed": len(result.failed),
        "jobs": (args.jobs or os.cpu_count()) if computed else None,
        "engine": engine,
        "seed": args.seed,
    }
    doc = write_statistics(args.stats_doc, rows, args.stats_figures, info)
    print(
        f"{len(rows)} runs ({result.cached} cached), {len(result.failed)} failed, "
        f"{result.wall_time_s:.1f} s -> {doc}, {data_path(doc)}"
    )
    for failure in result.failed[:10]:
        print(f"failed: {failure}", file=sys.stderr)
    return 1 if result.failed else 0


def _cmd_report(args: argparse.Namespace) -> int:
    """The study page of an existing sweep: DIR/study.md from DIR/sweep.json."""
    import json

    from cosim.reports.study import write_report

    sweep = Path(args.sweep_dir) / "sweep.json"
    try:
        rows = json.loads(sweep.read_text(encoding="utf-8"))
        doc = write_report(args.sweep_dir, rows)
    except (OSError, ValueError, KeyError) as exc:
        return fail("report", exc, 2)
    print(f"{sweep} -> {doc}")
    return 0


def add_report(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "report", help="the study page (study.md, figures) of an existing sweep directory"
    )
    p.add_argument("sweep_dir", help="a directory with sweep.json (cosim sweep or study --out)")
    p.set_defaults(func=_cmd_report)


def _cmd_coupling_study(args: argparse.Namespace) -> int:
    """docs/coupling-study.md and its data (``--render-only``: the page from the data)."""
    from cosim.reports import coupling_study

    if args.render_only:
        print(f"wrote {coupling_study.render_page(args.root)}")
        return 0
    rows = coupling_study.coupling_rows(args.fmu_dir)
    print(f"wrote {coupling_study.write(rows, args.root)}")
    return 0


def add_coupling_study(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "coupling-study", help="verdict and min h under Gauss-Seidel and Jacobi coupling"
    )
    p.add_argument("--render-only", action="store_true", help="re-render from the stored data")
    add_fmu_dir(p)
    p.add_argument("--root", default=".", help="project root holding docs/ (default: .)")
    p.set_defaults(func=_cmd_coupling_study)


def _cmd_demo(args: argparse.Namespace) -> int:
    """Both examples, three controllers, sampled vs continuous: out/report.md."""
    from cosim.reports.demo import run_demo

    try:
        run_demo(
            args.out,
            periods=args.Ts,
            fmu_dir=args.fmu_dir,
            jobs=args.jobs,
            stop_time=args.stop_time,
        )
    except Exception as exc:  # a message naming the problem, not a traceback
        return fail("demo", f"{type(exc).__name__}: {exc}", 1)
    return 0


def add_demo(subparsers: argparse._SubParsersAction) -> None:
    from cosim.reports.demo import DEMO_PERIODS

    p = subparsers.add_parser("demo", help="the demo: out/report.md")
    p.add_argument("--out", default="out", help="output directory (default: out)")
    add_settings(p, many=True, only=("Ts",), defaults={"Ts": DEMO_PERIODS})
    add_fmu_dir(p)
    p.add_argument("--jobs", type=int, help="processes for the references")
    p.add_argument("--stop-time", type=float, help="shorter runs (default: the scenarios')")
    p.set_defaults(func=_cmd_demo)
