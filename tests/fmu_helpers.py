"""Helpers for driving the FMUs through fmpy in tests (the C host: ``fmi_runtime.host``)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from fmpy import fmi2
from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from scipy.integrate import solve_ivp

from fmi_runtime.host import host_args, unpacked
from fmu_controller.component import BOOLEAN_OUTPUTS, INTEGER_OUTPUTS, OUTPUT_NAMES
from fmu_controller.params import EXAMPLE1
from fmu_controller.vocabulary import MODE_INDEX, STATE_NAMES

__all__ = ["host_args", "unpacked"]  # re-exported for the tests

STATES = STATE_NAMES
#: The controller FMU's Real and Boolean outputs (``component.OUTPUT_NAMES``).
REALS = tuple(n for n in OUTPUT_NAMES if n not in BOOLEAN_OUTPUTS + INTEGER_OUTPUTS)
BOOLEANS = BOOLEAN_OUTPUTS


def value_refs(fmu: Path) -> dict[str, int]:
    """``{variable name: value reference}``."""
    md, _ = unpacked(fmu)
    return {v.name: v.valueReference for v in md.modelVariables}


class Log:
    """Collects FMU log messages as ``(status, category, message)``."""

    def __init__(self) -> None:
        self.messages: list[tuple[int, str, str]] = []

        def logger(env, instance, status, category, message):  # noqa: ARG001
            self.messages.append((status, category.decode(), message.decode()))

        self.callback = fmi2CallbackLoggerTYPE(logger)

    def callbacks(self) -> fmi2CallbackFunctions:
        cb = fmi2CallbackFunctions()
        cb.logger = self.callback
        cb.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmi2.calloc)
        cb.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmi2.free)
        return cb

    def errors(self) -> list[str]:
        return [m for s, _, m in self.messages if s >= 3]


def instantiate(fmu: Path, kind: str = "CoSimulation", log: Log | None = None):
    """A fresh, instantiated ``FMU2Slave`` / ``FMU2Model`` (logging into ``log``)."""
    md, directory = unpacked(fmu)
    cls = FMU2Slave if kind == "CoSimulation" else FMU2Model
    fmu_obj = cls(
        guid=md.guid,
        unzipDirectory=directory,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="test",
    )
    if log is None:
        fmu_obj.instantiate()
    else:
        fmu_obj.instantiate(callbacks=log.callbacks())
    return fmu_obj


def run_cs(
    fmu: Path,
    start: Mapping[str, float],
    inputs: Mapping[str, float],
    step: float,
    stop: float,
    outputs: tuple[str, ...] = STATES,
) -> np.ndarray:
    """Co-simulate with constant inputs; return the outputs at every communication point."""
    vr = value_refs(fmu)
    s = instantiate(fmu)
    s.setupExperiment(startTime=0.0)
    s.setReal([vr[k] for k in start], list(start.values()))
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.setReal([vr[k] for k in inputs], list(inputs.values()))
    out_refs = [vr[k] for k in outputs]
    n = round(stop / step)
    rows = [s.getReal(out_refs)]
    for i in range(n):
        s.doStep(i * step, step)
        rows.append(s.getReal(out_refs))
    s.terminate()
    s.freeInstance()
    return np.array(rows)


def unicycle_rhs(u1: float, u2: float):
    """Right-hand side of the paper's force-controlled unicycle."""

    def f(t, s):
        x, y, th, v, w = s
        return [v * np.cos(th), v * np.sin(th), w, u1, u2]

    return f


def reference(f, y0, stop: float, t_eval=None, method: str = "DOP853") -> np.ndarray:
    """High-accuracy solution (rtol = atol = 1e-12); states at ``t_eval`` or the end."""
    sol = solve_ivp(f, (0.0, stop), y0, method=method, rtol=1e-12, atol=1e-12, t_eval=t_eval)
    return sol.y.T if t_eval is not None else sol.y[:, -1]


class ControllerSlave:
    """SafetyController.fmu through fmpy, initialized with the given parameters; the
    outputs as a dict like ``SampledController.outputs``."""

    def __init__(
        self,
        path,
        params=EXAMPLE1,
        mode="qp",
        Ts=1e-3,
        delay_samples=0,
        log=None,
        margin_mode=0,
        predict_delay=False,
        deadlock_mode=0,
        barrier=0,
    ):
        self.vr = value_refs(path)
        self.log = log or Log()
        self.fmu = instantiate(path, log=self.log)
        self.fmu.setupExperiment(startTime=0.0)
        public = params.as_public_dict() | {"Ts": Ts}
        integers = {
            "mode": MODE_INDEX[mode],
            "delay_samples": delay_samples,
            "margin_mode": margin_mode,
            "deadlock_mode": deadlock_mode,
            "n_obstacles": public["n_obstacles"],
            "barrier": barrier,
        }
        self.fmu.setInteger([self.vr[n] for n in integers], list(integers.values()))
        self.fmu.setBoolean([self.vr["predict_delay"]], [predict_delay])
        reals = {n: v for n, v in public.items() if n != "n_obstacles"}
        self.fmu.setReal([self.vr[n] for n in reals], list(reals.values()))
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def set_inputs(self, state) -> None:
        self.fmu.setReal([self.vr[n] for n in STATE_NAMES], [float(s) for s in state])

    def outputs(self) -> dict:
        out = dict(zip(REALS, self.fmu.getReal([self.vr[n] for n in REALS]), strict=True))
        out["active_set"] = self.fmu.getInteger([self.vr["active_set"]])[0]
        values = self.fmu.getBoolean([self.vr[n] for n in BOOLEANS])
        out.update((n, bool(b)) for n, b in zip(BOOLEANS, values, strict=True))
        return out

    def do_step(self, t: float, h: float) -> None:
        self.fmu.doStep(t, h)
