"""The engine's errors: loading, timing, and an error status of an FMU call."""

from __future__ import annotations

from collections.abc import Sequence

from cosim.engine.results import CosimResult

STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


class CosimError(RuntimeError):
    """Base class of the master's errors."""


class FMULoadError(CosimError):
    """An FMU file is missing, unreadable, not FMI 2.0 / 3.0 CS, or cannot be instantiated."""


class TimingError(CosimError, ValueError):
    """Inconsistent timing: Ts not a multiple of h, negative latency, bad stop time."""


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run's loop: a ``KeyboardInterrupt`` that keeps what was recorded.

    Attributes
    ----------
    result : CosimResult
        The points recorded before the interruption (``complete`` False, ``error``
        ``"interrupted"``); with a sink they were handed to it first.
    """

    def __init__(self, result: CosimResult) -> None:
        super().__init__(f"interrupted at t = {result.info.get('stop_time', 0.0):.9g} s")
        self.result = result


class FMUCallError(CosimError):
    """An FMU returned an error status (Discard, Error, Fatal) during a run.

    Attributes
    ----------
    fmu : str
        Label of the participant (``controller FMU /path/SafetyController.fmu``).
    function : str
        The FMI function (``fmi2DoStep``, ...).
    time : float
        Simulation time of the call.
    status : str
        The FMI status name.
    messages : list of str
        The FMU's log messages (newest last).
    result : CosimResult or None
        What was recorded before the error (set by :func:`cosimulate`).
    """

    def __init__(
        self, fmu: str, function: str, time: float, status: str, messages: Sequence[str]
    ) -> None:
        self.fmu, self.function, self.time, self.status = fmu, function, time, status
        self.messages = list(messages)
        self.result: CosimResult | None = None
        text = f"{fmu}: {function} returned {status} at t = {time:.9g} s"
        if self.messages:
            text += "; FMU log: " + " | ".join(self.messages[-5:])
        super().__init__(text)
