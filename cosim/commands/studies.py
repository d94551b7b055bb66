"""``cosim sweep``, ``study``, ``report``, ``coupling-study``, ``demo``: grids of runs."""

from __future__ import annotations

import argparse
from pathlib import Path

from cosim.commands.common import (
    add_engine_options,
    add_fmu_dir,
    add_settings,
    execution,
    fail,
    page_info,
    page_targets,
    report_failures,
    setting_axes,
    summary_line,
)
from fmu_controller.settings import SETTINGS
from fmu_controller.vocabulary import EXAMPLES, MODES

#: Default sample periods of ``cosim sweep`` (s; 0 is the continuous-time reference).
SWEEP_TS = (1e-3, 1e-2)


def _cmd_sweep(args: argparse.Namespace) -> int:
    """A grid of co-simulations: sweep.csv, sweep.json, figures and the data into OUT."""
    from cosim.engine.timing import COUPLINGS
    from cosim.experiments.pipeline import Plan, execute
    from cosim.experiments.sweep import ENGINES, SweepGrid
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
    out = Path(args.out)
    how = execution(args)
    try:
        data = execute(Plan("sweep", grid.configs()), out, how)
    except (ValueError, OSError, RuntimeError) as exc:
        return fail("sweep", exc, 2)
    write_sweep_outputs(out, data["rows"], how.cache or out / "cache")  # figures if changed
    print(summary_line(data, out / "sweep.csv"))
    return report_failures(data)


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
    """The sample-rate study: its runs, OUT/sample-rate-study.md (or ``--doc``), its
    figures and the data it is rendered from (``--render-only``: the page from its stored
    data alone, nothing run)."""
    from dataclasses import replace

    from cosim.experiments.pipeline import Plan, execute
    from cosim.experiments.plans import study_configs
    from cosim.experiments.sweep import ENGINES
    from cosim.reports.study import study_data_path, write_study, write_study_page, write_sweep

    if args.random_ics:
        return _statistical_study(args)
    if args.scenario:
        return _user_study(args)
    doc, figures = page_targets(args, "sample-rate-study.md", "study")
    if args.render_only:
        try:
            doc = write_study_page(doc)
        except (OSError, ValueError, KeyError) as exc:
            return fail("study", exc, 2)
        print(f"{study_data_path(doc)} -> {doc}")
        return 0
    engine = args.engine or ENGINES[0]
    out = Path(args.out)
    plan = Plan("study", [replace(c, engine=engine) for c in study_configs()])
    try:
        data = execute(plan, out, execution(args))
    except (ValueError, OSError, RuntimeError) as exc:
        return fail("study", exc, 2)
    write_sweep(out, data["rows"])
    doc = write_study(doc, data["rows"], figures, page_info(data))
    print(summary_line(data, f"{doc}, {study_data_path(doc)}"))
    return report_failures(data)


def add_study(subparsers: argparse._SubParsersAction) -> None:
    from cosim.experiments.study_defaults import STUDY_DELAYS, STUDY_TS

    p = subparsers.add_parser("study", help="the sample-rate study: sweep + docs page")
    p.add_argument(
        "--out",
        default="out/study",
        help="everything the study writes: the runs' data, sweep.csv, sweep.json, the cache "
        "and (unless --doc) the page and its figures (default: out/study)",
    )
    p.add_argument(
        "--doc",
        metavar="PAGE.md",
        help="write the page here instead of OUT (the project's own: docs/sample-rate-study.md, "
        "with --random-ics docs/statistical-study.md); its data goes next to it as .json",
    )
    p.add_argument(
        "--figures",
        metavar="DIR",
        help="figure directory of the page (default: figures/study, with --random-ics "
        "figures/statistics, next to the page)",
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
        "--certify",
        action="store_true",
        help="with --random-ics: also certify every grid point by the sequential test "
        "(cosim certify, docs/certify.md; its first runs are the study's) and show the "
        "largest certified Ts with the runs behind it",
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
    from cosim.experiments.pipeline import Plan, execute
    from cosim.experiments.plans import sweep_configs
    from cosim.experiments.sweep import ENGINES
    from cosim.reports.study import write_report, write_sweep

    engine = args.engine or ENGINES[0]
    out = Path(args.out)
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
        data = execute(Plan("sweep", configs), out, execution(args))
    except (ValueError, OSError, RuntimeError) as exc:
        return fail("study", exc, 2)
    write_sweep(out, data["rows"])
    doc = write_report(out, data["rows"])
    print(summary_line(data, doc))
    return report_failures(data)


def _statistical_study(args: argparse.Namespace) -> int:
    """``cosim study --random-ics N``: the runs (every row streamed to
    OUT/statistics-rows.jsonl), OUT/statistical-study.md (or ``--doc``) and its data."""
    from cosim.experiments.ic_region import RegionError
    from cosim.experiments.pipeline import Plan, execute
    from cosim.experiments.plans import stats_configs
    from cosim.reports.statistics import data_path, write_statistics, write_statistics_page

    doc, figures = page_targets(args, "statistical-study.md", "statistics")
    if args.render_only:
        try:
            doc = write_statistics_page(doc)
        except (OSError, ValueError, KeyError) as exc:
            return fail("study", exc, 2)
        print(f"{data_path(doc)} -> {doc}")
        return 0
    engine = args.engine or "native"
    keep = ("scenario", *(s.name for s in SETTINGS))
    keep += ("violated", "complete", "converged", "undesirable_equilibrium", "stuck", "t_rho_001")
    try:
        configs = stats_configs(args.random_ics, args.seed, engine)
        plan = Plan("statistics", configs, {"seed": args.seed}, batch_scale=4, keep=keep)
        data = execute(plan, Path(args.out), execution(args))
    except (RegionError, ValueError, OSError, RuntimeError) as exc:
        return fail("study", exc, 2)
    info = page_info(data) | {"seed": args.seed}
    certified = None
    if args.certify:  # the sequential test on the same grid, its first runs these
        from cosim.experiments import plans
        from cosim.experiments.certify import certify
        from cosim.experiments.sequential import SequentialTest
        from cosim.reports.statistics import LEVEL, TARGET

        how = execution(args)
        how.cache = how.cache or Path(args.out) / "cache"
        certified = certify(
            plans.EXAMPLES,
            Path(args.out) / "certify",
            variants=plans.STATS_VARIANTS,
            delays=plans.STATS_DELAYS,
            ts_grid=plans.STATS_TS,
            test=SequentialTest(TARGET, LEVEL),
            seed=args.seed,
            engine=engine,
            stop_on=(),  # run as the study's runs are, so that those are its first ones
            how=how,
            log=None if args.quiet else print,
        )
    doc = write_statistics(doc, data["rows"], figures, info, certified)
    print(summary_line(data, f"{doc}, {data_path(doc)}"))
    return report_failures(data)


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
    """OUT/coupling-study.md (or ``--doc``) and its data (``--render-only``: the page from
    the data)."""
    from cosim.experiments.pipeline import Execution, Plan, execute
    from cosim.experiments.plans import coupling_configs
    from cosim.reports import coupling_study

    doc = Path(args.doc) if args.doc else Path(args.out) / coupling_study.PAGE
    try:
        if args.render_only:
            print(f"wrote {coupling_study.render_page(doc)}")
            return 0
        how = Execution(fmu_dir=args.fmu_dir, jobs=args.jobs, progress=not args.quiet)
        data = execute(Plan("coupling", coupling_configs()), Path(args.out), how)
    except (OSError, ValueError, KeyError, RuntimeError) as exc:
        return fail("coupling-study", exc, 2)
    print(f"wrote {coupling_study.write(coupling_study.coupling_rows(data['rows']), doc)}")
    return report_failures(data)


def add_coupling_study(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "coupling-study", help="verdict and min h under Gauss-Seidel and Jacobi coupling"
    )
    p.add_argument("--render-only", action="store_true", help="re-render from the stored data")
    add_fmu_dir(p)
    p.add_argument("--jobs", type=int, help="worker processes (default: the machine's cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or progress lines")
    p.add_argument(
        "--out",
        default="out/coupling",
        help="everything it writes: the runs' data, the cache and (unless --doc) the page "
        "(default: out/coupling)",
    )
    p.add_argument(
        "--doc",
        metavar="PAGE.md",
        help="write the page here instead (the project's: docs/coupling-study.md); its data "
        "goes next to it as .json",
    )
    p.set_defaults(func=_cmd_coupling_study)


def _cmd_demo(args: argparse.Namespace) -> int:
    """Both examples, three controllers, sampled vs continuous, the deadlock remedy: the
    demo plan's runs (recorded into OUT/runs), then OUT/report.md from them."""
    from cosim.experiments.pipeline import Execution, Plan, execute
    from cosim.experiments.plans import demo_configs
    from cosim.reports.demo import write_demo

    out = Path(args.out)
    info = {"periods": list(args.Ts), "stop_time": args.stop_time}
    plan = Plan("demo", demo_configs(args.Ts, args.stop_time), info, record=True)
    how = Execution(fmu_dir=args.fmu_dir, jobs=args.jobs, progress=not args.quiet)
    try:
        data = execute(plan, out, how)
        print(f"FMUs: {', '.join(data['info']['fmus'].values())}")
        print(summary_line(data, out / "runs"))
        write_demo(out)
    except Exception as exc:  # a message naming the problem, not a traceback
        return fail("demo", f"{type(exc).__name__}: {exc}", 1)
    report_failures(data)
    return 0


def add_demo(subparsers: argparse._SubParsersAction) -> None:
    from cosim.experiments.demo_defaults import DEMO_PERIODS

    p = subparsers.add_parser("demo", help="the demo: out/report.md")
    p.add_argument("--out", default="out", help="output directory (default: out)")
    add_settings(p, many=True, only=("Ts",), defaults={"Ts": DEMO_PERIODS})
    add_fmu_dir(p)
    p.add_argument("--jobs", type=int, help="processes for the references")
    p.add_argument("--stop-time", type=float, help="shorter runs (default: the scenarios')")
    p.add_argument("--quiet", action="store_true", help="no progress bar or progress lines")
    p.set_defaults(func=_cmd_demo)
