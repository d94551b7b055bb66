"""Subprocess that executes sequences of FMI calls on a plant FMU (for robustness tests).

Protocol: one JSON request per line on stdin,
``{"fmu": path, "kind": "CoSimulation"|"ModelExchange", "guid": optional, "calls": [...]}``,
each call a list ``[name, *args]``; one JSON reply per line on stdout: a list of
``{"call", "status", "values", "errors"}``. A crash of the FMU kills only this process.
"""

from __future__ import annotations

import ctypes
import json
import sys
from pathlib import Path

from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2Real
from fmu_helpers import Log, unpacked

_loaded: dict[tuple[str, str], object] = {}


def _fmu(path: str, kind: str):
    key = (path, kind)
    if key not in _loaded:
        md, directory = unpacked(Path(path))
        cls = FMU2Slave if kind == "CoSimulation" else FMU2Model
        _loaded[key] = (
            cls(
                guid=md.guid,
                unzipDirectory=directory,
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="worker",
            ),
            md.numberOfContinuousStates,
        )
    return _loaded[key]


def _raw(fmu, name: str, *args) -> None:
    """Call an FMI function that the fmpy class of this instance does not wrap."""
    function = getattr(fmu.dll, name)
    function.restype = ctypes.c_int
    function.argtypes = [ctypes.c_void_p] + [type(a) for a in args]
    status = function(fmu.component, *args)
    if status > 1:
        raise FMICallException(function=name, status=status)


def _reals(n: int):
    return (fmi2Real * max(n, 1))()


def _dispatch(fmu, nx: int, call: list, saved: list, clock: dict):
    name, *args = call
    if name == "setupExperiment":
        fmu.setupExperiment(startTime=args[0], stopTime=args[1])
        clock["t"] = args[0]
    elif name == "enterInit":
        fmu.enterInitializationMode()
    elif name == "exitInit":
        fmu.exitInitializationMode()
    elif name == "terminate":
        fmu.terminate()
    elif name == "reset":
        fmu.reset()
        clock["t"] = 0.0
    elif name == "setReal":
        fmu.setReal(args[0], args[1])
    elif name == "getReal":
        return fmu.getReal(args[0])
    elif name == "setInteger":
        fmu.setInteger(args[0], args[1])
    elif name == "doStep":
        t = clock["t"] if args[0] is None else args[0]
        if isinstance(fmu, FMU2Slave):
            fmu.doStep(t, args[1])
        else:
            _raw(fmu, "fmi2DoStep", ctypes.c_double(t), ctypes.c_double(args[1]), ctypes.c_int(1))
        clock["t"] = t + args[1]
    elif name == "getFMUstate":
        saved.append(fmu.getFMUstate())
    elif name == "setFMUstate":
        if saved:
            fmu.setFMUstate(saved[args[0] % len(saved)])
    elif name == "freeFMUstate":
        if saved:
            fmu.freeFMUstate(saved.pop(args[0] % len(saved)))
    elif name == "serializeRoundTrip":
        if saved:
            blob = fmu.serializeFMUstate(saved[args[0] % len(saved)])
            saved.append(fmu.deSerializeFMUstate(blob))
    elif name == "setTime":
        fmu.setTime(args[0])
    elif name == "setContinuousStates":
        x = (fmi2Real * max(len(args[0]), 1))(*args[0])
        fmu.setContinuousStates(x, len(args[0]))
    elif name == "getDerivatives":
        dx = _reals(nx)
        fmu.getDerivatives(dx, nx)
        return list(dx)[:nx]
    elif name == "getContinuousStates":
        x = _reals(nx)
        fmu.getContinuousStates(x, nx)
        return list(x)[:nx]
    elif name == "enterEventMode" and not isinstance(fmu, FMU2Model):
        _raw(fmu, "fmi2EnterEventMode")
    elif name == "enterEventMode":
        fmu.enterEventMode()
    elif name == "newDiscreteStates":
        fmu.newDiscreteStates()
    elif name == "enterContinuousTimeMode":
        fmu.enterContinuousTimeMode()
    elif name == "completedIntegratorStep":
        fmu.completedIntegratorStep()
    else:
        raise ValueError(f"unknown call {name}")
    return None


def run(request: dict) -> dict:
    fmu, nx = _fmu(request["fmu"], request["kind"])
    log = Log()
    guid = request.get("guid")
    if guid is not None:
        fmu.guid = guid
    try:
        fmu.instantiate(callbacks=log.callbacks())
    except Exception:  # fmi2Instantiate returned NULL
        return {"instantiated": False, "log": log.messages, "results": []}
    finally:
        fmu.guid = unpacked(Path(request["fmu"]))[0].guid
    saved: list = []
    clock = {"t": 0.0}
    results = []
    for call in request["calls"]:
        before = len(log.messages)
        status, values = 0, None
        try:
            values = _dispatch(fmu, nx, call, saved, clock)
        except FMICallException as e:
            status = e.status
        results.append(
            {
                "call": call,
                "status": status,
                "values": values,
                "errors": [m for s, _, m in log.messages[before:] if s >= 3],
            }
        )
    for state in saved:
        fmu.freeFMUstate(state)
    fmu.fmi2FreeInstance(fmu.component)
    return {"instantiated": True, "log": log.messages, "results": results}


def main() -> None:
    for line in sys.stdin:
        print(json.dumps(run(json.loads(line))), flush=True)


if __name__ == "__main__":
    ctypes.CDLL(None)  # keep libc loaded
    main()
