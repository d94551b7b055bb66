"""The communication grid of a run: step h, sample period Ts = K h, latency, coupling order
and clock (the definitions are in the docstring of :mod:`cosim.engine.master`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from cosim.engine.errors import TimingError

#: Relative tolerance of the check that Ts is an integer multiple of h.
MULTIPLE_RTOL = 1e-9
#: The coupling orders of the master (module docstring), the default first.
COUPLINGS = ("gauss-seidel", "jacobi")
#: The clocks of the grid (module docstring), the default first.
CLOCKS = ("float", "ns")
_NS = 1e9


class Timing:
    """The communication grid, the sample period and the latency of one run.

    Parameters
    ----------
    stop_time : float
        Last time of the grid (rounded down to a multiple of ``step_size``).
    step_size : float
        Communication step h (s), > 0.
    sample_period : float, optional
        Controller sample period Ts (s), an integer multiple of h; default h.
    latency_steps : int
        Transport latency L >= 0 of the controller-to-plant connection, in steps h.
    start_time : float
    coupling : {"gauss-seidel", "jacobi"}
        The coupling order (module docstring); Gauss-Seidel by default.
    clock : {"float", "ns"}
        How the times of the grid are computed (module docstring): ``"float"``
        t_n = t_start + n h, every step h; ``"ns"`` libcosim's integer nanoseconds.

    Raises
    ------
    TimingError
        If Ts is not an integer multiple of h, L is negative or not an integer, a
        time is not finite / not increasing, the coupling is not one of
        :data:`COUPLINGS`, the clock not one of :data:`CLOCKS`, or (clock ``"ns"``)
        h or the start time is not a whole number of nanoseconds.
    """

    def __init__(
        self,
        stop_time: float,
        step_size: float,
        sample_period: float | None = None,
        latency_steps: int = 0,
        start_time: float = 0.0,
        coupling: str = COUPLINGS[0],
        clock: str = CLOCKS[0],
    ) -> None:
        if coupling not in COUPLINGS:
            raise TimingError(f"coupling must be one of {', '.join(COUPLINGS)}, got {coupling!r}")
        if clock not in CLOCKS:
            raise TimingError(f"clock must be one of {', '.join(CLOCKS)}, got {clock!r}")
        h = float(step_size)
        Ts = h if sample_period is None else float(sample_period)
        if not (math.isfinite(h) and h > 0):
            raise TimingError(f"communication step h must be finite and > 0, got {step_size!r}")
        if not (math.isfinite(Ts) and Ts > 0):
            raise TimingError(f"sample period Ts must be finite and > 0, got {sample_period!r}")
        ratio = Ts / h
        k = round(ratio)
        if k < 1 or abs(ratio - k) > MULTIPLE_RTOL * ratio:
            raise TimingError(
                f"the sample period Ts = {Ts:g} s is not an integer multiple of the "
                f"communication step h = {h:g} s (Ts / h = {ratio:.12g}); use h = Ts / N "
                "for an integer N >= 1"
            )
        if isinstance(latency_steps, bool) or not isinstance(latency_steps, (int, np.integer)):
            raise TimingError(f"latency_steps must be an integer >= 0, got {latency_steps!r}")
        if latency_steps < 0:
            raise TimingError(f"latency_steps must be >= 0, got {latency_steps}")
        if not (math.isfinite(start_time) and math.isfinite(stop_time)):
            raise TimingError(f"start and stop time must be finite, got {start_time}, {stop_time}")
        n = math.floor((stop_time - start_time) / h + 1e-9)
        if n < 1:
            raise TimingError(
                f"stop time {stop_time:g} s leaves no communication step of h = {h:g} s "
                f"after the start time {start_time:g} s"
            )
        self.step_size = h
        self.sample_period = Ts
        self.steps_per_sample = int(k)
        self.latency_steps = int(latency_steps)
        self.start_time = float(start_time)
        self.n_steps = int(n)
        self.coupling = coupling
        self.clock = clock
        if clock == "ns":
            self._ticks = (_whole_ns("start time", start_time), _whole_ns("step h", h))

    @classmethod
    def sampled(
        cls,
        stop_time: float,
        Ts: float,
        plant_steps_per_sample: int = 1,
        latency_steps: int = 0,
        start_time: float = 0.0,
        coupling: str = COUPLINGS[0],
        clock: str = CLOCKS[0],
    ) -> Timing:
        """The grid with h = Ts / plant_steps_per_sample."""
        if (
            isinstance(plant_steps_per_sample, bool)
            or not isinstance(plant_steps_per_sample, (int, np.integer))
            or plant_steps_per_sample < 1
        ):
            raise TimingError(
                f"plant_steps_per_sample must be an integer >= 1, got {plant_steps_per_sample!r}"
            )
        h = Ts / plant_steps_per_sample
        return cls(stop_time, h, Ts, latency_steps, start_time, coupling, clock)

    @property
    def stop_time(self) -> float:
        """t_N, the last point of the grid."""
        return self.time(self.n_steps)

    def time(self, n: int) -> float:
        """t_n: t_start + n h (clock ``"float"``) or (T_0 + n H) / 1e9 (``"ns"``)."""
        if self.clock == "ns":
            start, step = self._ticks
            return (start + n * step) / _NS
        return self.start_time + n * self.step_size

    def step(self, n: int) -> tuple[float, float]:
        """(t_n, the step passed to doStep at t_n): h, or t_{n+1} - t_n (clock ``"ns"``)."""
        t = self.time(n)
        return t, (self.time(n + 1) - t if self.clock == "ns" else self.step_size)

    def grid(self, rows: int | None = None, first: int = 0) -> np.ndarray:
        """t_first .. t_{rows-1} (default: from t_0, the whole grid)."""
        rows = self.n_steps + 1 if rows is None else rows
        if self.clock == "ns":
            start, step = self._ticks
            return (start + np.arange(first, rows, dtype=np.int64) * step) / _NS
        return self.start_time + np.arange(first, rows) * self.step_size

    def as_dict(self) -> dict[str, Any]:
        return {
            "start_time": self.start_time,
            "stop_time": self.stop_time,
            "step_size": self.step_size,
            "sample_period": self.sample_period,
            "steps_per_sample": self.steps_per_sample,
            "latency_steps": self.latency_steps,
            "steps": self.n_steps,
            "coupling": self.coupling,
            "clock": self.clock,
        }


def _whole_ns(what: str, seconds: float) -> int:
    """``seconds`` as integer nanoseconds; TimingError if it is not a whole number of them."""
    exact = seconds * _NS
    ticks = round(exact)
    if abs(exact - ticks) > max(1e-3, 1e-12 * abs(exact)):
        raise TimingError(
            f"clock ns: the {what} {seconds!r} s is not a whole number of nanoseconds"
        )
    return ticks
