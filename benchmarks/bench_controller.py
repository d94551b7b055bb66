"""Median time of one controller step with an evaluation (set the measured state, get
u and the diagnostics, doStep), gamma-m QP mode, Example 1, Ts = communication step.

Paths: the Python component (``SampledController``), ``SafetyController.fmu`` through
fmpy's ``FMU2Slave`` API, through fmpy's raw ctypes functions, and from the C host
(``fmi_runtime/host/fmu_host.c --bench`` in closed loop with the plant). The states are
those of a 1 kHz closed loop of Example 1 (so every active set occurs).
Run: ``.venv/bin/python benchmarks/bench_controller.py [N]``.
"""

from __future__ import annotations

import ctypes
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.fmus import build_all
from fmi_runtime.host import build_c_host, host_args
from fmu_controller.component import SampledController
from fmu_controller.controllers import Controller
from fmu_controller.params import EXAMPLE1
from fmu_controller.settings import ControllerSettings
from fmu_controller.vocabulary import STATE_NAMES as STATES
from plants import start_parameter

ROOT = Path(__file__).resolve().parents[1]
OUTPUTS = ("u1", "u2", "h", "B", "V", "delta1", "delta2")
TS = 1e-3
START = (7.0, 0.63, 2.55, -3.73, 4.13)


def trajectory_states(n: int) -> list[tuple[float, ...]]:
    """States of the sampled loop (explicit Euler plant, good enough to visit states)."""
    c = Controller(EXAMPLE1, "qp")
    s = list(START)
    out = []
    for _ in range(n):
        out.append(tuple(s))
        u = c(s)
        x, y, th, v, w = s
        s = [
            x + TS * v * math.cos(th),
            y + TS * v * math.sin(th),
            th + TS * w,
            v + TS * u.u1,
            w + TS * u.u2,
        ]
    return out


def time_loop(states, step) -> float:
    samples = []
    for n, s in enumerate(states):
        t0 = time.perf_counter()
        step(n * TS, s)
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def python_component(states) -> float:
    comp = SampledController(ControllerSettings(Ts=TS))
    comp.initialize(0.0)

    def step(t, s):
        comp.set_inputs(s)
        comp.outputs()
        comp.do_step(t, TS)

    return time_loop(states, step)


def _slave(fmu: Path, directory: str):
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(
        guid=md.guid,
        unzipDirectory=directory,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="bench",
    )
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.setReal([vr["Ts"]], [TS])
    s.enterInitializationMode()
    s.exitInitializationMode()
    return s, vr


def fmpy_api(fmu: Path, directory: str, states) -> float:
    s, vr = _slave(fmu, directory)
    inputs, outputs = [vr[k] for k in STATES], [vr[k] for k in OUTPUTS]

    def step(t, x):
        s.setReal(inputs, list(x))
        s.getReal(outputs)
        s.doStep(t, TS)

    return time_loop(states, step)


def fmpy_ctypes(fmu: Path, directory: str, states) -> float:
    s, vr = _slave(fmu, directory)
    n_in, n_out = len(STATES), len(OUTPUTS)
    in_vr = (ctypes.c_uint * n_in)(*[vr[k] for k in STATES])
    out_vr = (ctypes.c_uint * n_out)(*[vr[k] for k in OUTPUTS])
    in_val, out_val = (ctypes.c_double * n_in)(), (ctypes.c_double * n_out)()
    comp = s.component

    def step(t, x):
        in_val[:] = x
        if s.fmi2SetReal(comp, in_vr, n_in, in_val) or s.fmi2GetReal(comp, out_vr, n_out, out_val):
            raise RuntimeError("FMI call failed")
        if s.fmi2DoStep(comp, t, TS, 1) > 1:
            raise RuntimeError("fmi2DoStep failed")

    return time_loop(states, step)


def c_host(fmus: dict, n: int) -> tuple[float, float]:
    """(controller, plant) median seconds in the C host's closed-loop benchmark."""
    plant, ctrl = fmus["ForceUnicycle"], fmus["SafetyController"]
    pv = {v.name: v.valueReference for v in read_model_description(plant).modelVariables}
    cv = {v.name: v.valueReference for v in read_model_description(ctrl).modelVariables}
    with tempfile.TemporaryDirectory() as tmp:
        exe = build_c_host(Path(tmp))
        args = [str(exe), "--plant", *host_args(plant), "--controller", *host_args(ctrl)]
        args += ["--bench", str(n), "--step", repr(TS)]
        for name, value in zip(STATES, START, strict=True):
            args += ["--set-plant", f"{pv[start_parameter(name)]}={value!r}"]
            args += ["--p2c", f"{pv[name]}:{cv[name]}"]
        args += ["--c2p", f"{cv['u1']}:{pv['u1']}", "--c2p", f"{cv['u2']}:{pv['u2']}"]
        fields = dict(
            f.split("=")
            for f in subprocess.run(args, capture_output=True, text=True, check=True).stdout.split()
        )
    return float(fields["controller_median_ns"]) * 1e-9, float(fields["median_ns"]) * 1e-9


def main(n: int = 20000) -> None:
    fmus = build_all(ROOT / "build" / "fmus")
    states = trajectory_states(n)
    with tempfile.TemporaryDirectory() as tmp:
        directory = extract(fmus["SafetyController"], tmp)
        rows = {
            "Python component (SampledController)": python_component(states),
            "FMU via fmpy FMU2Slave API": fmpy_api(fmus["SafetyController"], directory, states),
            "FMU via fmpy raw ctypes": fmpy_ctypes(fmus["SafetyController"], directory, states),
        }
    c_ctrl, _ = c_host(fmus, n)
    rows["FMU from the C host (native)"] = c_ctrl
    print(f"SafetyController, gamma-m QP, Example 1 closed-loop states, {n} steps, Ts = 1 ms")
    print(f"{'path':40s} {'median':>10s} {'vs C host':>10s}")
    for name, sec in rows.items():
        print(f"{name:40s} {sec * 1e6:8.2f} us {sec / c_ctrl:9.1f}x")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20000)
