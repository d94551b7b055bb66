"""Subprocess that executes sequences of FMI 3.0 calls on an FMU (robustness tests of the
FMI 3 controller and plants in ``build/fmus/fmi3/``; the FMI 2 twin is ``fmu_worker.py``).

Protocol: one JSON request per line on stdin, ``{"fmu": path, "kind": "CoSimulation" or
"ModelExchange", "calls": [...], "token": optional instantiation token, "eventModeUsed":
optional bool}``, each call a list ``[name, *args]``; one JSON reply per line on stdout:
``{"instantiated", "log", "results"}``, ``results`` a list of ``{"call", "status",
"values", "errors"}`` (``errors``: the messages of status Error or worse logged during the
call). Each request gets a fresh instance (``fmi3InstantiateCoSimulation`` or
``fmi3InstantiateModelExchange``) that is freed at its end; the Model Exchange calls work on
either (a Co-Simulation instance refuses them); a crash of the FMU kills only this process.
"""

from __future__ import annotations

import ctypes
import json
import sys
from pathlib import Path

from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3Boolean, fmi3Float64
from fmu_helpers import unpacked

_loaded: dict[tuple[str, str], tuple[FMU3Slave | FMU3Model, str]] = {}


def _fmu(path: str, kind: str) -> tuple[FMU3Slave | FMU3Model, str]:
    """The loaded FMU (one per path, interface and process) and its instantiation token."""
    if (path, kind) not in _loaded:
        md, directory = unpacked(Path(path))
        cls = FMU3Model if kind == "ModelExchange" else FMU3Slave
        fmu = cls(
            guid=md.guid,
            unzipDirectory=directory,
            modelIdentifier=(md.coSimulation or md.modelExchange).modelIdentifier,
            instanceName="worker",
        )
        _loaded[path, kind] = (fmu, md.guid)
    return _loaded[path, kind]


def _model_exchange(fmu, name: str, args: list):
    """The Model Exchange calls, through fmpy's ctypes functions (on either instance)."""
    c = fmu.component
    if name == "updateDiscreteStates":
        flags = [fmi3Boolean() for _ in range(5)]
        next_time = fmi3Float64()
        fmu.fmi3UpdateDiscreteStates(c, *(ctypes.byref(f) for f in flags), ctypes.byref(next_time))
        return [f.value for f in flags] + [next_time.value]
    if name == "completedIntegratorStep":
        enter, terminate = fmi3Boolean(), fmi3Boolean()
        fmu.fmi3CompletedIntegratorStep(c, True, ctypes.byref(enter), ctypes.byref(terminate))
        return [enter.value, terminate.value]
    if name == "enterContinuousTimeMode":
        fmu.fmi3EnterContinuousTimeMode(c)
    elif name == "setTime":
        fmu.fmi3SetTime(c, args[0])
    elif name == "setContinuousStates":  # [values]
        fmu.fmi3SetContinuousStates(c, (fmi3Float64 * len(args[0]))(*args[0]), len(args[0]))
    elif name in ("getContinuousStates", "getDerivatives", "getNominals", "getEventIndicators"):
        function = {
            "getContinuousStates": fmu.fmi3GetContinuousStates,
            "getDerivatives": fmu.fmi3GetContinuousStateDerivatives,
            "getNominals": fmu.fmi3GetNominalsOfContinuousStates,
            "getEventIndicators": fmu.fmi3GetEventIndicators,
        }[name]
        values = (fmi3Float64 * max(args[0], 1))()
        function(c, values, args[0])
        return list(values)[: args[0]]
    elif name in ("getNumberOfContinuousStates", "getNumberOfEventIndicators"):
        n = ctypes.c_size_t()
        getattr(fmu, f"fmi3G{name[1:]}")(c, ctypes.byref(n))
        return [n.value]
    else:
        raise ValueError(f"unknown call {name}")
    return None


def _dispatch(fmu: FMU3Slave | FMU3Model, call: list, saved: list, clock: dict):
    """Execute one call; return its values (or None). FMICallException on a status > Warning."""
    name, *args = call
    if name == "enterInit":
        fmu.enterInitializationMode(startTime=args[0], stopTime=args[1])
        clock["t"] = args[0]
    elif name == "reset":
        fmu.reset()
        clock["t"] = 0.0
    elif name == "enterStepMode":
        fmu.fmi3EnterStepMode(fmu.component)
    elif name in ("exitInit", "terminate", "enterEventMode"):
        method = {"exitInit": "exitInitializationMode"}.get(name, name)
        getattr(fmu, method)()
    elif name == "enterConfigurationMode":
        fmu.fmi3EnterConfigurationMode(fmu.component)
    elif name in ("setFloat64", "setInt32", "setBoolean"):  # [vrs] [values]
        getattr(fmu, name)(args[0], args[1])
    elif name in ("getFloat64", "getInt32", "getBoolean", "getFloat32"):  # [vrs]
        return list(getattr(fmu, name)(args[0]))
    elif name == "doStep":
        t = clock["t"] if args[0] is None else args[0]
        event, terminate, early, last = FMU3Slave.doStep(fmu, t, args[1])  # any instance
        clock["t"] = t + args[1]
        return [event, terminate, early, last]
    elif name == "getFMUState":
        saved.append(fmu.getFMUState())
    elif name == "setFMUState":
        if saved:
            fmu.setFMUState(saved[args[0] % len(saved)])
    elif name == "freeFMUState":
        if saved:
            fmu.freeFMUState(saved.pop(args[0] % len(saved)))
    elif name == "serializeRoundTrip":
        if saved:
            blob = fmu.serializeFMUState(saved[args[0] % len(saved)])
            saved.append(fmu.deserializeFMUState(blob))
    else:
        return _model_exchange(fmu, name, args)
    return None


def run(request: dict) -> dict:
    kind = request.get("kind", "CoSimulation")
    fmu, token = _fmu(request["fmu"], kind)
    log: list[tuple[int, str, str]] = []

    def logger(env, status, category, message):  # noqa: ARG001
        log.append((status, (category or b"").decode(), (message or b"").decode()))

    fmu.guid = request.get("token", token)
    try:
        if kind == "ModelExchange":
            fmu.instantiate(logMessage=logger)
        else:
            fmu.instantiate(eventModeUsed=request.get("eventModeUsed", False), logMessage=logger)
    except Exception:  # fmi3Instantiate... returned NULL
        return {"instantiated": False, "log": log, "results": []}
    finally:
        fmu.guid = token
    saved: list = []
    clock = {"t": 0.0}
    results = []
    for call in request["calls"]:
        before = len(log)
        status, values = 0, None
        try:
            values = _dispatch(fmu, call, saved, clock)
        except FMICallException as e:
            status = e.status
        results.append(
            {
                "call": call,
                "status": status,
                "values": values,
                "errors": [m for s, _, m in log[before:] if s >= 3],
            }
        )
    for state in saved:
        fmu.freeFMUState(state)
    fmu.fmi3FreeInstance(fmu.component)
    return {"instantiated": True, "log": log, "results": results}


def main() -> None:
    for line in sys.stdin:
        print(json.dumps(run(json.loads(line))), flush=True)


if __name__ == "__main__":
    ctypes.CDLL(None)  # keep libc loaded
    main()
