"""``cosim build --scenario``: a controller FMU whose start values are a scenario's.

The copy runs the scenario in a tool that sets no parameter: its closed loop without any
controller value equals ``cosim run`` of the scenario in every column of result.csv.
"""

from __future__ import annotations

import csv

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from cosim.cli import main
from cosim.engine.master import cosimulate
from cosim.experiments.run import plant_values, timing
from cosim.experiments.scenario_fmu import scenario_starts
from cosim.experiments.scenarios import load_scenario
from fmu_controller.fmu import controller_spec_with_starts
from fmu_controller.params import PUBLIC_NAMES
from fmu_controller.settings import COMPONENT_DEFAULTS

SCENARIO = "corridor"


@pytest.fixture(scope="module")
def copy(fmus, tmp_path_factory):
    """The corridor copy, built by the command line into the FMU directory."""
    out = next(iter(fmus.values())).parent
    assert main(["build", "--scenario", SCENARIO, "--out", str(out)]) == 0
    return out / f"SafetyController_{SCENARIO}.fmu"


def _start(variable) -> float | int | bool:
    if variable.type == "Boolean":
        return variable.start in ("true", True)
    return int(variable.start) if variable.type == "Integer" else float(variable.start)


def test_copy_is_valid_and_a_model_of_its_own(copy, fmus):
    assert validate_fmu(str(copy)) == []
    md, original = (
        read_model_description(str(copy)),
        read_model_description(str(fmus["SafetyController"])),
    )
    assert md.coSimulation.modelIdentifier == md.modelName == f"SafetyController_{SCENARIO}"
    assert md.guid != original.guid
    scenario = load_scenario(SCENARIO)
    assert float(md.defaultExperiment.stopTime) == scenario.stop_time
    assert float(md.defaultExperiment.stepSize) == scenario.Ts


def test_start_values_are_the_scenarios(copy, fmus):
    starts = scenario_starts(load_scenario(SCENARIO))
    assert starts["n_obstacles"] == 3
    variables = {v.name: v for v in read_model_description(str(copy)).modelVariables}
    original = {
        v.name: v for v in read_model_description(str(fmus["SafetyController"])).modelVariables
    }
    parameters = [*COMPONENT_DEFAULTS, *PUBLIC_NAMES]
    assert {n for n, v in variables.items() if v.causality == "parameter"} == set(parameters)
    for name in parameters:
        expected = starts[name] if name in starts else _start(original[name])
        assert _start(variables[name]) == expected, name
    assert _start(variables["h3_c0"]) != _start(original["h3_c0"])


def _csv(path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    values = [[float({"True": 1, "False": 0}.get(x, x)) for x in r] for r in rows[1:]]
    return rows[0], np.array(values)


def test_copy_without_parameters_equals_cosim_run(copy, fmus, tmp_path):
    """The closed loop of the copy, no controller value set (Ts: the master sets the
    timing's, equal to the start), equals ``cosim run`` in every result.csv column."""
    scenario = load_scenario(SCENARIO)
    assert main(["run", "--scenario", SCENARIO, "--no-figures", "--out", str(tmp_path)]) == 0
    result = cosimulate(
        copy,
        fmus["ForceUnicycle"],
        timing(scenario),
        controller_values={},
        plant_values=plant_values(scenario),
    )
    result.write_csv(tmp_path / "copy.csv")
    names, reference = _csv(tmp_path / "result.csv")
    copy_names, values = _csv(tmp_path / "copy.csv")
    assert copy_names == names
    assert values.shape == reference.shape and len(values) == 1601
    assert np.max(np.abs(values - reference)) <= 1e-12


def test_unknown_or_bad_start_is_refused():
    with pytest.raises(ValueError, match="nonsense"):
        controller_spec_with_starts({"nonsense": 1.0}, "x")
    with pytest.raises(ValueError, match="delay_samples"):
        controller_spec_with_starts({"delay_samples": -1}, "x")
    spec = controller_spec_with_starts({"lambda": 2.5, "mode": 0}, "a-b")
    assert spec.model_identifier == "SafetyController_a_b"
    starts = {v.name: v.start for v in spec.variables}
    assert (starts["lambda"], starts["mode"]) == (2.5, 0)
    assert "R(VR_lambda) = 2.5;" in spec.generated_sources["params.c"]
