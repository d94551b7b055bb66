"""Fixed-step co-simulation master: a controller FMU against a plant FMU, with fmpy.

Both participants are FMI 2.0 or FMI 3.0 Co-Simulation FMUs (:class:`FMUSlave`: fmpy's
``FMU2Slave`` in :class:`FMI2Slave`, ``FMU3Slave`` in :class:`FMI3Slave`, chosen by the
``fmiVersion`` of the model description; the two versions can be mixed), or any other
:class:`Slave` (the Python controller drop-in, ``cosim.experiments.drop_in.ComponentSlave``,
gives identical trajectories). This module knows no model: it imports nothing of the
controller or the plants. The participants live in :mod:`cosim.engine.participants`, the
grid in :mod:`cosim.engine.timing`, the errors in :mod:`cosim.engine.errors`; this module
couples them and re-exports their public names. Variables are connected BY NAME: every
plant input takes the controller output of the same name (u1, u2), every controller input
the plant output of the same
name (x, y, theta, v, omega); an input without a matching output is an error.

Communication grid and timing
-----------------------------
The master steps on the fixed grid t_n = t_start + n h (computed by multiplication,
never accumulated), n = 0 .. N with N = floor((t_stop - t_start) / h). The controller
samples with period Ts = K h, K a positive integer (``Timing.steps_per_sample``; K > 1
observes the plant between samples); Ts not a multiple of h is refused. On the
controller-to-plant connection the master adds a transport latency of L communication
steps (a FIFO): the plant input at t_n is the controller output read at t_{n-L}, and
zero for n < L (before the first value arrives). With the controller's own computation
delay d (parameter ``delay_samples``) the loop delay is exactly d Ts + L h.

Clock (``Timing.clock``): with ``"float"`` (the default) t_n = t_start + n h and every
doStep is given h. With ``"ns"`` the times are libcosim's: integers T_n = T_0 + n H of
nanoseconds, passed to the FMUs as T_n / 1e9 with the step T_{n+1} / 1e9 - T_n / 1e9
(libcosim's ``to_double_time_point`` and ``to_double_duration``). The two differ in the
last bit of some t_n and h, which a loop that amplifies rounding errors turns into a
visible difference; with the same clock, order and FMUs, libcosim and this master agree
bit for bit (``tests/test_libcosim.py``).

Coupling order
--------------
Two orders (``Timing.coupling``). Both set the controller's inputs before its outputs are
read at t_0 (initial values propagated); they differ in which controller output the
plant gets from t_1 on.

**Gauss-Seidel** (``"gauss-seidel"``, the default), at every t_n, n = 0 .. N::

    (1) read the plant outputs y(t_n)
    (2) set them as the controller inputs
    (3) read the controller outputs u(t_n)          (direct feedthrough at a sample)
    (4) push u(t_n) into the latency FIFO; set the plant inputs to the FIFO output
        u(t_{n-L}) (0 for n < L)
    (5) record every variable of both FMUs at t_n
    (6) doStep controller and plant over [t_n, t_n + h]   (not after the last point)

**Jacobi** (``"jacobi"``, the fixed-step algorithm of DNV's libcosim): every slave
steps on the inputs of the last exchange, and the outputs are exchanged only after
all slaves have stepped. At t_0 (initial values propagated, as libcosim's
initialization iterations do)::

    (1) read the plant outputs y(t_0); (2) set them as the controller inputs
    (3) read the controller outputs c(t_0) = u(y(t_0))
    (4) push c(t_0) into the FIFO; plant inputs := FIFO output (c(t_0) for L = 0)
    (5) record; (6) doStep both over [t_0, t_1]

and at every t_n, n = 1 .. N::

    (1) read the plant outputs y(t_n)
    (2) read the controller outputs c(t_n): right after its doStep to t_n, BEFORE its
        inputs of t_n are set, i.e. computed from the inputs y(t_{n-1}) it stepped on
    (3) set y(t_n) as the controller inputs
    (4) push c(t_n) into the FIFO; plant inputs := c(t_{n-L}) (0 for n < L)
    (5) record every variable of both FMUs at t_n (the controller's as read in (2))
    (6) doStep controller and plant over [t_n, t_n + h]

So over [t_n, t_{n+1}) the plant holds c(t_n), the output the controller showed at t_n
before it saw y(t_n). For a controller with direct feedthrough (d = 0) at a sample point
t_n = t_k, c(t_n) is the sample's law evaluated on the stale measurement,
u(y(t_{n-1})); the doStep that follows commits u(y(t_n)) (the inputs set in (3)), and
the plant receives that value from t_{n+1} on: one communication step h more loop
delay than Gauss-Seidel from t_1 on, but none at t_0 (there the plant gets u(y(t_0)) at
once, while Gauss-Seidel with ``latency_steps = 1`` gives it 0 over [t_0, t_1)). A
controller without direct feedthrough (d >= 1: its outputs are committed samples) gives
the same plant trajectory under both orders; only its diagnostics at t_n differ.

Timing diagram (Gauss-Seidel, K = 2 steps per sample, d = 1, L = 1; the plant input is
held over [t_n, t_n+1))::

    n (t = n h)  0     1     2     3     4     5     6     7     8
    sample k     0           1           2           3           4
    measured     y0          y1          y2          y3          y4
    controller   0     0     u0    u0    u1    u1    u2    u2    u3
    plant input  0     0     0     u0    u0    u1    u1    u2    u2
                 ^-----------------^
                 u0 = K(y0), computed at t_0, reaches the plant at t_3 = d Ts + L h later

Jacobi, K = 1, d = 0, L = 0 (u_n = K(y_n), the law on the measurement of t_n)::

    n (t = n h)  0     1     2     3     4
    measured     y0    y1    y2    y3    y4
    controller   u0    u0    u1    u2    u3      (read in (2), before the inputs of t_n)
    plant input  u0    u0    u1    u2    u3
                       ^ u1 = K(y1), committed by the doStep at t_1, reaches the plant at t_2

Stop rules and streaming
------------------------
``cosimulate(..., stop=rule)`` ends the run at the first communication point whose
recorded values meet a condition of the :class:`~cosim.engine.stop.StopRule` (data built
by the caller; the master knows no model): that row is the last, ``stopped`` names the
condition's reason, ``complete`` is False. ``cosimulate(..., sink=f)`` hands the rows to
``f`` as they are recorded, in blocks of at most ``chunk_rows`` (structured arrays in
order, the last block at the end, after an error or an interruption too), and keeps none:
the recording buffers hold one block (plus the latency FIFO), so a run of any length
runs in bounded memory. Without a sink the blocks are collected into the result.

Errors
------
Loading problems raise :class:`FMULoadError` (naming the file), bad timing
:class:`TimingError`, an error status of an FMU call :class:`FMUCallError` naming the
FMU, the function, the time, the status and the FMU's log messages (captured by the
fmpy logger callback); its ``result`` holds what was recorded before the error. A Ctrl-C
(``KeyboardInterrupt``) during the loop becomes :class:`RunInterrupted` (a
``KeyboardInterrupt``) whose ``result`` holds the rows recorded so far (handed to the sink
first).

Speed
-----
The hot loop calls the FMI functions of the shared library fmpy loaded
(``FMU2Slave.dll``, ``FMU3Slave.dll``) through ctypes prototypes taking raw addresses
(``PYFUNCTYPE``: no GIL release per call), with preallocated value-reference arrays, and
reads and writes the values directly in preallocated numpy recording buffers: the
recording buffer of the controller outputs is the latency FIFO. FMI 2 calls the
prototypes directly; FMI 3 through one small closure each (the ``nValues`` argument, the
output arguments of ``fmi3DoStep``), a few hundred nanoseconds more per step.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from contextlib import ExitStack
from pathlib import Path

import numpy as np

from cosim.engine.errors import (
    STATUS,
    CosimError,
    FMUCallError,
    FMULoadError,
    RunInterrupted,
    TimingError,
)
from cosim.engine.participants import (
    FMU_CLASSES,
    FMI2Slave,
    FMI3ClockedSlave,
    FMI3Slave,
    FMUSlave,
    Slave,
    has_input_clock,
    read_description,
)
from cosim.engine.results import (
    TIME,
    CosimResult,
    Sink,
    concatenate,
    deferred_interrupt,
    structured,
)
from cosim.engine.stop import StopRule, check_variables
from cosim.engine.timing import CLOCKS, COUPLINGS, MULTIPLE_RTOL, Timing

#: Rows handed to the sink at a time (and recorded between two flushes of the buffers).
CHUNK_ROWS = 1 << 16
#: Rows between two evaluations of a stop rule (vectorized over the rows since the last;
#: the run is cut at the first row that meets it, so where it is evaluated does not change
#: the result).
STOP_CHECK_ROWS = 32

__all__ = [
    "FMU_CLASSES",
    "CLOCKS",
    "COUPLINGS",
    "MULTIPLE_RTOL",
    "STATUS",
    "CosimError",
    "FMI2Slave",
    "FMI3ClockedSlave",
    "FMI3Slave",
    "FMUCallError",
    "FMULoadError",
    "FMUSlave",
    "RunInterrupted",
    "Slave",
    "StopRule",
    "Timing",
    "TimingError",
    "connections",
    "cosimulate",
    "open_slave",
    "read_description",
]


# -- the master -------------------------------------------------------------------------
def connections(controller: Slave, plant: Slave) -> dict[str, list[tuple[str, str]]]:
    """Connections by name: ``{"to_plant": [(controller output, plant input)], ...}``.

    Raises
    ------
    CosimError
        If an input of either participant has no output of the same name on the other.
    """
    out: dict[str, list[tuple[str, str]]] = {}
    for key, src, dst in (("to_plant", controller, plant), ("to_controller", plant, controller)):
        missing = [n for n in dst.inputs if n not in src.outputs]
        if missing:
            raise CosimError(
                f"{dst.label}: input(s) {', '.join(missing)} have no output of the same name "
                f"on the {src.name} (its outputs: {', '.join(src.outputs) or 'none'})"
            )
        out[key] = [(n, n) for n in dst.inputs]
    return out


def open_slave(spec: Slave | str | Path, name: str) -> Slave:
    """A participant: ``spec`` itself, or the :data:`FMU_CLASSES` entry of an FMU path.

    Raises
    ------
    FMULoadError
        If the FMU is missing or unreadable, or its ``fmiVersion`` has no class here.
    """
    if isinstance(spec, Slave):
        return spec
    path = Path(spec)
    md = read_description(path, name)
    cls = FMU_CLASSES.get(md.fmiVersion)
    if cls is FMI3Slave and has_input_clock(md):
        cls = FMI3ClockedSlave
    if cls is None:
        raise FMULoadError(
            f"{name} FMU {path} has fmiVersion {md.fmiVersion}; supported: "
            + ", ".join(f"FMI {v} Co-Simulation" for v in FMU_CLASSES)
        )
    return cls(path, name, md)


def cosimulate(
    controller: Slave | str | Path,
    plant: Slave | str | Path,
    timing: Timing,
    *,
    controller_values: Mapping[str, float | int | bool] | None = None,
    plant_values: Mapping[str, float | int | bool] | None = None,
    stop: StopRule | None = None,
    sink: Sink | None = None,
    chunk_rows: int = CHUNK_ROWS,
) -> CosimResult:
    """Co-simulate a controller against a plant on the grid of ``timing``.

    Parameters
    ----------
    controller, plant : Slave or path
        Participants, or ``.fmu`` paths (loaded here and closed at the end).
    timing : Timing
        Grid, sample period and latency. The controller's own sample period is one of
        its ``controller_values``, like any other parameter: the caller sets both.
    controller_values, plant_values : mapping, optional
        Parameters and start values set before initialization, by variable name
        (e.g. the controller's ``mode``, ``delay_samples``, the plant's initial state
        ``x``..``omega``).
    stop : StopRule, optional
        End the run at the first point whose recorded values meet one of its conditions
        (module docstring, "Stop rules and streaming").
    sink : callable, optional
        Receives the recorded rows block by block (structured arrays, in order); the
        result then holds no rows (``info["rows"]`` counts them).
    chunk_rows : int
        Rows per block.

    Returns
    -------
    CosimResult
        Every recorded variable at t_0 .. t_N (module docstring: coupling order), or up
        to the point a stop rule ended the run (``stopped``).

    Raises
    ------
    FMULoadError, TimingError, ValueError
        Before the run starts.
    FMUCallError
        If an FMU call returns an error status; ``exc.result`` holds the points
        recorded before it (``complete`` False).
    RunInterrupted
        On Ctrl-C during the loop; ``exc.result`` holds the points recorded so far.
    """
    wall_start = time.perf_counter()
    cvalues = dict(controller_values or {})
    if chunk_rows < 1:
        raise ValueError(f"chunk_rows must be >= 1, got {chunk_rows}")
    rule = stop if stop else None
    collected: list[np.ndarray] = []
    emit: Sink = collected.append if sink is None else sink
    with ExitStack() as stack:
        slaves = []
        for spec, name in ((controller, "controller"), (plant, "plant")):
            slave = open_slave(spec, name)
            if slave is not spec:
                stack.callback(slave.close)
            slaves.append(slave)
        ctl, plt = slaves
        links = connections(ctl, plt)
        if rule is not None:
            for s in slaves:
                check_variables(rule, s.name, s.label, s.names("real"))
        ctl.setup(timing.start_time, cvalues)
        plt.setup(timing.start_time, dict(plant_values or {}))
        block = min(timing.n_steps + 1, chunk_rows)
        rows = block + timing.latency_steps  # one block and the latency FIFO before it
        plt.bind(rows, [src for src, _ in links["to_controller"]], timing)
        ctl.bind(rows, [src for src, _ in links["to_plant"]], timing)
        ctl.connect(plt.reals)
        plt.connect(ctl.reals)
        loop_start = time.perf_counter()
        loop = _Loop(ctl, plt, timing, block, rule, emit)
        done, error, stopped = loop.run()
        loop_time = time.perf_counter() - loop_start
        info = {
            **timing.as_dict(),
            "steps": max(done - 1, 0),
            "stop_time": timing.time(max(done - 1, 0)),
            "rows": done,
            "controller": ctl.label,
            "plant": plt.label,
            "connections": {k: [f"{a} -> {b}" for a, b in v] for k, v in links.items()},
            "warnings": {s.name: getattr(s, "warnings", 0) for s in slaves},
            "loop_time_s": loop_time,
        }
        if stopped is not None:
            info["stopped"] = stopped
        empty = loop.block_data(0, 0)
    info["wall_time_s"] = time.perf_counter() - wall_start
    result = CosimResult(
        concatenate(collected) if sink is None and collected else empty,
        complete=error is None and stopped is None,
        error=None if error is None or isinstance(error, KeyboardInterrupt) else str(error),
        info=info,
        stopped=stopped,
    )
    if isinstance(error, KeyboardInterrupt):
        result.error = "interrupted"
        raise RunInterrupted(result) from error
    if error is not None:
        error.result = result
        raise error
    return result


class _Loop:
    """The coupling loop over buffers that hold one block of rows after the latency FIFO.

    Buffer row ``p`` is communication point ``n = p + row0``; the rows of a block are
    ``latency .. latency + block - 1``. When the block is full it is handed to ``emit``
    and the last ``latency`` rows move to the front (the FIFO the plant's inputs come
    from), so ``row0`` grows by ``block``.
    """

    def __init__(
        self,
        ctl: Slave,
        plt: Slave,
        timing: Timing,
        block: int,
        rule: StopRule | None,
        emit: Sink,
    ) -> None:
        self.ctl, self.plt, self.timing = ctl, plt, timing
        self.block, self.rule, self.emit = block, rule, emit
        self.lat = timing.latency_steps
        self.row0 = -self.lat  # buffer row 0 is point -L: row L is point 0
        self.done = 0  # points recorded
        self.checked = 0  # points the stop rule has seen
        self.flushed = 0  # points handed to emit
        self.index = {  # the reals' columns, for the stop rule
            s.name: (s, {n: i for i, n in enumerate(s.real_order)}) for s in (ctl, plt)
        }

    def row(self, n: int) -> int:
        return n - self.row0

    def block_data(self, start: int, stop: int) -> np.ndarray:
        """Points ``start`` .. ``stop - 1`` (all in the buffers) as a structured array."""
        a, b = self.row(start), self.row(stop)
        grid = self.timing.grid(stop, start)
        columns = {TIME: grid} | self.ctl.columns(b, a) | self.plt.columns(b, a)
        return structured(columns)

    def _flush(self, upto: int) -> None:
        if upto > self.flushed:
            start = self.flushed
            with deferred_interrupt():  # a Ctrl-C now is raised after the block is handed over
                self.flushed = upto
                self.emit(self.block_data(start, upto))

    def _roll(self) -> None:
        """The block is full (and flushed): keep the FIFO rows, start the next block."""
        lat, full = self.lat, self.block + self.lat
        for s in (self.ctl, self.plt):
            for buf in (s.reals, s.ints, s.bools):
                if lat and buf.shape[1]:
                    buf[:lat] = buf[full - lat : full]
        self.row0 += self.block
        for s in (self.ctl, self.plt):
            s.row0 = self.row0

    def _check(self) -> str | None:
        """The stop rule over the points recorded since the last check; on a hit the run
        ends at that point (``done`` cut back to it) and its reason is returned."""
        if self.rule is None or self.done <= self.checked:
            return None
        a, b = self.row(self.checked), self.row(self.done)

        def column(participant: str, name: str) -> np.ndarray:
            s, cols = self.index[participant]
            return s.reals[a:b, cols[name]]

        hit = self.rule.first(column, b - a)
        self.checked = self.done
        if hit is None:
            return None
        self.done = self.checked = self.row0 + a + hit[0] + 1
        return hit[1]

    def run(self) -> tuple[int, BaseException | None, str | None]:
        """The coupling loop (module docstring); (points recorded, the error or interrupt
        that ended it or None, the stop reason or None)."""
        ctl, plt, timing = self.ctl, self.plt, self.timing
        for s in (ctl, plt):
            s.row0 = self.row0
        n_steps, lat = timing.n_steps, self.lat
        jacobi = timing.coupling == "jacobi"
        p_get, p_set, p_rec, p_step = plt.get_outputs, plt.set_inputs, plt.record, plt.do_step
        c_set, c_rec, c_step = ctl.set_inputs, ctl.record, ctl.do_step
        every = STOP_CHECK_ROWS if self.rule is not None else self.block
        error: BaseException | None = None
        stopped: str | None = None
        try:
            n = 0
            while n <= n_steps and stopped is None:
                if self.row(n) == self.block + lat:  # the block is full
                    self._flush(n)
                    self._roll()
                end = min(n_steps + 1, self.row0 + lat + self.block, n + every)
                steps = [timing.step(k) for k in range(n, min(end, n_steps))]
                row0 = self.row0
                for k in range(n, end):
                    p = k - row0
                    p_get(p)  # (1) plant outputs y(t_n)
                    if jacobi and k:
                        c_rec(p)  # (2) + (5) outputs c(t_n) on the inputs of t_{n-1}
                        c_set(p)  # (3) controller inputs := y(t_n)
                    else:
                        c_set(p)  # (2) controller inputs := y(t_n)
                        c_rec(p)  # (3) + (5) controller outputs u(t_n), all its variables
                    p_set(p - lat if k >= lat else -1)  # (4) plant inputs := u(t_{n-L})
                    p_rec(p)  # (5) all plant variables
                    self.done = k + 1
                    if k < n_steps:  # (6)
                        t, h = steps[k - n]
                        c_step(t, h)
                        p_step(t, h)
                n = end
                stopped = self._check()
        except (FMUCallError, KeyboardInterrupt) as exc:
            stopped = self._check()  # a stop point before the error ends the run there
            if stopped is None:
                error = exc
        self._flush(self.done)
        return self.done, error, stopped
