"""The plant's bound on internal solver steps per communication step (issue 22, item 2):
a plant parameter with its default, range-checked, and past it a clear FMI error."""

from __future__ import annotations

import pytest

from cosim.engine.master import FMUCallError, Timing, cosimulate
from cosim.experiments.run import controller_values, plant_values
from cosim.experiments.scenarios import load_scenario
from plants.c_model import DEFAULT_MAX_STEPS, MAX_STEPS_NAME


def _plant_run(fmus, **plant):
    sc = load_scenario("example1").replace(controller="nominal", Ts=0.5, stop_time=10.0)
    return cosimulate(
        fmus["SafetyController"],
        fmus["ForceUnicycle"],
        Timing.sampled(sc.stop_time, sc.Ts),
        controller_values=controller_values(sc),
        plant_values=plant_values(sc) | plant,
    )


def test_the_plant_bounds_its_internal_steps_per_communication_step(fmus):
    with pytest.raises(FMUCallError) as info:
        _plant_run(fmus, **{MAX_STEPS_NAME: 3})
    exc = info.value
    assert exc.function == "fmi2DoStep" and exc.status == "Error" and exc.time == 0.0
    (message,) = [m for m in exc.messages if "internal steps" in m]
    assert message.startswith("[Error] fmi2DoStep: more than 3 internal steps (integratorMaxSteps)")
    assert "in the communication step from t = 0 to 0.5" in message


def test_the_default_step_limit_ends_a_blown_up_run(fmus):
    """Nominal control at 2 Hz is unstable: past DEFAULT_MAX_STEPS internal steps in one
    communication step the plant returns fmi2Error naming the limit and the time."""
    with pytest.raises(FMUCallError) as info:
        _plant_run(fmus)
    exc = info.value
    assert any(f"more than {DEFAULT_MAX_STEPS} internal steps" in m for m in exc.messages)
    assert exc.result.info["rows"] == len(exc.result) >= 2


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (0, "parameter integratorMaxSteps = 0 is out of range: allowed range is [1, 1e+09]."),
        (2e9, "out of range"),
        (2.5, "parameter integratorMaxSteps = 2.5 must be a whole number of steps."),
    ],
)
def test_the_step_limit_is_range_checked(fmus, value, message):
    with pytest.raises(FMUCallError) as info:
        _plant_run(fmus, **{MAX_STEPS_NAME: value})
    assert info.value.function == "fmi2ExitInitializationMode"
    assert any(message in m for m in info.value.messages)


def test_the_step_limit_is_a_plant_parameter_with_its_default(plant_fmus):
    from fmpy import read_model_description

    for fmu in plant_fmus.values():
        md = read_model_description(str(fmu))
        (v,) = [v for v in md.modelVariables if v.name == MAX_STEPS_NAME]
        assert v.causality == "parameter" and v.variability == "fixed"
        assert float(v.start) == DEFAULT_MAX_STEPS and float(v.min) == 1
