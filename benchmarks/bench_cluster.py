"""Scaling on a dask cluster: median wall time of one plan on 1 worker against 2.

The plan: both examples x nominal, pmn, qp x Ts = 5, 10, 20 ms x d = 0, 1, stop time 8 s
(36 runs; ``--engine fmpy`` and ``--stop-time 8`` by default). Each setting is one cluster of
``--scheduler local:N`` (``cosim.experiments.cluster``: N worker processes with one thread
each, the FMUs shipped as bytes), started and warmed up by a run outside the timing; then
every repetition executes the whole plan through the study pipeline with an empty cache
(``cosim.experiments.pipeline.execute``), timed from the call to its return. For reference,
the local process pool (``--jobs 1`` and ``--jobs 2``: the scaling the machine allows)
runs the same plan. The settings take turns within
each repetition, so a machine's changing load falls on all of them alike. Prints the
medians, the runs per second, the median time of one run inside its worker (it grows when
the cores are shared) and the ratio of 1 worker to 2 (the speed-up; at most the number of
free cores: the load average is printed at the start and the end).
Run: ``.venv/bin/python benchmarks/bench_cluster.py [REPETITIONS] [--engine native]
[--stop-time S]`` (default 5 repetitions).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from cosim.experiments.pipeline import Execution, Plan, execute
from cosim.experiments.sweep import RunConfig

ROOT = Path(__file__).resolve().parents[1]
FMU_DIR = ROOT / "build" / "fmus"


def plan(engine: str, stop_time: float) -> Plan:
    configs = [
        RunConfig.of(sc, controller=ctl, Ts=ts, delay_samples=d, stop_time=stop_time, engine=engine)
        for sc in ("example1", "example2")
        for ctl in ("nominal", "pmn", "qp")
        for ts in (5e-3, 1e-2, 2e-2)
        for d in (0, 1)
    ]
    return Plan("bench", configs)


def warm_up(how: Execution, tmp: Path) -> None:
    """One short run: starts the cluster, imports the package there, ships the FMUs."""
    warm = Plan("warm", [RunConfig.of("example1", controller="qp", Ts=0.02, stop_time=0.5)])
    execute(warm, tmp / "warm", how)


def timed(how: Execution, the_plan: Plan, tmp: Path) -> tuple[float, float]:
    """(wall seconds of the plan with an empty cache, the summed run times of its rows)."""
    how.cache = tmp / "cache"
    start = time.perf_counter()
    data = execute(the_plan, tmp / "out", how)
    wall = time.perf_counter() - start
    assert not data["failed"] and data["info"]["computed"] == len(the_plan.configs)
    return wall, sum(r["wall_time_s"] for r in data["rows"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("repetitions", type=int, nargs="?", default=5)
    parser.add_argument("--engine", default="fmpy", choices=("fmpy", "native"))
    parser.add_argument("--stop-time", type=float, default=8.0)
    args = parser.parse_args()
    the_plan = plan(args.engine, args.stop_time)
    n = len(the_plan.configs)
    print(
        f"{n} runs per repetition, engine {args.engine}, {os.cpu_count()} cores, load average "
        f"{os.getloadavg()[0]:.1f} at the start"
    )
    settings = {
        "local:1 (1 dask worker)": Execution(FMU_DIR, scheduler="local:1", progress=False),
        "local:2 (2 dask workers)": Execution(FMU_DIR, scheduler="local:2", progress=False),
        "process pool, --jobs 1": Execution(FMU_DIR, jobs=1, progress=False),
        "process pool, --jobs 2": Execution(FMU_DIR, jobs=2, progress=False),
    }
    walls: dict[str, list[float]] = {name: [] for name in settings}
    busy: dict[str, list[float]] = {name: [] for name in settings}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for name, how in settings.items():
                warm_up(how, Path(tmp) / name)
            for i in range(args.repetitions):  # interleaved: each setting sees the same load
                for name, how in settings.items():
                    wall, runs = timed(how, the_plan, Path(tmp) / name / str(i))
                    walls[name].append(wall)
                    busy[name].append(runs)
    finally:
        for how in settings.values():
            how.close()
    medians = {name: statistics.median(t) for name, t in walls.items()}
    for name, times in walls.items():
        print(
            f"{name:26s} median {medians[name]:6.2f} s ({min(times):.2f}-{max(times):.2f} s), "
            f"{n / medians[name]:5.1f} runs/s, run time per run "
            f"{statistics.median(busy[name]) / n:.3f} s"
        )
    print(f"load average {os.getloadavg()[0]:.1f} at the end (other processes share the cores)")
    one, two = medians["local:1 (1 dask worker)"], medians["local:2 (2 dask workers)"]
    print(f"ratio 1 worker / 2 workers: {one / two:.2f}")
    pool1, pool2 = medians["process pool, --jobs 1"], medians["process pool, --jobs 2"]
    print(f"ratio --jobs 1 / --jobs 2 (the machine's own scaling): {pool1 / pool2:.2f}")
    print(f"ratio 2 dask workers / process pool of 2: {two / pool2:.2f}")


if __name__ == "__main__":
    main()
