"""The native master driven from Python: FMUs described with fmpy, runs looped in C.

:class:`NativeMaster` loads the binaries of a controller and a plant FMU once
(``batch_master.c`` through ctypes) and runs as many closed loops with them as asked
(:meth:`NativeMaster.run`), each with the coupling orders, the timing and the errors of
:func:`cosim.engine.master.cosimulate`: same connections by name, same ``Ts`` handling,
the same :class:`~cosim.engine.master.FMUCallError` (text, ``messages``, partial
``result``), the same stop rules (:mod:`cosim.engine.stop`, evaluated in C on the recorded
rows: both masters stop at the same point) and the same streaming (``sink``: the C loop
records into buffers of ``chunk_rows`` rows and hands each full one to Python). Only the
requested Real variables are recorded (``record``; default: every Real input, output and
local of both FMUs), one row per communication point, in the
:class:`~cosim.engine.results.CosimResult` columns of the Python master.

:func:`shared_master` keeps one master per FMU pair and per process, so a worker that
runs a batch of configurations loads the FMUs once.
"""

from __future__ import annotations

import atexit
import ctypes
import os
import shutil
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import fmpy
import numpy as np
from fmpy import extract, read_model_description

from cosim.engine.master import (
    CHUNK_ROWS,
    CLOCKS,
    STATUS,
    CosimError,
    FMUCallError,
    FMULoadError,
    RunInterrupted,
    Timing,
    TimingError,
    connections,
)
from cosim.engine.native.build import library
from cosim.engine.results import (
    TIME,
    CosimResult,
    Sink,
    concatenate,
    deferred_interrupt,
    structured,
)
from cosim.engine.stop import OPS, PARTICIPANTS, StopRule, check_variables

#: The coupling orders of the C loop, by the names of ``Timing.coupling``.
COUPLING_CODES = {"gauss-seidel": 0, "jacobi": 1}
#: Log messages the C master keeps per FMU (NB_LOG_KEEP), enough for an error's newest five.
LOG_KEEP = 8
_SET_TYPES = {"Real": 0, "Integer": 1, "Enumeration": 1, "Boolean": 2}
_UINTS = ctypes.POINTER(ctypes.c_uint)
_INTS = ctypes.POINTER(ctypes.c_int)
_DOUBLES = ctypes.POINTER(ctypes.c_double)
#: nb_flush: int (*)(void *ctx, long rows)
_FLUSH = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_long)


class _Side(ctypes.Structure):
    _fields_ = [
        ("instance_name", ctypes.c_char_p),
        ("guid", ctypes.c_char_p),
        ("resource_uri", ctypes.c_char_p),
        ("n_set", ctypes.c_int),
        ("set_type", _INTS),
        ("set_vr", _UINTS),
        ("set_value", _DOUBLES),
        ("n_rec", ctypes.c_int),
        ("rec_vr", _UINTS),
        ("rec", _DOUBLES),
    ]


class _Spec(ctypes.Structure):
    _fields_ = [
        ("t0", ctypes.c_double),
        ("h", ctypes.c_double),
        ("n_steps", ctypes.c_long),
        ("latency", ctypes.c_long),
        ("coupling", ctypes.c_int),
        ("clock_ns", ctypes.c_int),
        ("t0_ns", ctypes.c_longlong),
        ("h_ns", ctypes.c_longlong),
        ("n_c2p", ctypes.c_int),
        ("c_out", _UINTS),
        ("p_in", _UINTS),
        ("n_p2c", ctypes.c_int),
        ("p_out", _UINTS),
        ("c_in", _UINTS),
        ("controller", _Side),
        ("plant", _Side),
        ("n_stop", ctypes.c_int),
        ("stop_side", _INTS),
        ("stop_op", _INTS),
        ("stop_terms", _INTS),
        ("stop_threshold", _DOUBLES),
        ("term_coef", _DOUBLES),
        ("term_a", _INTS),
        ("term_b", _INTS),
        ("capacity", ctypes.c_long),
        ("flush", _FLUSH),
        ("flush_ctx", ctypes.c_void_p),
    ]


class _Outcome(ctypes.Structure):
    _fields_ = [
        ("rows", ctypes.c_long),
        ("failed", ctypes.c_int),
        ("phase", ctypes.c_int),
        ("who", ctypes.c_int),
        ("status", ctypes.c_int),
        ("set_index", ctypes.c_int),
        ("n_log", ctypes.c_long),
        ("time", ctypes.c_double),
        ("function", ctypes.c_char * 48),
        ("base", ctypes.c_long),
        ("stopped", ctypes.c_int),
        ("aborted", ctypes.c_int),
    ]


def _load_library() -> ctypes.CDLL:
    lib = ctypes.CDLL(str(library()))
    lib.nb_open.restype = ctypes.c_void_p
    lib.nb_open.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_int]
    lib.nb_close.argtypes = [ctypes.c_void_p]
    lib.nb_run.restype = ctypes.c_int
    lib.nb_run.argtypes = [
        ctypes.c_void_p,
        ctypes.c_void_p,
        ctypes.POINTER(_Spec),
        ctypes.POINTER(_Outcome),
    ]
    lib.nb_log_count.restype = ctypes.c_long
    lib.nb_log_count.argtypes = [ctypes.c_void_p]
    lib.nb_log_message.restype = ctypes.c_char_p
    lib.nb_log_message.argtypes = [ctypes.c_void_p, ctypes.c_long]
    lib.nb_warnings.restype = ctypes.c_long
    lib.nb_warnings.argtypes = [ctypes.c_void_p]
    return lib


def _uints(values: Sequence[int]) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.uintc)


class NativeFMU:
    """One FMI 2.0 Co-Simulation FMU for the native master: description and binary.

    Has the attributes :func:`cosim.engine.master.connections` reads of a participant
    (``name``, ``label``, ``inputs``, ``outputs``, ``parameters``).

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file (unpacked here into a temporary folder, removed by ``close``).
    name : str
        Participant name, the prefix of its columns (``controller``, ``plant``).
    lib : ctypes.CDLL
        The compiled batch master.

    Raises
    ------
    FMULoadError
        As :class:`cosim.engine.master.FMUSlave`: the file is missing, unreadable, not
        FMI 2.0 CS; or its binary cannot be loaded or lacks an FMI function (the message
        names the symbol and the file).
    """

    def __init__(self, path: str | os.PathLike, name: str, lib: ctypes.CDLL) -> None:
        self.path, self.name, self._lib = Path(path), name, lib
        self.label = f"{name} FMU {self.path}"
        self.handle: int | None = None
        self._dir: str | None = None
        if not self.path.is_file():
            raise FMULoadError(
                f"{name} FMU not found: {self.path}"
                + ("" if self.path.suffix != ".fmu" else " (build the FMUs with `cosim build`)")
            )
        try:
            md = read_model_description(str(self.path))
        except Exception as exc:  # zipfile.BadZipFile, XML and schema errors, ...
            raise FMULoadError(f"cannot read {name} FMU {self.path}: {exc}") from exc
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            raise FMULoadError(
                f"{name} FMU {self.path} is not an FMI 2.0 Co-Simulation FMU "
                f"(fmiVersion {md.fmiVersion}, co-simulation: {md.coSimulation is not None})"
            )
        self.guid = md.guid
        self.variables = {v.name: v for v in md.modelVariables}
        real = [v for v in md.modelVariables if v.type == "Real"]
        self.inputs = tuple(v.name for v in real if v.causality == "input")
        self.outputs = tuple(v.name for v in real if v.causality == "output")
        self.parameters = tuple(v.name for v in md.modelVariables if v.causality == "parameter")
        self.recordable = tuple(v.name for v in real if v.causality in ("input", "output", "local"))
        self._dir = tempfile.mkdtemp(prefix=f"cosim-native-{name}-")
        try:
            extract(str(self.path), self._dir)
        except Exception as exc:
            self.close()
            raise FMULoadError(f"cannot load {name} FMU {self.path}: {exc}") from exc
        binary = md.coSimulation.modelIdentifier + fmpy.sharedLibraryExtension
        self.binary = Path(self._dir) / "binaries" / fmpy.platform / binary
        self.resource_uri = (Path(self._dir) / "resources").as_uri()
        self.open()

    def open(self) -> None:
        """dlopen the binary (again, after a Fatal status)."""
        self.release()
        err = ctypes.create_string_buffer(1024)
        handle = self._lib.nb_open(str(self.binary).encode(), err, len(err))
        if not handle:
            self.close()
            raise FMULoadError(
                f"cannot load {self.name} FMU {self.path}: {err.value.decode(errors='replace')}"
            )
        self.handle = handle

    def vrs(self, names: Sequence[str]) -> np.ndarray:
        return _uints([self.variables[n].valueReference for n in names])

    def messages(self, upto: int | None = None) -> list[str]:
        """The FMU's log messages of the last run, the first ``upto`` of them (default
        all); only the newest ``LOG_KEEP`` the C master keeps."""
        count = self._lib.nb_log_count(self.handle)
        end = count if upto is None else min(upto, count)
        return [
            self._lib.nb_log_message(self.handle, k).decode("utf-8", "replace")
            for k in range(max(0, count - LOG_KEEP), end)
        ]

    def warnings(self) -> int:
        """Warning statuses returned during the last run."""
        return int(self._lib.nb_warnings(self.handle))

    def values(self, values: Mapping[str, float | int | bool]) -> tuple[np.ndarray, ...]:
        """(types, value references, values) of the values set before initialization.

        Raises
        ------
        ValueError
            As the Python master: an unknown name, or a variable of another type.
        """
        unknown = [n for n in values if n not in self.variables]
        if unknown:
            raise ValueError(
                f"{self.label} has no variable(s) {', '.join(map(repr, unknown))}; "
                f"parameters are {', '.join(self.parameters)}"
            )
        for name in values:
            if self.variables[name].type not in _SET_TYPES:
                raise ValueError(f"{self.label}: cannot set {self.variables[name].type} {name}")
        types = np.array([_SET_TYPES[self.variables[n].type] for n in values], dtype=np.intc)
        return types, self.vrs(list(values)), np.array([float(v) for v in values.values()])

    def release(self) -> None:
        if self.handle:
            self._lib.nb_close(self.handle)
        self.handle = None

    def close(self) -> None:
        """Unload the binary and remove the unpacked files."""
        self.release()
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None


class NativeMaster:
    """The C master for a controller and a plant FMU, for any number of runs.

    Parameters
    ----------
    controller, plant : path-like
        The ``.fmu`` files.
    record : mapping, optional
        ``{"controller": names, "plant": names}``: the Real variables recorded at every
        communication point (default: every Real input, output and local of both).

    Raises
    ------
    FMULoadError
        If an FMU cannot be read or its binary loaded (naming a missing FMI symbol).
    CosimError
        If an input has no output of its name on the other FMU (as the Python master).
    ValueError
        If a recorded name is not a Real input, output or local.
    """

    def __init__(
        self,
        controller: str | os.PathLike,
        plant: str | os.PathLike,
        record: Mapping[str, Sequence[str]] | None = None,
    ) -> None:
        self._lib = _load_library()
        self.controller: NativeFMU | None = None
        self.plant: NativeFMU | None = None
        try:
            self.controller = NativeFMU(controller, "controller", self._lib)
            self.plant = NativeFMU(plant, "plant", self._lib)
            self.links = connections(self.controller, self.plant)  # type: ignore[arg-type]
        except BaseException:
            self.close()
            raise
        sides = (self.controller, self.plant)
        record = record or {f.name: f.recordable for f in sides}
        self.record = {f.name: tuple(record.get(f.name, ())) for f in sides}
        for f in sides:
            bad = [n for n in self.record[f.name] if n not in f.recordable]
            if bad:
                self.close()
                raise ValueError(f"{f.label}: {bad} are not Real inputs, outputs or locals")

    def __enter__(self) -> NativeMaster:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        for f in (self.controller, self.plant):
            if f is not None:
                f.close()

    def run(
        self,
        timing: Timing,
        *,
        controller_values: Mapping[str, float | int | bool] | None = None,
        plant_values: Mapping[str, float | int | bool] | None = None,
        stop: StopRule | None = None,
        sink: Sink | None = None,
        chunk_rows: int = CHUNK_ROWS,
    ) -> CosimResult:
        """One co-simulation, as :func:`cosim.engine.master.cosimulate` (``stop``,
        ``sink`` and ``chunk_rows`` as there; a stop rule reads recorded variables only).

        Returns
        -------
        CosimResult
            ``time`` and the recorded columns at t_0 .. t_N (none with a sink), or up to
            the point a stop rule ended the run (``stopped``).

        Raises
        ------
        TimingError, ValueError
            Before the run.
        FMULoadError
            If ``fmi2Instantiate`` returns NULL.
        FMUCallError
            If an FMU call returns an error status; ``exc.result`` holds the points
            recorded before it when the loop had started (None if the initialization
            failed), exactly as the Python master.
        RunInterrupted
            On Ctrl-C noticed when a block of rows is handed over.
        """
        wall_start = time.perf_counter()
        ctl, plt = self.controller, self.plant
        assert ctl is not None and plt is not None
        if timing.coupling not in COUPLING_CODES or timing.clock not in CLOCKS:
            raise TimingError(
                f"the native master has no coupling {timing.coupling!r} or clock {timing.clock!r}"
            )
        if chunk_rows < 1:
            raise ValueError(f"chunk_rows must be >= 1, got {chunk_rows}")
        rule = stop if stop else None
        if rule is not None:
            for f in (ctl, plt):
                check_variables(rule, f.name, f.label, self.record[f.name])
        cvalues = dict(controller_values or {})
        pvalues = dict(plant_values or {})
        capacity = min(timing.n_steps + 1, chunk_rows)
        keep: list[Any] = []  # arrays the C side points into, alive until it returns
        sides = []
        bufs = []
        for f, values in ((ctl, cvalues), (plt, pvalues)):
            types, vrs, numbers = f.values(values)
            rec_vr = f.vrs(self.record[f.name])
            buf = np.zeros((capacity, len(rec_vr)), dtype=np.float64)
            keep += [types, vrs, numbers, rec_vr, buf]
            bufs.append(buf)
            sides.append(
                _Side(
                    f.name.encode(),
                    f.guid.encode(),
                    f.resource_uri.encode(),
                    len(values),
                    types.ctypes.data_as(_INTS),
                    vrs.ctypes.data_as(_UINTS),
                    numbers.ctypes.data_as(_DOUBLES),
                    len(rec_vr),
                    rec_vr.ctypes.data_as(_UINTS),
                    buf.ctypes.data_as(_DOUBLES),
                )
            )
        c2p, p2c = self.links["to_plant"], self.links["to_controller"]
        c_out, p_in = ctl.vrs([a for a, _ in c2p]), plt.vrs([b for _, b in c2p])
        p_out, c_in = plt.vrs([a for a, _ in p2c]), ctl.vrs([b for _, b in p2c])
        keep += [c_out, p_in, p_out, c_in]
        stop_arrays = self._stop_arrays(rule)
        keep += stop_arrays
        collected: list[np.ndarray] = []
        emit: Sink = collected.append if sink is None else sink
        state = {"emitted": 0, "pending": None}

        def block(count: int) -> np.ndarray:
            start = state["emitted"]
            columns = {TIME: timing.grid(start + count, start)}
            for f, buf in ((ctl, bufs[0]), (plt, bufs[1])):
                for j, name in enumerate(self.record[f.name]):
                    columns[f"{f.name}.{name}"] = buf[:count, j]
            return structured(columns)

        def flush(_ctx: int, count: int) -> int:
            try:
                with deferred_interrupt():  # the block is handed over whole, or not at all
                    data = block(count)
                    state["emitted"] += count
                    emit(data)
                return 0
            except BaseException as exc:  # noqa: BLE001 - Ctrl-C above all: end the run
                state["pending"] = exc
                return 1

        flush_fn = _FLUSH(flush)
        spec = _Spec(
            timing.start_time,
            timing.step_size,
            timing.n_steps,
            timing.latency_steps,
            COUPLING_CODES[timing.coupling],
            timing.clock == "ns",
            round(timing.start_time * 1e9),  # whole nanoseconds (Timing checks it)
            round(timing.step_size * 1e9),
            len(c2p),
            c_out.ctypes.data_as(_UINTS),
            p_in.ctypes.data_as(_UINTS),
            len(p2c),
            p_out.ctypes.data_as(_UINTS),
            c_in.ctypes.data_as(_UINTS),
            sides[0],
            sides[1],
            len(rule.conditions) if rule is not None else 0,
            *(a.ctypes.data_as(_INTS if a.dtype == np.intc else _DOUBLES) for a in stop_arrays),
            capacity,
            flush_fn,
            None,
        )
        outcome = _Outcome()
        loop_start = time.perf_counter()
        self._lib.nb_run(ctl.handle, plt.handle, ctypes.byref(spec), ctypes.byref(outcome))
        loop_time = time.perf_counter() - loop_start
        done = int(outcome.rows)
        pending = state["pending"]
        error = None if outcome.aborted else self._error(outcome, cvalues, pvalues, timing)
        if outcome.phase >= 3 and done > state["emitted"]:
            emit(block(done - state["emitted"]))
            state["emitted"] = done
        stopped = rule.conditions[outcome.stopped - 1].reason if outcome.stopped else None
        info = {
            **timing.as_dict(),
            "steps": max(done - 1, 0),
            "stop_time": timing.time(max(done - 1, 0)),
            "rows": done,
            "controller": ctl.label,
            "plant": plt.label,
            "connections": {k: [f"{a} -> {b}" for a, b in v] for k, v in self.links.items()},
            "warnings": {f.name: f.warnings() for f in (ctl, plt)},
            "loop_time_s": loop_time,
            "engine": "native",
            "wall_time_s": time.perf_counter() - wall_start,
        }
        if stopped is not None:
            info["stopped"] = stopped
        if error is not None and outcome.phase < 3:
            raise error
        if pending is not None and not isinstance(pending, KeyboardInterrupt):
            raise pending  # the sink failed
        result = CosimResult(
            concatenate(collected) if sink is None and collected else block(0),
            complete=error is None and stopped is None and pending is None,
            error="interrupted" if pending is not None else None if error is None else str(error),
            info=info,
            stopped=stopped,
        )
        if pending is not None:
            raise RunInterrupted(result) from pending
        if error is not None:
            error.result = result
            raise error
        return result

    def _stop_arrays(self, rule: StopRule | None) -> list[np.ndarray]:
        """The stop rule as the C arrays of nb_spec: stop_side, stop_op, stop_terms,
        stop_threshold, term_coef, term_a, term_b (columns of the recorded rows)."""
        conditions = rule.conditions if rule is not None else ()
        column = {f: {n: j for j, n in enumerate(self.record[f])} for f in PARTICIPANTS}
        side, op, first, threshold, coef, a, b = [], [], [0], [], [], [], []
        for c in conditions:
            side.append(PARTICIPANTS.index(c.participant))
            op.append(OPS.index(c.op))
            threshold.append(c.threshold)
            for k, names in c.terms:
                cols = [column[c.participant][n] for n in names] + [-1, -1]
                coef.append(k)
                a.append(cols[0])
                b.append(cols[1])
            first.append(len(coef))
        ints = [np.ascontiguousarray(x or [0], dtype=np.intc) for x in (side, op, first)]
        reals = [np.ascontiguousarray(x or [0.0], dtype=np.float64) for x in (threshold, coef)]
        terms = [np.ascontiguousarray(x or [0], dtype=np.intc) for x in (a, b)]
        return [*ints, *reals, *terms]

    def _error(
        self,
        outcome: _Outcome,
        cvalues: Mapping[str, Any],
        pvalues: Mapping[str, Any],
        timing: Timing,
    ) -> CosimError | None:
        """The exception the Python master raises for this outcome (None if complete)."""
        if not outcome.failed:
            return None
        if outcome.phase == 0:
            raise MemoryError("the native master could not allocate its buffers")
        f = self.controller if outcome.who == 0 else self.plant
        assert f is not None
        messages = f.messages(outcome.n_log)
        function = outcome.function.decode()
        if outcome.phase == 1:
            log = ("; FMU log: " + " | ".join(messages[-5:])) if messages else ""
            return FMULoadError(
                f"cannot instantiate {f.name} FMU {f.path}: {function} returned NULL{log}"
            )
        if outcome.set_index >= 0:
            values = cvalues if outcome.who == 0 else pvalues
            name = list(values)[outcome.set_index]
            function = f"fmi2Set{f.variables[name].type} ({name} = {values[name]!r})"
        status = outcome.status
        label = STATUS[status] if 0 <= status < len(STATUS) else f"status {status}"
        if outcome.status == 4:  # Fatal: every instance of the library is corrupted
            f.open()
        return FMUCallError(f.label, function, outcome.time, label, messages)


_SHARED: dict[tuple[Any, ...], tuple[tuple[Any, ...], NativeMaster]] = {}


def shared_master(
    controller: str | os.PathLike,
    plant: str | os.PathLike,
    record: Mapping[str, Sequence[str]] | None = None,
) -> NativeMaster:
    """The process's master for these FMU files and recording, loaded once (and again
    when a file changed: the FMUs may be rebuilt while a sweep runs)."""
    paths = (Path(controller), Path(plant))
    key = (*paths, tuple(sorted((k, tuple(v)) for k, v in (record or {}).items())))
    stamps = tuple((p.stat().st_mtime_ns, p.stat().st_size) if p.is_file() else None for p in paths)
    stamped, master = _SHARED.get(key, (None, None))
    if master is None or stamped != stamps:
        if master is not None:
            _SHARED.pop(key)
            master.close()
        master = NativeMaster(controller, plant, record)
        _SHARED[key] = (stamps, master)
    return master


@atexit.register
def _close_shared() -> None:
    while _SHARED:
        _SHARED.popitem()[1][1].close()
