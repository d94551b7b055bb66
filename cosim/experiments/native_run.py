"""One scenario run on the native batch engine (:mod:`cosim.engine.native`).

The twin of :func:`cosim.experiments.run.run_scenario` for sweeps: the same controller
parameters, plant start values and timing (``controller_values``, ``plant_values``,
``timing`` of :mod:`cosim.experiments.run`), the same summary (``run_summary``, i.e.
``cosim.experiments.metrics.summarize`` with the scenario's h), computed from the plant
columns the C master records: the states, the applied inputs and the controller's CLF V. The
FMUs are loaded once per process (:func:`cosim.engine.native.shared_master`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from cosim.engine.master import COUPLINGS, FMUCallError
from cosim.engine.native import shared_master
from cosim.experiments.run import (
    RunResult,
    controller_values,
    plant_values,
    run_label,
    run_summary,
    timing,
)
from cosim.experiments.scenarios import Scenario
from cosim.experiments.stopping import parse_stop_on, stop_rule
from cosim.fmus import default_fmus
from fmu_controller.vocabulary import CONTROL_NAMES, STATE_NAMES

#: What the metrics read: the plant's states, the inputs applied to it, the controller's CLF.
RECORDED = {"plant": (*STATE_NAMES, *CONTROL_NAMES), "controller": ("V",)}


def run_scenario_native(
    scenario: Scenario,
    *,
    controller_fmu: str | os.PathLike | None = None,
    plant_fmu: str | os.PathLike | None = None,
    coupling: str = COUPLINGS[0],
    stop_on: Sequence[str] | str = (),
) -> RunResult:
    """Co-simulate a scenario with the native master; as ``run_scenario`` for sweeps
    (``coupling``: the coupling order, :class:`~cosim.engine.master.Timing`; ``stop_on``:
    the stop rules, evaluated in C, the same point and rows as the fmpy master).

    Returns
    -------
    RunResult
        With the plant's states and inputs only; also when an FMU fails mid-run
        (``complete`` False, the error and the metrics of what was simulated).

    Raises
    ------
    FMULoadError, TimingError, ValueError, CosimError
        Before the run, as ``run_scenario``.
    """
    fmus = {} if controller_fmu and plant_fmu else default_fmus()
    ctl = controller_fmu or fmus["controller"]
    plt = plant_fmu or fmus["plant"]
    stop_on = parse_stop_on(stop_on)
    master = shared_master(ctl, plt, RECORDED)
    try:
        cosim = master.run(
            timing(scenario, coupling=coupling),
            controller_values=controller_values(scenario),
            plant_values=plant_values(scenario),
            stop=stop_rule(scenario, stop_on),
        )
    except FMUCallError as exc:
        if exc.result is None:  # refused before the run started
            raise
        cosim = exc.result
    summary = run_summary(
        scenario, cosim, fmus={"controller": str(ctl), "plant": str(plt)}, stop_on=stop_on
    )
    return RunResult(scenario, cosim, summary, run_label(scenario))
