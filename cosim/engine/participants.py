"""The participants of a co-simulation: the ``Slave`` interface and the FMI 2 and FMI 3
Co-Simulation FMUs behind it (fmpy's ``FMU2Slave`` / ``FMU3Slave``, with ctypes prototypes
on the raw FMI functions for the hot loop; :mod:`cosim.engine.master`, "Speed")."""

from __future__ import annotations

import ctypes
import shutil
import tempfile
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Slave

from cosim.engine.errors import STATUS, CosimError, FMUCallError, FMULoadError
from cosim.engine.timing import Timing

#: Log messages kept per FMU (the newest).
MAX_MESSAGES = 200

_GET_SET = ctypes.PYFUNCTYPE(
    ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p
)
_DO_STEP = ctypes.PYFUNCTYPE(
    ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int
)
#: fmi3Get/Set{Float64,Int32,Boolean}(instance, vr, nvr, values, nValues)
_GET_SET3 = ctypes.PYFUNCTYPE(
    ctypes.c_int,
    ctypes.c_void_p,
    ctypes.c_void_p,
    ctypes.c_size_t,
    ctypes.c_void_p,
    ctypes.c_size_t,
)
#: fmi3DoStep(instance, t, h, noSetFMUStatePriorToCurrentPoint, &eventHandlingNeeded,
#: &terminateSimulation, &earlyReturn, &lastSuccessfulTime)
_DO_STEP3 = ctypes.PYFUNCTYPE(
    ctypes.c_int,
    ctypes.c_void_p,
    ctypes.c_double,
    ctypes.c_double,
    ctypes.c_bool,
    ctypes.c_void_p,
    ctypes.c_void_p,
    ctypes.c_void_p,
    ctypes.c_void_p,
)
#: A get/set function of the hot loop: ``f(instance, vrs, n, values) -> status``.
GetSet = Callable[[int, int, int, int], int]
#: A doStep of the hot loop: ``f(instance, t, h, no_set_prior) -> status``.
DoStep = Callable[[int, float, float, int], int]


class Slave:
    """What the master needs of a participant; recording buffers are shared here.

    Subclasses set ``name`` (column prefix), ``label`` (for messages), ``inputs`` and
    ``outputs`` (connectable Real variables), ``parameters`` (names settable before
    initialization), ``recorded`` ((name, kind) in model order, kind ``"real"``,
    ``"int"`` or ``"bool"``) and implement ``setup``, ``get_outputs``, ``set_inputs``,
    ``record``, ``do_step`` and ``close``.

    After :meth:`bind`, ``reals`` (float64), ``ints`` (int32) and ``bools``
    (``bool_dtype``: int32 like fmi2Boolean, or 1-byte like fmi3Boolean) are the
    recording buffers, one row per communication point; the columns of ``reals`` are
    ``real_order``: the outputs other participants read first, in the order they read
    them, so that a source row is one contiguous block. The buffers hold a window of the
    run (the master flushes and reuses them, :func:`cosim.engine.master.cosimulate`):
    buffer row ``row`` is communication point ``row + row0``.
    """

    name: str
    label: str
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    parameters: tuple[str, ...] = ()
    recorded: tuple[tuple[str, str], ...] = ()
    #: dtype of the Boolean recording buffer (the FMI boolean type).
    bool_dtype: type = np.int32
    #: The communication point of buffer row 0 (set by the master as it reuses the buffers).
    row0: int = 0

    def names(self, kind: str) -> list[str]:
        return [n for n, k in self.recorded if k == kind]

    def bind(self, rows: int, first_reals: Sequence[str], timing: Timing) -> None:
        """Allocate the recording buffers for ``rows`` points; ``first_reals`` lead."""
        reals = self.names("real")
        missing = [n for n in first_reals if n not in reals]
        if missing:
            raise CosimError(f"{self.label}: {missing} are not recorded Real variables")
        self.real_order = list(first_reals) + [n for n in reals if n not in first_reals]
        self.reals = np.zeros((rows, len(self.real_order)), dtype=np.float64)
        self.ints = np.zeros((rows, len(self.names("int"))), dtype=np.int32)
        self.bools = np.zeros((rows, len(self.names("bool"))), dtype=self.bool_dtype)
        self.timing = timing

    def connect(self, source: np.ndarray) -> None:
        """Inputs (in ``inputs`` order) come from ``source[row, :len(inputs)]``."""
        self.source = source

    def point(self, row: int) -> int:
        """The communication point n of buffer row ``row`` (0 for a row < 0: before any)."""
        return row + self.row0 if row >= 0 else 0

    def columns(self, rows: int, start: int = 0) -> dict[str, np.ndarray]:
        """``{name.variable: recorded values}`` of buffer rows ``start`` .. ``rows - 1``,
        model order (views of the buffers)."""
        index = {
            "real": {n: i for i, n in enumerate(self.real_order)},
            "int": {n: i for i, n in enumerate(self.names("int"))},
            "bool": {n: i for i, n in enumerate(self.names("bool"))},
        }
        buffers = {"real": self.reals, "int": self.ints, "bool": self.bools}
        out = {}
        for name, kind in self.recorded:
            values = buffers[kind][start:rows, index[kind][name]]
            out[f"{self.name}.{name}"] = values.astype(bool) if kind == "bool" else values
        return out

    def setup(
        self, start_time: float, values: Mapping[str, float | int | bool]
    ) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def close(self) -> None:  # pragma: no cover - interface
        pass


class FMUSlave(Slave):
    """A Co-Simulation FMU loaded with fmpy: what FMI 2.0 and FMI 3.0 have in common.

    Loading, logging, the recording buffers, the value references and the hot loop are
    generic; the subclasses :class:`FMI2Slave` and :class:`FMI3Slave` give the hooks of
    their FMI version: the fmpy class, the variable types, the FMI function names, the
    instantiation, the initialization sequence and the ctypes prototypes of the hot loop.
    :func:`open_slave` picks the subclass by the ``fmiVersion`` of the model description.

    Records every non-parameter variable (inputs, outputs, locals) of a real, integer or
    boolean type of the version (``TYPES``); variables of other types are not recorded.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.
    name : str
        Participant name, the prefix of its columns (``controller``, ``plant``).
    model_description : fmpy ModelDescription, optional
        Its model description, if already read (:func:`open_slave`).

    Raises
    ------
    FMULoadError
        If the file is missing, not a readable FMU, not a Co-Simulation FMU of this FMI
        version, or cannot be instantiated; the message names the file.
    """

    #: ``fmiVersion`` of the model descriptions this class loads.
    FMI_VERSION: str
    #: The fmpy class of the instance.
    FMPY_CLASS: type
    #: Variable type in modelDescription.xml -> (recorded kind, fmpy setter, Python type).
    TYPES: Mapping[str, tuple[str, str, type]]
    #: Prefix of the FMI function names (``fmi2``, ``fmi3``).
    PREFIX: str
    #: Role in the hot loop -> FMI function (``get_real``, ``set_real``, ``get_int``,
    #: ``get_bool``, ``do_step``).
    FUNCTIONS: Mapping[str, str]

    def __init__(self, path: str | Path, name: str, model_description: Any = None) -> None:
        self.path = Path(path)
        self.name = name
        self.label = f"{name} FMU {self.path}"
        self._messages: deque[str] = deque(maxlen=MAX_MESSAGES)
        self.warnings = 0
        self._dir: str | None = None
        self.fmu: Any = None
        self._instantiated = False
        md = model_description or read_description(self.path, name)
        if md.fmiVersion != self.FMI_VERSION or md.coSimulation is None:
            raise FMULoadError(
                f"{name} FMU {self.path} is not an FMI {self.FMI_VERSION} Co-Simulation FMU "
                f"(fmiVersion {md.fmiVersion}, co-simulation: {md.coSimulation is not None})"
            )
        self.model_description = md
        try:
            self._dir = tempfile.mkdtemp(prefix=f"cosim-{name}-")
            extract(str(self.path), self._dir)
            self.fmu = self.FMPY_CLASS(
                guid=md.guid,
                unzipDirectory=self._dir,
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=name,
            )
        except Exception as exc:
            self.close()
            raise FMULoadError(f"cannot load {name} FMU {self.path}: {exc}") from exc
        try:
            self._instantiate()
        except Exception as exc:
            self.close()
            raise FMULoadError(
                f"cannot instantiate {name} FMU {self.path}: {exc}{self._log_suffix()}"
            ) from exc
        self._instantiated = True
        self._c = self.fmu.component
        self._variables = {v.name: v for v in md.modelVariables}
        kind = {n: t[0] for n, t in self.TYPES.items()}
        self.recorded = tuple(
            (v.name, kind[v.type])
            for v in md.modelVariables
            if v.type in kind and v.causality in ("input", "output", "local")
        )
        real = [v for v in md.modelVariables if kind.get(v.type) == "real"]
        self.inputs = tuple(v.name for v in real if v.causality == "input")
        self.outputs = tuple(v.name for v in real if v.causality == "output")
        self.parameters = tuple(v.name for v in md.modelVariables if v.causality == "parameter")
        dll, f = self.fmu.dll, self.FUNCTIONS
        addr = {r: ctypes.cast(getattr(dll, f[r]), ctypes.c_void_p).value for r in f}
        self._get_real = self._get_set(addr["get_real"])
        self._set_real = self._get_set(addr["set_real"])
        self._get_int = self._get_set(addr["get_int"])
        self._get_bool = self._get_set(addr["get_bool"])
        self._do_step = self._stepper(addr["do_step"])

    # -- hooks of the FMI version -----------------------------------------------------
    def _instantiate(self) -> None:  # pragma: no cover - interface
        """Instantiate ``self.fmu`` for Co-Simulation with the logger :meth:`_log`."""
        raise NotImplementedError

    def _setup_experiment(self, start_time: float) -> None:  # pragma: no cover - interface
        """What precedes the start values (the FMU is in state Instantiated)."""
        raise NotImplementedError

    def _enter_initialization(self, start_time: float) -> None:  # pragma: no cover
        """Enter Initialization Mode at ``start_time`` (after the start values)."""
        raise NotImplementedError

    @staticmethod
    def _get_set(address: int) -> GetSet:  # pragma: no cover - interface
        """The get/set function at ``address`` as a :data:`GetSet`."""
        raise NotImplementedError

    def _stepper(self, address: int) -> DoStep:  # pragma: no cover - interface
        """The doStep function at ``address`` as a :data:`DoStep`."""
        raise NotImplementedError

    # -- logging --------------------------------------------------------------------
    def _log(self, status: int, message: str) -> None:
        label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
        self._messages.append(f"[{label}] {message}")

    @property
    def messages(self) -> list[str]:
        """The FMU's log messages so far (the newest ``MAX_MESSAGES``)."""
        return list(self._messages)

    def _log_suffix(self) -> str:
        return ("; FMU log: " + " | ".join(list(self._messages)[-5:])) if self._messages else ""

    def _fail(self, function: str, t: float, status: int) -> None:
        """Raise FMUCallError for an error status; count warnings."""
        if status == 1:
            self.warnings += 1
            return
        raise FMUCallError(self.label, function, t, _status_name(status), self.messages)

    def _checked(self, function: str, t: float, call: Callable[[], Any]) -> None:
        """``call()`` through fmpy; an error status becomes FMUCallError naming ``function``."""
        try:
            call()
        except FMICallException as exc:
            raise FMUCallError(
                self.label, function, t, _status_name(exc.status), self.messages
            ) from exc

    # -- set-up -----------------------------------------------------------------------
    def setup(self, start_time: float, values: Mapping[str, float | int | bool]) -> None:
        """Set up the experiment, set parameters and start values, initialize.

        Raises
        ------
        ValueError
            If a name is not a variable of the FMU, or of a type that cannot be set.
        FMUCallError
            If the FMU refuses a value or the initialization.
        """
        unknown = [n for n in values if n not in self._variables]
        if unknown:
            raise ValueError(
                f"{self.label} has no variable(s) {', '.join(map(repr, unknown))}; "
                f"parameters are {', '.join(self.parameters)}"
            )
        self._setup_experiment(start_time)
        for name, value in values.items():
            v = self._variables[name]
            if v.type not in self.TYPES:
                raise ValueError(f"{self.label}: cannot set {v.type} variable {name}")
            _, setter, kind = self.TYPES[v.type]
            function = f"{self.PREFIX}{setter[0].upper()}{setter[1:]} ({name} = {value!r})"
            call = partial(getattr(self.fmu, setter), [v.valueReference], [kind(value)])
            self._checked(function, start_time, call)
        self._enter_initialization(start_time)
        self._checked(
            f"{self.PREFIX}ExitInitializationMode", start_time, self.fmu.exitInitializationMode
        )

    def bind(self, rows: int, first_reals: Sequence[str], timing: Timing) -> None:
        super().bind(rows, first_reals, timing)
        var = self._variables

        def vrs(names: Sequence[str]) -> ctypes.Array:
            return (ctypes.c_uint * max(1, len(names)))(*[var[n].valueReference for n in names])

        self._vr_arrays = [vrs(self.real_order), vrs(self.names("int")), vrs(self.names("bool"))]
        self._vr_out = vrs(first_reals)
        self._vr_out_addr = ctypes.addressof(self._vr_out)
        self._n_out = len(first_reals)
        self._record_calls = [
            (f, ctypes.addressof(vr), buf.shape[1], buf.ctypes.data, buf.strides[0], fname)
            for f, vr, buf, fname in zip(
                (self._get_real, self._get_int, self._get_bool),
                self._vr_arrays,
                (self.reals, self.ints, self.bools),
                (self.FUNCTIONS[r] for r in ("get_real", "get_int", "get_bool")),
                strict=True,
            )
            if buf.shape[1] > 0
        ]
        self._rbase, self._rstride = self.reals.ctypes.data, self.reals.strides[0]
        self._t0, self._h = timing.start_time, timing.step_size

    def connect(self, source: np.ndarray) -> None:
        super().connect(source)
        if source.dtype != np.float64 or not source.flags.c_contiguous:
            raise CosimError("input source must be a C-contiguous float64 array")
        self._vr_in = (ctypes.c_uint * max(1, len(self.inputs)))(
            *[self._variables[n].valueReference for n in self.inputs]
        )
        self._vr_in_addr = ctypes.addressof(self._vr_in)
        self._n_in = len(self.inputs)
        self._zeros = (ctypes.c_double * max(1, self._n_in))()
        self._zeros_addr = ctypes.addressof(self._zeros)
        self._sbase, self._sstride = source.ctypes.data, source.strides[0]

    # -- the hot loop -------------------------------------------------------------------
    def get_outputs(self, row: int) -> None:
        """Read the connected outputs into row ``row`` of ``reals``."""
        if self._n_out:
            s = self._get_real(
                self._c, self._vr_out_addr, self._n_out, self._rbase + row * self._rstride
            )
            if s:
                self._fail(self.FUNCTIONS["get_real"], self._t0 + self.point(row) * self._h, s)

    def set_inputs(self, row: int) -> None:
        """Set the inputs from row ``row`` of the source (zeros if ``row < 0``)."""
        if self._n_in:
            src = self._sbase + row * self._sstride if row >= 0 else self._zeros_addr
            s = self._set_real(self._c, self._vr_in_addr, self._n_in, src)
            if s:
                self._fail(self.FUNCTIONS["set_real"], self._t0 + self.point(row) * self._h, s)

    def record(self, row: int) -> None:
        """Read every recorded variable into row ``row`` of the buffers."""
        c = self._c
        for f, vr, n, base, stride, fname in self._record_calls:
            s = f(c, vr, n, base + row * stride)
            if s:
                self._fail(fname, self._t0 + self.point(row) * self._h, s)

    def do_step(self, t: float, h: float) -> None:
        s = self._do_step(self._c, t, h, 1)
        if s:
            self._fail(self.FUNCTIONS["do_step"], t, s)

    # -- tear-down ----------------------------------------------------------------------
    def close(self) -> None:
        """Terminate (if possible), free the instance and the library, remove the files."""
        fmu, self.fmu = self.fmu, None
        if fmu is not None:
            if self._instantiated:
                try:
                    fmu.terminate()
                except Exception:  # noqa: S110 - after an error terminate may be refused
                    pass
                try:
                    fmu.freeInstance()
                except Exception:  # noqa: S110
                    pass
            try:
                fmu.freeLibrary()
            except Exception:  # noqa: S110
                pass
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None


class FMI2Slave(FMUSlave):
    """An FMI 2.0 Co-Simulation FMU (fmpy ``FMU2Slave``).

    FMI 2.0: ``fmi2Instantiate`` with ``fmi2CallbackFunctions`` (the logger's message is
    a format string: ``%%`` is ``%``), ``fmi2SetupExperiment`` before the start values,
    ``fmi2EnterInitializationMode`` / ``fmi2ExitInitializationMode``; ``fmi2GetReal`` ...
    ``fmi2DoStep`` are called through ``PYFUNCTYPE`` prototypes on their addresses.
    """

    FMI_VERSION = "2.0"
    PREFIX = "fmi2"
    FMPY_CLASS = FMU2Slave
    TYPES: Mapping[str, tuple[str, str, type]] = {
        "Real": ("real", "setReal", float),
        "Integer": ("int", "setInteger", int),
        "Enumeration": ("int", "setInteger", int),
        "Boolean": ("bool", "setBoolean", bool),
    }
    FUNCTIONS: Mapping[str, str] = {
        "get_real": "fmi2GetReal",
        "set_real": "fmi2SetReal",
        "get_int": "fmi2GetInteger",
        "get_bool": "fmi2GetBoolean",
        "do_step": "fmi2DoStep",
    }

    def _instantiate(self) -> None:
        from fmpy import calloc, free

        def logger(env, instance, status, category, message):  # noqa: ARG001
            text = message.decode("utf-8", "replace").replace("%%", "%") if message else ""
            self._log(status, text)

        self._logger = fmi2CallbackLoggerTYPE(logger)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = self._logger
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = callbacks
        self.fmu.instantiate(callbacks=callbacks)

    def _setup_experiment(self, start_time: float) -> None:
        call = partial(self.fmu.setupExperiment, startTime=start_time)
        self._checked("fmi2SetupExperiment", start_time, call)

    def _enter_initialization(self, start_time: float) -> None:
        self._checked("fmi2EnterInitializationMode", start_time, self.fmu.enterInitializationMode)

    @staticmethod
    def _get_set(address: int) -> GetSet:
        return _GET_SET(address)

    def _stepper(self, address: int) -> DoStep:
        return _DO_STEP(address)


class FMI3Slave(FMUSlave):
    """An FMI 3.0 Co-Simulation FMU (fmpy ``FMU3Slave``), without event mode.

    What differs from FMI 2.0 (FMI 3.0 standard):

    - ``fmi3InstantiateCoSimulation`` with ``eventModeUsed = earlyReturnAllowed = false``
      and no intermediate variables; log messages arrive through the
      ``fmi3LogMessageCallback`` as plain text, not as a format string (section 2.3,
      "State Machine and Semantics", state Start and End);
    - there is no ``fmi3SetupExperiment``: the start values are set in state Instantiated,
      then ``fmi3EnterInitializationMode(toleranceDefined, tolerance, startTime,
      stopTimeDefined, stopTime)`` takes the start time (section 2.3, state Instantiated);
    - ``fmi3GetFloat64`` / ``fmi3SetFloat64``, ``fmi3GetInt32``, ``fmi3GetBoolean`` take
      ``nValues`` after the value array (section 2.2.6, "Getting and Setting Variable
      Values"; scalar variables: nValues = nValueReferences); ``fmi3Boolean`` is the 1-byte
      C ``bool`` (section 2.2.2, "Platform Dependent Definitions"), so the Boolean
      recording buffer is ``numpy.bool_`` (``bool_dtype``), read as bool by :meth:`columns`;
    - ``fmi3DoStep`` returns ``eventHandlingNeeded``, ``terminateSimulation``,
      ``earlyReturn`` and ``lastSuccessfulTime`` (section 4.2.1, "State: Step Mode"):
      with event mode and early return off, any of the three flags set ends the run with
      :class:`FMUCallError`;
    - statuses (``fmi3OK`` .. ``fmi3Fatal``) have the FMI 2 values (section 2.2.3).

    The hot loop is that of :class:`FMUSlave`: the get/set prototypes take the count
    twice through a small closure, one Python call more per FMI call than FMI 2.

    Notes
    -----
    In Step Mode, FMI 3.0 (section 4.2.1) does not allow ``fmi3Get{VariableType}`` after
    ``fmi3Set{VariableType}`` without ``fmi3DoStep`` in between. The Gauss-Seidel order
    reads the controller's outputs right after setting its inputs (direct feedthrough), and
    both orders record the plant after setting its inputs; the SafetyController FMU keeps
    the FMI 2 semantics there (its core is the FMI 2 one) and answers as FMI 2 does. A
    strictly conforming FMI 3 FMU may refuse such a call (then :class:`FMUCallError`).
    """

    FMI_VERSION = "3.0"
    PREFIX = "fmi3"
    FMPY_CLASS = FMU3Slave
    bool_dtype = np.bool_
    TYPES: Mapping[str, tuple[str, str, type]] = {
        "Float64": ("real", "setFloat64", float),
        "Int32": ("int", "setInt32", int),
        "Boolean": ("bool", "setBoolean", bool),
    }
    FUNCTIONS: Mapping[str, str] = {
        "get_real": "fmi3GetFloat64",
        "set_real": "fmi3SetFloat64",
        "get_int": "fmi3GetInt32",
        "get_bool": "fmi3GetBoolean",
        "do_step": "fmi3DoStep",
    }
    #: The output flags of fmi3DoStep, in the order of its arguments.
    STEP_FLAGS = ("eventHandlingNeeded", "terminateSimulation", "earlyReturn")

    def _instantiate(self) -> None:
        def logger(env, status, category, message):  # noqa: ARG001
            self._log(status, message.decode("utf-8", "replace") if message else "")

        self.fmu.instantiate(logMessage=logger)

    def _setup_experiment(self, start_time: float) -> None:
        """Nothing: FMI 3.0 moved the experiment into fmi3EnterInitializationMode."""

    def _enter_initialization(self, start_time: float) -> None:
        call = partial(self.fmu.enterInitializationMode, startTime=start_time)
        self._checked("fmi3EnterInitializationMode", start_time, call)

    @staticmethod
    def _get_set(address: int) -> GetSet:
        f = _GET_SET3(address)

        def counted(instance: int, vrs: int, n: int, values: int) -> int:
            return f(instance, vrs, n, values, n)

        return counted

    def _stepper(self, address: int) -> DoStep:
        f = _DO_STEP3(address)
        # the three fmi3Boolean flags in the first bytes of one 32-bit word: one read
        # tells whether any is set; lastSuccessfulTime in a double
        self._flags, self._last_time = ctypes.c_uint32(), ctypes.c_double()
        flags = ctypes.addressof(self._flags)
        last = ctypes.addressof(self._last_time)

        def step(instance: int, t: float, h: float, no_set_prior: int) -> int:
            return f(instance, t, h, no_set_prior, flags, flags + 1, flags + 2, last)

        return step

    def do_step(self, t: float, h: float) -> None:
        super().do_step(t, h)
        if self._flags.value:
            raised = bytes(self._flags)[: len(self.STEP_FLAGS)]
            names = [n for n, b in zip(self.STEP_FLAGS, raised, strict=True) if b]
            raise FMUCallError(
                self.label,
                "fmi3DoStep",
                t,
                f"{' and '.join(names)} = true (event mode and early return are off; "
                f"lastSuccessfulTime = {self._last_time.value:.9g})",
                self.messages,
            )


class FMI3ClockedSlave(FMI3Slave):
    """An FMI 3.0 Co-Simulation FMU with one input clock (``hasEventMode="true"``), run in
    event mode: the controller that samples when its clock ticks
    (``SafetyControllerClocked``, docs/controller-fmu.md).

    What differs from :class:`FMI3Slave` (FMI 3.0 section 4.2, "Co-Simulation with event
    mode", and 2.2.8, "Clocks"):

    - ``fmi3InstantiateCoSimulation`` with ``eventModeUsed = true``; after
      ``fmi3ExitInitializationMode`` the FMU is in Event Mode;
    - the clock's interval: the ``intervalDecimal`` attribute of a constant clock, or
      ``fmi3GetIntervalDecimal`` after initialization for a fixed one; it must be an integer
      number K of communication steps (else :class:`TimingError`), and the clock ticks at
      every K-th point t_n, n = 0, K, 2K, ...;
    - at a tick, :meth:`set_inputs` enters Event Mode (``fmi3EnterEventMode``, except right
      after initialization), activates the clock (``fmi3SetClock``), sets the clocked inputs
      and calls ``fmi3UpdateDiscreteStates`` until no update is needed; the outputs are then
      read in Event Mode (Gauss-Seidel) and :meth:`do_step` returns to Step Mode
      (``fmi3EnterStepMode``) before ``fmi3DoStep``. Between ticks the clocked inputs are not
      set (the FMU holds its sample).

    Under Gauss-Seidel the loop equals the plain controller's (whose samples are due at the
    same points). Under Jacobi the outputs read at a tick come before it (those of the last
    tick); with K = 1 that is the plain controller's Jacobi loop too.
    """

    def __init__(self, path: str | Path, name: str, model_description: Any = None) -> None:
        super().__init__(path, name, model_description)
        clocks = [v for v in self.model_description.modelVariables if v.type == "Clock"]
        if (
            len(clocks) != 1
            or clocks[0].causality != "input"
            or clocks[0].intervalVariability not in ("constant", "fixed")
        ):
            self.close()
            found = ", ".join(f"{c.name} ({c.causality}, {c.intervalVariability})" for c in clocks)
            raise FMULoadError(
                f"{self.label}: only one input clock of constant or fixed interval is "
                f"supported, found {found}"
            )
        self.clock = clocks[0]
        self._event_mode = False
        self.ticks_every = 1

    def _instantiate(self) -> None:
        def logger(env, status, category, message):  # noqa: ARG001
            self._log(status, message.decode("utf-8", "replace") if message else "")

        self.fmu.instantiate(eventModeUsed=True, logMessage=logger)

    def setup(self, start_time: float, values: Mapping[str, float | int | bool]) -> None:
        super().setup(start_time, values)
        self._event_mode = True  # after fmi3ExitInitializationMode with eventModeUsed
        self._start_time = start_time

    def interval(self) -> float:
        """The clock's interval (s): its ``intervalDecimal`` or ``fmi3GetIntervalDecimal``."""
        if self.clock.intervalVariability == "constant":
            return float(self.clock.intervalDecimal)
        from fmpy.fmi3 import fmi3Float64, fmi3IntervalQualifier, fmi3ValueReference

        vr = (fmi3ValueReference * 1)(self.clock.valueReference)
        value, qualifier = (fmi3Float64 * 1)(), (fmi3IntervalQualifier * 1)()
        call = partial(self.fmu.fmi3GetIntervalDecimal, self._c, vr, 1, value, qualifier)
        self._checked("fmi3GetIntervalDecimal", self._start_time, call)
        return float(value[0])

    def bind(self, rows: int, first_reals: Sequence[str], timing: Timing) -> None:
        from cosim.engine.errors import TimingError
        from cosim.engine.timing import MULTIPLE_RTOL

        super().bind(rows, first_reals, timing)
        interval = self.interval()
        ratio = interval / timing.step_size
        k = round(ratio)
        if k < 1 or abs(ratio - k) > MULTIPLE_RTOL * ratio:
            raise TimingError(
                f"{self.label}: its clock {self.clock.name} ticks every {interval:g} s, not "
                f"a whole number of communication steps h = {timing.step_size:g} s"
            )
        self.ticks_every = k
        from fmpy.fmi3 import fmi3Clock

        self._tick = (fmi3Clock * 1)(True)
        self._clock_vr = (ctypes.c_uint * 1)(self.clock.valueReference)
        self._times = timing

    def _fmi3(self, function: str, t: float, *args: Any) -> None:
        call = partial(getattr(self.fmu, function), self._c, *args)
        self._checked(function, t, call)

    def set_inputs(self, row: int) -> None:
        """At a tick (the communication point of buffer row ``row``, ``point(row)``, a
        multiple of ``ticks_every``): Event Mode, the clock, the clocked inputs,
        ``fmi3UpdateDiscreteStates``; else nothing."""
        if row < 0 or self.point(row) % self.ticks_every:
            return
        t = self._times.time(self.point(row))
        if not self._event_mode:
            self._fmi3("fmi3EnterEventMode", t)
            self._event_mode = True
        self._fmi3("fmi3SetClock", t, self._clock_vr, 1, self._tick)
        super().set_inputs(row)
        for _ in range(100):
            needs_update, terminate, *_ = self.fmu.updateDiscreteStates()
            if terminate:
                raise FMUCallError(
                    self.label,
                    "fmi3UpdateDiscreteStates",
                    t,
                    "terminateSimulation = true",
                    self.messages,
                )
            if not needs_update:
                break

    def do_step(self, t: float, h: float) -> None:
        if self._event_mode:
            self._fmi3("fmi3EnterStepMode", t)
            self._event_mode = False
        super().do_step(t, h)


def has_input_clock(model_description: Any) -> bool:
    """Whether an FMI 3 model description declares an input clock."""
    return any(
        v.type == "Clock" and v.causality == "input" for v in model_description.modelVariables
    )


#: The participant class of each supported ``fmiVersion`` (FMI 3 with an input clock:
#: :class:`FMI3ClockedSlave`, :func:`has_input_clock`).
FMU_CLASSES: Mapping[str, type[FMUSlave]] = {"2.0": FMI2Slave, "3.0": FMI3Slave}


def _status_name(status: int) -> str:
    return STATUS[status] if 0 <= status < len(STATUS) else f"status {status}"


def read_description(path: Path, name: str) -> Any:
    """The model description of the FMU ``path``.

    Raises
    ------
    FMULoadError
        If the file is missing or not a readable FMU; the message names the file.
    """
    if not path.is_file():
        raise FMULoadError(
            f"{name} FMU not found: {path}"
            + ("" if path.suffix != ".fmu" else " (build the FMUs with `cosim build`)")
        )
    try:
        return read_model_description(str(path))
    except Exception as exc:  # zipfile.BadZipFile, XML and schema errors, ...
        raise FMULoadError(f"cannot read {name} FMU {path}: {exc}") from exc
