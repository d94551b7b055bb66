"""SafetyController.fmu closed-loop with ForceUnicycle.fmu in the C host (no Python),
against the same loop driven from Python with the controller's Python twin."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from fmu_helpers import STATES, host_args, instantiate, value_refs

from fmu_controller.component import SampledController
from fmu_controller.params import EXAMPLE1, EXAMPLE2
from fmu_controller.settings import ControllerSettings
from plants import start_parameter

START = {"example1": (7.0, 0.63, 2.55, -3.73, 4.13), "example2": (-5.0, 4.58, 4.65, -3.42, 4.71)}
PARAMS = {"example1": EXAMPLE1, "example2": EXAMPLE2}


def _c_host_run(c_host, plant, ctrl, example, Ts, d, stop):
    pv, cv = value_refs(plant), value_refs(ctrl)
    args = [str(c_host), "--plant", *host_args(plant), "--controller", *host_args(ctrl)]
    args += ["--step", repr(Ts), "--stop", repr(stop)]
    for name, value in zip(STATES, START[example], strict=True):
        args += ["--set-plant", f"{pv[start_parameter(name)]}={value!r}"]
    for name, value in PARAMS[example].as_public_dict().items():
        kind = "--set-controller-int" if isinstance(value, int) else "--set-controller"
        args += [kind, f"{cv[name]}={value!r}"]
    args += ["--set-controller", f"{cv['Ts']}={Ts!r}"]
    for name in STATES:
        args += ["--p2c", f"{pv[name]}:{cv[name]}", "--out", f"{name}={pv[name]}"]
    for name in ("u1", "u2"):
        args += ["--c2p", f"{cv[name]}:{pv[name]}"]
    assert d == 0  # the C host sets Reals only; delay_samples is an Integer
    res = subprocess.run(args, capture_output=True, text=True, check=True)
    rows = res.stdout.strip().splitlines()[1:]
    return np.array([[float(c) for c in r.split(",")] for r in rows])


def _python_twin_run(plant, example, Ts, stop):
    """Plant FMU through fmpy, controller = the Python component, same coupling order."""
    pv = value_refs(plant)
    fmu = instantiate(plant)
    fmu.setupExperiment(startTime=0.0)
    fmu.setReal([pv[start_parameter(n)] for n in STATES], list(START[example]))
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    ctrl = SampledController(ControllerSettings(params=PARAMS[example], Ts=Ts))
    ctrl.initialize(0.0)
    rows = []
    y = fmu.getReal([pv[n] for n in STATES])
    for n in range(round(stop / Ts)):
        t = n * Ts
        rows.append([t, *y])
        ctrl.set_inputs(y)
        out = ctrl.outputs()
        fmu.setReal([pv["u1"], pv["u2"]], [out["u1"], out["u2"]])
        ctrl.do_step(t, Ts)
        fmu.doStep(t, Ts)
        y = fmu.getReal([pv[n] for n in STATES])
    rows.append([round(stop / Ts) * Ts, *y])
    return np.array(rows)


@pytest.mark.parametrize("example", ["example1", "example2"])
def test_c_host_closed_loop_equals_python_twin(c_host, fmus, example):
    Ts, stop = 1e-3, 3.0
    native = _c_host_run(
        c_host, fmus["ForceUnicycle"], fmus["SafetyController"], example, Ts, 0, stop
    )
    twin = _python_twin_run(fmus["ForceUnicycle"], example, Ts, stop)
    assert native.shape == twin.shape
    np.testing.assert_allclose(native[:, 0], twin[:, 0], rtol=0, atol=1e-12)
    scale = 1.0 + np.abs(twin[:, 1:])
    assert np.max(np.abs(native[:, 1:] - twin[:, 1:]) / scale) <= 1e-9
    h = PARAMS[example].h(native[:, 1], native[:, 2])
    assert h.min() > 0  # the QP keeps the robot safe at 1 kHz


def test_c_host_benchmarks_the_controller(c_host, fmus):
    plant, ctrl = fmus["ForceUnicycle"], fmus["SafetyController"]
    pv, cv = value_refs(plant), value_refs(ctrl)
    args = [str(c_host), "--plant", *host_args(plant), "--controller", *host_args(ctrl)]
    args += ["--bench", "2000"]
    for name, value in zip(STATES, START["example1"], strict=True):
        args += ["--set-plant", f"{pv[start_parameter(name)]}={value!r}"]
        args += ["--p2c", f"{pv[name]}:{cv[name]}"]
    args += ["--c2p", f"{cv['u1']}:{pv['u1']}", "--c2p", f"{cv['u2']}:{pv['u2']}"]
    res = subprocess.run(args, capture_output=True, text=True, check=True)
    fields = dict(f.split("=") for f in res.stdout.split())
    assert float(fields["controller_median_ns"]) > 0 and fields["n"] == "2000"
