"""The native batch engine against the fmpy master, side by side in one run.

1. Runs per second on the built-in study grid (``cosim.experiments.plans.study_configs``,
   the co-simulations, Ts > 0), each engine with a fresh cache and the same worker pool
   size; the ratio.
2. The whole built-in study on the native engine (co-simulations and continuous
   references), fresh cache: its wall time.
3. The cost of one closed-loop step: the native master's loop (median over repeated
   20 s runs of Example 1, QP, Ts = h = 1 ms) against the bare C loop of the same two
   FMUs (``fmi_runtime/host/fmu_host.c --bench``: set inputs, get outputs, doStep of
   each FMU, no recording).

4. ``--large-sweep N``: instead, a sweep of N short native runs (Example 1, QP, random
   initial states, 0.05 s each) with its rows streamed to a file and cached per batch:
   its wall time and the peak resident memory of the master process and of the workers.

Run: ``.venv/bin/python benchmarks/bench_native.py [--jobs N] [--repeat R]
[--large-sweep N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import tempfile
from dataclasses import replace
from functools import partial
from pathlib import Path

from fmpy import read_model_description

from cosim.engine.master import Timing
from cosim.engine.native import NativeMaster
from cosim.experiments.pipeline import fmu_versions
from cosim.experiments.plans import study_configs
from cosim.experiments.run import controller_values, plant_values
from cosim.experiments.scenarios import load_scenario
from cosim.experiments.sweep import BATCH_SIZE, SweepGrid, run_one, run_sweep
from cosim.fmus import default_fmus
from fmi_runtime.host import build_c_host, host_args
from fmu_controller.vocabulary import CONTROL_NAMES, STATE_NAMES
from plants import start_parameter


def sweep_rate(configs, fmus, jobs: int, engine: str) -> tuple[float, float, list[dict]]:
    """(wall seconds, runs per second, rows) of the configurations on ``engine``, fresh
    cache."""
    run = partial(run_one, fmus={k: str(v) for k, v in fmus.items()})
    configs = [replace(c, engine=engine) for c in configs]
    with tempfile.TemporaryDirectory() as cache:
        result = run_sweep(
            configs,
            cache,
            jobs=jobs,
            run=run,
            versions=fmu_versions(fmus),
            batch_size=BATCH_SIZE[engine],
            progress=False,
        )
    assert not result.failed, result.failed[:1]
    return result.wall_time_s, len(configs) / result.wall_time_s, result.rows


def run_seconds(rows: list[dict], complete: bool) -> float:
    """Seconds spent in the runs (their ``wall_time_s``) that did / did not complete."""
    return sum(r["wall_time_s"] for r in rows if r["complete"] == complete)


def native_step_cost(fmus, repeat: int) -> tuple[float, int]:
    """(median seconds per step of the native loop, steps), Example 1, QP, Ts = h = 1 ms."""
    sc = load_scenario("example1").replace(controller="qp", Ts=1e-3, stop_time=20.0)
    timing = Timing(sc.stop_time, 1e-3, 1e-3)
    record = {"plant": (*STATE_NAMES, *CONTROL_NAMES)}
    with NativeMaster(fmus["controller"], fmus["plant"], record) as master:
        costs = [
            master.run(
                timing, controller_values=controller_values(sc), plant_values=plant_values(sc)
            ).info["loop_time_s"]
            / timing.n_steps
            for _ in range(repeat)
        ]
    return statistics.median(costs), timing.n_steps


def c_host_step_cost(fmus, n: int) -> float:
    """Median seconds of one closed-loop step (controller + plant) in the C host."""
    plant, ctrl = fmus["plant"], fmus["controller"]
    sc = load_scenario("example1")
    pv = {v.name: v.valueReference for v in read_model_description(plant).modelVariables}
    cv = {v.name: v.valueReference for v in read_model_description(ctrl).modelVariables}
    with tempfile.TemporaryDirectory() as tmp:
        exe = build_c_host(Path(tmp))
        args = [str(exe), "--plant", *host_args(plant), "--controller", *host_args(ctrl)]
        args += ["--bench", str(n), "--step", "0.001", "--set-controller", f"{cv['Ts']}=0.001"]
        for name, value in zip(STATE_NAMES, sc.initial_state, strict=True):
            args += ["--set-plant", f"{pv[start_parameter(name)]}={value!r}"]
            args += ["--p2c", f"{pv[name]}:{cv[name]}"]
        for name in CONTROL_NAMES:
            args += ["--c2p", f"{cv[name]}:{pv[name]}"]
        out = subprocess.run(args, capture_output=True, text=True, check=True).stdout
    fields = dict(f.split("=") for f in out.split())
    return (float(fields["median_ns"]) + float(fields["controller_median_ns"])) * 1e-9


def large_sweep(fmus, n: int, jobs: int) -> None:
    """N short runs streamed to disk; wall time and peak RSS (master, largest worker)."""
    grid = SweepGrid(
        scenarios=["example1"],
        settings={"controller": ["qp"], "Ts": [1e-2]},
        random_ics=n - 1,
        stop_time=0.05,
        engine="native",
    )
    run = partial(run_one, fmus={k: str(v) for k, v in fmus.items()})
    with tempfile.TemporaryDirectory() as tmp, open(Path(tmp) / "rows.jsonl", "w") as rows:
        result = run_sweep(
            grid.configs(),
            Path(tmp) / "cache",
            jobs=jobs,
            run=run,
            versions=fmu_versions(fmus),
            batch_size=500,
            progress=False,
            sink=lambda _, row: rows.write(json.dumps(row) + "\n"),
        )
    master = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    workers = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(f"{n} runs ({len(result.failed)} failed) in {result.wall_time_s:.1f} s")
    print(f"peak RSS: master {master:.0f} MiB, largest worker {workers:.0f} MiB")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=os.cpu_count())
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--large-sweep", type=int, metavar="N")
    args = parser.parse_args()
    fmus = default_fmus()
    if args.large_sweep:
        large_sweep(fmus, args.large_sweep, args.jobs)
        return
    everything = study_configs()
    cosims = [c for c in everything if not c.continuous]
    print(f"built-in study grid: {len(cosims)} co-simulations, {args.jobs} workers")
    rates = {engine: sweep_rate(cosims, fmus, args.jobs, engine) for engine in ("fmpy", "native")}
    for engine, (wall, rate, rows) in rates.items():
        print(
            f"  {engine:7s} {wall:7.1f} s  {rate:7.1f} runs/s;  time in runs: "
            f"{run_seconds(rows, True):7.1f} s complete, {run_seconds(rows, False):6.1f} s in "
            f"{sum(not r['complete'] for r in rows)} runs stopped by an FMU error"
        )
    print(f"  ratio native / fmpy (runs/s): {rates['native'][1] / rates['fmpy'][1]:.1f}x")
    complete = {e: run_seconds(rows, True) for e, (_, _, rows) in rates.items()}
    print(f"  ratio of the time in the complete runs: {complete['fmpy'] / complete['native']:.1f}x")
    wall, _, _ = sweep_rate(everything, fmus, args.jobs, "native")
    print(f"whole built-in study ({len(everything)} runs incl. references), native: {wall:.1f} s")
    native, steps = native_step_cost(fmus, args.repeat)
    bare = c_host_step_cost(fmus, steps)
    print(f"closed-loop step, Example 1 QP, Ts = h = 1 ms, {steps} steps (medians):")
    print(f"  native master (recording x..omega, u1, u2): {native * 1e6:.2f} us")
    print(f"  bare C loop (fmu_host --bench):              {bare * 1e6:.2f} us")
    print(f"  ratio native / bare: {native / bare:.2f}")


if __name__ == "__main__":
    main()
