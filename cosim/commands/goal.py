"""``cosim benchmark-goal``: random scenarios with obstacles in the way of the goal, every
variant in continuous time and sampled, ``DIR/goal-reaching.md`` with its data and figures."""

from __future__ import annotations

import argparse

from cosim.commands.common import (
    add_cluster_options,
    add_fmu_dir,
    add_settings,
    check_setting_axes,
    execution,
    fail,
    report_failures,
)
from fmu_controller.settings import SETTING

#: The sampled runs' axes (continuous time is always run besides).
TIMING = ("Ts", "delay_samples")
#: Allowed range of --n and of the obstacle counts (0: the control group).
MAX_OBSTACLES_DRAWN = 3


def _check(args: argparse.Namespace) -> str | None:
    """The first bad argument, as a message naming the option and its range; None if fine."""
    from cosim.experiments.goal_benchmark import check_variants

    if args.n < 1:
        return f"--n must be an integer >= 1, got {args.n}"
    bad = [k for k in args.obstacles if not 0 <= k <= MAX_OBSTACLES_DRAWN]
    if bad:
        return f"--obstacles must be integers in 0..{MAX_OBSTACLES_DRAWN}, got {bad[0]}"
    bad = check_setting_axes(args, TIMING)
    if bad:
        return bad + " (continuous time is always run)"
    if args.stop_time is not None and not args.stop_time > 0.0:
        return f"--stop-time must be > 0 s, got {args.stop_time}"
    if args.jobs is not None and args.jobs < 1:
        return f"--jobs must be an integer >= 1, got {args.jobs}"
    if args.run_timeout is not None and not args.run_timeout > 0.0:
        return f"--run-timeout must be > 0 s, got {args.run_timeout}"
    if args.variants is not None:
        try:
            check_variants(args.variants)
        except ValueError as exc:
            return f"--variants: {exc}"
    bad = [w for w in args.weights or () if not w > 0.0]
    if bad:
        return f"--weights must be > 0, got {bad[0]}"
    return None


def reproducing_argv(args: argparse.Namespace) -> list[str]:
    """The command that draws and runs the same benchmark, every choice spelled out."""
    from cosim.experiments.goal_defaults import STOP_TIME

    argv = ["cosim", "benchmark-goal", "--n", str(args.n), "--obstacles"]
    argv += [str(k) for k in dict.fromkeys(args.obstacles)]
    argv += [SETTING["Ts"].option, *(f"{t:g}" for t in args.Ts)]
    argv += [SETTING["delay_samples"].option, *map(str, dict.fromkeys(args.delay_samples))]
    if args.variants is not None:
        argv += ["--variants", *args.variants]
    if args.weights:
        argv += ["--weights", *(f"{w:g}" for w in dict.fromkeys(args.weights))]
    argv += ["--seed", str(args.seed), "--stop-time", f"{args.stop_time or STOP_TIME:g}"]
    return [*argv, "--engine", args.engine, "--out", str(args.out)]


def _cmd_benchmark_goal(args: argparse.Namespace) -> int:
    """Draw, run (cached in OUT/cache), write OUT/goal_benchmark.json, the page, figures."""
    from pathlib import Path

    from cosim.experiments.goal_benchmark import (
        STOP_TIME,
        DrawError,
        data_path,
        run_benchmark,
    )
    from cosim.reports.goal_page import command_line, write_page

    out = Path(args.out)
    if args.render_only:
        try:
            page = write_page(out)
        except (OSError, ValueError, KeyError) as exc:
            return fail("benchmark-goal", exc, 2)
        print(f"{data_path(out)} -> {page}")
        return 0
    problem = _check(args)
    if problem is not None:
        return fail("benchmark-goal", problem, 2)
    try:
        data = run_benchmark(
            out,
            n=args.n,
            obstacles=list(dict.fromkeys(args.obstacles)),
            Ts=args.Ts,
            delays=list(dict.fromkeys(args.delay_samples)),
            variants=args.variants,
            seed=args.seed,
            stop_time=args.stop_time or STOP_TIME,
            engine=args.engine,
            how=execution(args),
            command=command_line(reproducing_argv(args)),
            weights=args.weights or (),
        )
    except (DrawError, ValueError, OSError, RuntimeError) as exc:
        return fail("benchmark-goal", exc, 2)
    page = write_page(out)
    info = data["info"]
    print(
        f"{info['runs']} runs ({info['cached']} cached), {info['failed']} failed, "
        f"{info['wall_time_s']:.1f} s -> {page}, {data_path(out)}"
    )
    return report_failures(data)


def add_benchmark_goal(subparsers: argparse._SubParsersAction) -> None:
    from cosim.engine import ENGINES
    from cosim.experiments.goal_defaults import (
        BASE_VARIANTS,
        DEFAULT_DELAYS,
        DEFAULT_N,
        DEFAULT_OBSTACLES,
        DEFAULT_TS,
        SAMPLED_VARIANTS,
        STOP_TIME,
        WEIGHT_VARIANTS,
    )

    p = subparsers.add_parser(
        "benchmark-goal",
        help="goal-reaching benchmark: random obstacles in the way, qp against qp+detour "
        "and the faded barrier (continuous and sampled); OUT/goal-reaching.md",
    )
    p.add_argument(
        "--n",
        type=int,
        default=DEFAULT_N,
        help=f"scenarios per obstacle count (>= 1; default {DEFAULT_N})",
    )
    p.add_argument(
        "--obstacles",
        nargs="+",
        type=int,
        default=list(DEFAULT_OBSTACLES),
        help=f"obstacle counts in the way, 0..{MAX_OBSTACLES_DRAWN} (0: the control group, "
        f"one far-away obstacle; default: {' '.join(map(str, DEFAULT_OBSTACLES))})",
    )
    add_settings(
        p, many=True, only=TIMING, defaults={"Ts": DEFAULT_TS, "delay_samples": DEFAULT_DELAYS}
    )
    p.add_argument(
        "--variants",
        nargs="+",
        help="QP variants (qp is always run, the baseline): e.g. qp+detour, qp+margin, "
        "qp+margin+predict+detour; default: "
        f"{' '.join(BASE_VARIANTS)} everywhere and {' '.join(SAMPLED_VARIANTS)} at the sampled "
        "points with d > 0",
    )
    p.add_argument(
        "--weights",
        nargs="+",
        type=float,
        metavar="H",
        help="run the same scenarios again with H_v = H_omega = H (> 0) for each H, at the "
        f"sampled points, with {' '.join(WEIGHT_VARIANTS)}: the page's table of H x barrier "
        "(default: none; the benchmark's own H is 1)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the drawn scenarios (default 0)")
    p.add_argument(
        "--stop-time", type=float, help=f"stop time of every run in s (> 0; default {STOP_TIME:g})"
    )
    p.add_argument("--jobs", type=int, help="worker processes (default: the machine's cores)")
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="native",
        help="co-simulation master of the sampled runs: native (the C batch master, the "
        "default) or fmpy",
    )
    p.add_argument("--cache", help="run cache directory (default: OUT/cache)")
    p.add_argument(
        "--run-timeout",
        type=float,
        metavar="SECONDS",
        help="wall-clock budget of each run (> 0): a run over it is a failed row, not cached "
        "(default: none; continuous-time references stop at 60 s)",
    )
    add_fmu_dir(p)
    add_cluster_options(p)
    p.add_argument(
        "--render-only",
        action="store_true",
        help="re-render OUT/goal-reaching.md and its figures from OUT/goal_benchmark.json "
        "(nothing run)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or progress lines")
    p.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="output directory: goal_benchmark.json, goal-reaching.md, figures/, scenarios/, "
        "cache/",
    )
    p.set_defaults(func=_cmd_benchmark_goal)
