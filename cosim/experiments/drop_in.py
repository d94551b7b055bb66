"""The Python ``SampledController`` as a master participant, in place of the controller FMU."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from cosim.engine.master import FMUCallError, Slave, Timing
from fmu_controller.component import (
    BOOLEAN_OUTPUTS,
    INTEGER_OUTPUTS,
    OUTPUT_NAMES,
    SampledController,
)
from fmu_controller.params import PUBLIC_NAMES
from fmu_controller.settings import COMPONENT_DEFAULTS, ControllerSettings
from fmu_controller.vocabulary import STATE_NAMES


class ComponentSlave(Slave):
    """The Python ``SampledController`` as a drop-in replacement of the controller FMU.

    It takes the controller FMU's parameters by their FMU names
    (``ControllerSettings.fmu_values``: ``mode`` as 0/1/2, ``Ts``, ``lambda``, ...) and
    records the same variables under the same names, so ``cosimulate`` gives identical results with
    either (to rounding: the C and Python kernels).
    """

    inputs = STATE_NAMES
    outputs = tuple(n for n in OUTPUT_NAMES if n not in INTEGER_OUTPUTS + BOOLEAN_OUTPUTS)

    def __init__(self, name: str = "controller", solver: str = "closed_form") -> None:
        self.name = name
        self.label = f"{name} (Python SampledController)"
        self.solver = solver
        self.parameters = (*COMPONENT_DEFAULTS, *PUBLIC_NAMES)
        self.recorded = (
            *((n, "real") for n in self.inputs + self.outputs),
            *((n, "int") for n in INTEGER_OUTPUTS),
            *((n, "bool") for n in BOOLEAN_OUTPUTS),
        )
        self.component = None
        self.messages: list[str] = []

    def setup(self, start_time: float, values: Mapping[str, float | int | bool]) -> None:
        unknown = [n for n in values if n not in self.parameters]
        if unknown:
            raise ValueError(
                f"{self.label} has no parameter(s) {', '.join(map(repr, unknown))}; "
                f"parameters are {', '.join(self.parameters)}"
            )
        settings = ControllerSettings.from_fmu_values(values)
        self.component = SampledController(settings, solver=self.solver)
        self.component.initialize(start_time)

    def bind(self, rows: int, first_reals: Sequence[str], timing: Timing) -> None:
        super().bind(rows, first_reals, timing)
        self._int_names = self.names("int")
        self._bool_names = self.names("bool")
        self._inputs_now = [0.0] * len(self.inputs)

    def _guard(self, function: str, t: float, call: Any, *args: Any) -> Any:
        try:
            return call(*args)
        except ValueError as exc:
            self.messages.append(str(exc))
            raise FMUCallError(self.label, function, t, "Error", self.messages) from exc

    def set_inputs(self, row: int) -> None:
        n = len(self.inputs)
        values = self.source[row, :n].tolist() if row >= 0 else [0.0] * n
        t = self.timing.time(self.point(row))
        self._guard("set_inputs", t, self.component.set_inputs, values)
        self._inputs_now = values

    def record(self, row: int) -> None:
        out = self._guard("outputs", self.timing.time(self.point(row)), self.component.outputs)
        values = dict(zip(self.inputs, self._inputs_now, strict=True)) | out
        self.reals[row] = [values[n] for n in self.real_order]
        self.ints[row] = [values[n] for n in self._int_names]
        self.bools[row] = [values[n] for n in self._bool_names]

    get_outputs = record

    def do_step(self, t: float, h: float) -> None:
        self._guard("do_step", t, self.component.do_step, t, h)
