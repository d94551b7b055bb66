"""``cosim certify``: the largest sample period whose violation probability is certified,
per scenario, variant and delay; OUT/certify.md with its data and figures."""

from __future__ import annotations

import argparse
from pathlib import Path

from cosim.commands.common import add_engine_options, add_settings, execution, fail


def _cmd_certify(args: argparse.Namespace) -> int:
    """Run the sequential test of every grid point (cached, resumable), then the page."""
    from cosim.experiments.certify import certify
    from cosim.experiments.ic_region import RegionError
    from cosim.experiments.sequential import SequentialTest
    from cosim.reports.certify_page import write_page

    out = Path(args.out)
    if args.render_only:
        try:
            page = write_page(out)
        except (OSError, ValueError, KeyError) as exc:
            return fail("certify", exc, 2)
        print(f"wrote {page}")
        return 0
    try:
        test = SequentialTest(args.target, args.confidence, args.batch, args.max_runs)
        data = certify(
            args.scenario,
            out,
            variants=args.variants,
            delays=args.delay_samples,
            ts_grid=args.Ts,
            test=test,
            seed=args.seed,
            engine=args.engine or "native",
            stop_time=args.stop_time,
            lookahead=args.lookahead,
            how=execution(args),
            log=None if args.quiet else print,
        )
    except (ValueError, RegionError, OSError, RuntimeError) as exc:
        return fail("certify", exc, 2)
    page = write_page(out)
    for g in data["groups"]:
        ts = g["largest_certified_Ts"]
        shown = "none" if ts is None else f"{ts * 1e3:g} ms"
        print(
            f"{Path(g['scenario']).stem} {g['variant']} d = {g['delay_samples']}: "
            f"largest certified Ts {shown} ({g['runs']} runs)"
        )
    failed = [f for p in data["points"] for f in p["failed"]]
    for p in data["points"]:
        for f in p["failed"]:
            print(f"failed: {p['scenario']} {p['variant']} Ts = {p['Ts']:g}: {f}")
    print(f"{data['info']['runs']} runs -> {page}")
    return 1 if failed else 0


def add_certify(subparsers: argparse._SubParsersAction) -> None:
    from cosim.experiments.certify_defaults import (
        DEFAULT_DELAYS,
        DEFAULT_TS_GRID,
        DEFAULT_VARIANTS,
    )

    p = subparsers.add_parser(
        "certify",
        help="the largest sample period whose violation probability is certified below a "
        "target (sequential test, runs stop when the answer is known); OUT/certify.md",
    )
    p.add_argument(
        "--scenario", nargs="+", default=["example1", "example2"], help="scenarios (names or TOML)"
    )
    p.add_argument(
        "--variants",
        nargs="+",
        default=list(DEFAULT_VARIANTS),
        help=f"study variants (default: {' '.join(DEFAULT_VARIANTS)})",
    )
    add_settings(p, many=True, only=("delay_samples",), defaults={"delay_samples": DEFAULT_DELAYS})
    p.add_argument(
        "--ts-grid",
        dest="Ts",
        nargs="+",
        type=float,
        default=list(DEFAULT_TS_GRID),
        metavar="TS",
        help="the sample periods (s) of the grid "
        f"(default: {' '.join(f'{t:g}' for t in DEFAULT_TS_GRID)})",
    )
    p.add_argument("--target", type=float, default=0.01, help="claim P(violation) <= TARGET")
    p.add_argument("--confidence", type=float, default=0.95, help="confidence of each claim")
    p.add_argument("--batch", type=int, default=50, help="runs between refutation looks")
    p.add_argument(
        "--max-runs", type=int, default=3000, help="runs after which a point is undecided"
    )
    p.add_argument(
        "--lookahead", type=int, default=2, help="undecided points per group run at a time"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random initial states")
    p.add_argument("--stop-time", type=float, help="stop time of every run (default: scenario's)")
    add_engine_options(p)
    p.add_argument(
        "--render-only", action="store_true", help="the page from OUT/certify.json alone"
    )
    p.add_argument("--quiet", action="store_true", help="no progress")
    p.add_argument("--out", default="out/certify", help="everything it writes (out/certify)")
    p.set_defaults(func=_cmd_certify)
