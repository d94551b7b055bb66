"""Runs that diverge: wall time before and after the plant's step limit and the stop rules
(issue 22, item 2). Prints medians, never asserts.

The slow runs of issue 22: Example 2 at Ts = 100 ms with d = 2, plant observed every 1 ms
(as in the studies), nominal and QP, and the slowest run of the statistical study (the QP
with the sampled-data margin from random initial state 1 of Example 2). Each runs on both
masters in three ways:

- ``before``: the plant's former fixed limit, 100000 internal steps per communication step
  (``integratorMaxSteps = 100000``), no stop rule: what a run cost before;
- ``limit``: the plant's default limit (``plants.c_model.DEFAULT_MAX_STEPS``), no stop rule;
- ``stop``: the default limit and ``stop_on = violation,divergence``.

Usage::

    .venv/bin/python benchmarks/bench_stop.py [--repeat 3] [--cases nominal qp margin]
        [--modes before limit stop] [--engines fmpy native]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from cosim.engine.master import FMUCallError, cosimulate
from cosim.engine.native import NativeMaster
from cosim.experiments.ic_region import sample_initial_states
from cosim.experiments.native_run import RECORDED
from cosim.experiments.run import controller_values, plant_values, timing
from cosim.experiments.scenarios import load_scenario
from cosim.experiments.stopping import stop_rule
from cosim.fmus import default_fmus
from fmu_controller.settings import variant_settings
from plants.c_model import DEFAULT_MAX_STEPS, MAX_STEPS_NAME

#: The former fixed limit of the runtime (before integratorMaxSteps).
FORMER_LIMIT = 100_000
SLOW = {"Ts": 0.1, "delay_samples": 2, "plant_steps_per_sample": 100}


def cases() -> dict:
    example2 = load_scenario("example2")
    ic = sample_initial_states(example2, 20, 0)[1]  # the statistical study's state 1
    return {
        "nominal": example2.replace(controller="nominal", **SLOW),
        "qp": example2.replace(controller="qp", **SLOW),
        "margin": example2.replace(**variant_settings("qp+margin"), initial_state=ic, **SLOW),
    }


MODES = {
    "before": (FORMER_LIMIT, ()),
    "limit": (DEFAULT_MAX_STEPS, ()),
    "stop": (DEFAULT_MAX_STEPS, ("violation", "divergence")),
}


def run_once(engine: str, master, fmus, sc, mode: str) -> tuple[float, str, float]:
    """(wall s, outcome, simulated t) of one run."""
    limit, stop_on = MODES[mode]
    g = timing(sc)
    values = {
        "controller_values": controller_values(sc),
        "plant_values": plant_values(sc) | {MAX_STEPS_NAME: limit},
    }
    rule = stop_rule(sc, stop_on)
    start = time.perf_counter()
    try:
        if engine == "fmpy":
            result = cosimulate(fmus["controller"], fmus["plant"], g, stop=rule, **values)
        else:
            result = master.run(g, stop=rule, **values)
        outcome = f"stopped: {result.stopped}" if result.stopped else "complete"
    except FMUCallError as exc:
        result = exc.result
        outcome = "plant error (step limit)" if "internal steps" in str(exc) else "error"
    wall = time.perf_counter() - start
    return wall, outcome, float(result.info["stop_time"])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--cases", nargs="+", default=["nominal", "qp", "margin"])
    p.add_argument("--modes", nargs="+", default=list(MODES), choices=list(MODES))
    p.add_argument("--engines", nargs="+", default=["fmpy", "native"], choices=["fmpy", "native"])
    args = p.parse_args(argv)
    fmus = default_fmus()
    master = NativeMaster(fmus["controller"], fmus["plant"], RECORDED)
    scenarios = cases()
    print(f"plant step limit: default {DEFAULT_MAX_STEPS}, former {FORMER_LIMIT}; "
          f"medians of {args.repeat}")  # fmt: skip
    print(f"{'case':8} {'engine':7} {'mode':7} {'median s':>9} {'min s':>8}  simulated to, outcome")
    for name in args.cases:
        medians = {}
        for engine in args.engines:
            for mode in args.modes:
                times, outcome, t_end = [], "", 0.0
                for _ in range(args.repeat):
                    wall, outcome, t_end = run_once(engine, master, fmus, scenarios[name], mode)
                    times.append(wall)
                medians[engine, mode] = statistics.median(times)
                print(
                    f"{name:8} {engine:7} {mode:7} {medians[engine, mode]:9.3f} "
                    f"{min(times):8.3f}  t = {t_end:.3f} s, {outcome}",
                    flush=True,
                )
        for engine in args.engines:
            base = medians.get((engine, "before"))
            if base is None:
                continue
            ratios = ", ".join(
                f"{mode} {base / medians[engine, mode]:.0f}x faster"
                for mode in args.modes
                if mode != "before" and medians[engine, mode] > 0
            )
            print(f"{name:8} {engine:7} before -> {ratios}")
    master.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
