"""Controller FMU step time with N = 1, 2, 4, 8 obstacles, with and without input limits,
and with the deadlock remedy (variant ``qp+detour``, its guards evaluated every sample).

Closed loop in the C host (``fmi_runtime/host/fmu_host.c --bench``, no Python in the
loop): the corridor scenario's start, Ts = h = 1 ms, N keep-out discs (the first N of
the corridor's three ellipses, then discs far from the path, so that every obstacle is
evaluated and the QP rows are those of N obstacles), limits 50 m/s^2 and 50 rad/s^2 or
none. Prints, per case, the median, 99th percentile and worst controller round trip
(set inputs, get outputs, doStep) and the ratio of the median to the one-obstacle,
unlimited case of the paper (remedy off).
Run: ``.venv/bin/python benchmarks/bench_obstacles.py [N_STEPS]``.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

from fmpy import read_model_description

from cosim.experiments.run import controller_values, plant_values
from cosim.experiments.scenarios import load_scenario
from cosim.fmus import build_all
from fmi_runtime.host import build_c_host, host_args
from fmu_controller.settings import variant_settings
from fmu_controller.vocabulary import CONTROL_NAMES, STATE_NAMES

ROOT = Path(__file__).resolve().parents[1]
TS = 1e-3
FAR_DISCS = tuple((20.0 + 3 * k, 15.0) for k in range(8))  # centres far from the path


def scenario(n: int, limited: bool, variant: str = "qp"):
    """The corridor scenario with n obstacles, limited or not, remedy on or off."""
    base = load_scenario("corridor")
    obstacles = list(base.params.obstacles)[:n]
    for cx, cy in FAR_DISCS[: n - len(obstacles)]:
        obstacles.append((cx * cx + cy * cy - 1.0, -2 * cx, -2 * cy, 1.0, 0.0, 1.0))
    limits = {"u1_max": 50.0, "u2_max": 50.0} if limited else {"u1_max": 0.0, "u2_max": 0.0}
    params = base.params.replace(obstacles=tuple(obstacles), **limits)
    return base.replace(params=params, Ts=TS, **variant_settings(variant))


def measure(
    fmus: dict, exe: Path, n: int, limited: bool, variant: str, steps: int
) -> dict[str, float]:
    """Controller round trip statistics (s) of one case."""
    plant, ctrl = fmus["ForceUnicycle"], fmus["SafetyController"]
    pv = {v.name: v.valueReference for v in read_model_description(plant).modelVariables}
    cmd = read_model_description(ctrl).modelVariables
    cv = {v.name: v.valueReference for v in cmd}
    kinds = {v.name: v.type for v in cmd}
    sc = scenario(n, limited, variant)
    args = [str(exe), "--plant", *host_args(plant), "--controller", *host_args(ctrl)]
    args += ["--bench", str(steps), "--step", repr(TS)]
    for name, value in plant_values(sc).items():
        args += ["--set-plant", f"{pv[name]}={value!r}"]
    for name, value in (controller_values(sc) | {"Ts": TS}).items():
        if kinds[name] == "Real":
            args += ["--set-controller", f"{cv[name]}={float(value)!r}"]
        else:
            args += ["--set-controller-int", f"{cv[name]}={int(value)}"]
    args += [a for s in STATE_NAMES for a in ("--p2c", f"{pv[s]}:{cv[s]}")]
    args += [a for u in CONTROL_NAMES for a in ("--c2p", f"{cv[u]}:{pv[u]}")]
    out = subprocess.run(args, capture_output=True, text=True, check=True).stdout
    fields = dict(f.split("=") for f in out.split())
    return {k: float(fields[f"controller_{k}_ns"]) * 1e-9 for k in ("median", "p99", "max")}


def main(steps: int = 20000) -> None:
    fmus = build_all(ROOT / "build" / "fmus")
    with tempfile.TemporaryDirectory() as tmp:
        exe = build_c_host(Path(tmp))
        cases = [
            (n, lim, v) for v in ("qp", "qp+detour") for lim in (False, True) for n in (1, 2, 4, 8)
        ]
        rows = {case: measure(fmus, exe, *case, steps) for case in cases}
    base = rows[1, False, "qp"]["median"]
    print(f"SafetyController.fmu in the C host, corridor start, Ts = h = 1 ms, {steps} steps")
    head = f"{'N':>2} {'limits':>7} {'remedy':>6} {'median us':>10} {'p99 us':>8} {'max us':>8}"
    print(f"{head} {'ratio':>6}")
    for (n, lim, v), r in rows.items():
        print(
            f"{n:>2} {'50/50' if lim else 'none':>7} {'on' if v != 'qp' else 'off':>6} "
            f"{r['median'] * 1e6:>10.2f} {r['p99'] * 1e6:>8.2f} {r['max'] * 1e6:>8.2f} "
            f"{r['median'] / base:>6.2f}"
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20000)
