"""A controller FMU for one scenario: its parameters start at the scenario's values.

Other tools (a Simulink FMU block, OMSimulator, Dymola) then run the scenario without a
parameter set: :func:`scenario_starts` is what :func:`cosim.experiments.run.run_scenario`
sets (``controller_values``) plus ``Ts``, which our master sets from the timing.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from cosim.experiments.run import controller_values
from cosim.experiments.scenarios import Scenario
from cosim.fmus import build_controller_copy


def scenario_starts(scenario: Scenario) -> dict[str, float | int | bool]:
    """The controller's start values for ``scenario``, by variable name."""
    return controller_values(scenario) | {"Ts": scenario.Ts}


def build_scenario_controller(
    scenario: Scenario,
    out_dir: str | os.PathLike | None = None,
    platforms: Sequence[str] = (),
) -> Path:
    """Build ``<out_dir>/SafetyController_<scenario name>.fmu`` (default ``build/fmus``),
    its default experiment the scenario's stop time and Ts; ``platforms``: the cross-compiled
    binaries it holds besides linux64 (``cosim.fmus.build_all``)."""
    return build_controller_copy(
        scenario_starts(scenario),
        scenario.name,
        out_dir,
        stop_time=scenario.stop_time,
        platforms=platforms,
    )
