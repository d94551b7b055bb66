"""The clocked FMI 3.0 controller (``build/fmus/fmi3/SafetyControllerClocked.fmu``): an input
clock ``sample`` of period Ts, Co-Simulation with event mode, inputs and outputs on the clock
(fmi_runtime/c/fmi3Functions.c, ``HAS_CLOCK``); run by our master in event mode
(``cosim.engine.participants.FMI3ClockedSlave``) and through fmpy's FMU3Slave, its closed
loop equals the plain FMI 3 controller's, which stays."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave, fmi3Float64, fmi3IntervalQualifier, fmi3ValueReference
from fmpy.validation import validate_fmu

from cosim.engine.master import (
    COUPLINGS,
    FMI3ClockedSlave,
    FMUCallError,
    FMULoadError,
    TimingError,
    cosimulate,
    open_slave,
)
from cosim.experiments.run import controller_values, plant_values, timing
from cosim.experiments.scenarios import load_scenario

CLOCKED = "fmi3/SafetyControllerClocked"
PLAIN = "fmi3/SafetyController"
START = {"x": 1.5, "y": 0.4, "theta": 0.3, "v": 0.2, "omega": -0.1}


@pytest.fixture(scope="module")
def clocked(fmus):
    return fmus[CLOCKED]


def test_valid_with_an_input_clock_and_clocked_variables(clocked, fmus):
    assert validate_fmu(str(clocked)) == []
    md = read_model_description(str(clocked))
    assert md.fmiVersion == "3.0" and md.coSimulation.hasEventMode
    assert md.coSimulation.modelIdentifier == "SafetyControllerClocked"
    (clock,) = [v for v in md.modelVariables if v.type == "Clock"]
    assert (clock.name, clock.causality, clock.intervalVariability) == ("sample", "input", "fixed")
    plain = {v.name: v for v in read_model_description(str(fmus[PLAIN])).modelVariables}
    assert md.modelVariables[-1] is clock  # after the plain controller's variables
    for v in md.modelVariables[:-1]:
        if v.causality in ("input", "output"):
            assert v.clocks == [clock], v.name  # inputs and outputs on the clock
            assert v.variability == "discrete"
        mine, theirs = (v.type, v.valueReference, v.causality), plain[v.name]
        assert mine == (theirs.type, theirs.valueReference, theirs.causality), v.name
    assert not any(v.type == "Clock" for v in plain.values())  # the plain one stays plain


def _run(controller, plant, scenario, coupling, **changes):
    values = controller_values(scenario) | changes
    return cosimulate(
        controller,
        plant,
        timing(scenario, None, coupling),
        controller_values=values,
        plant_values=plant_values(scenario),
    )


CONTROLLER_INPUTS = [f"controller.{n}" for n in START]


@pytest.mark.parametrize(
    ("name", "coupling", "per_sample", "changes"),
    [
        *((name, c, 1, {}) for name in ("example1", "example2", "corridor") for c in COUPLINGS),
        ("example2", "gauss-seidel", 10, {}),
        ("corridor", "gauss-seidel", 4, {"delay_samples": 2, "predict_delay": True}),
    ],
)
def test_closed_loop_in_event_mode_equals_the_plain_controller(
    fmus, name, coupling, per_sample, changes
):
    """QP at Ts = 10 ms against the FMI 2 plant, the clock ticking every ``per_sample``
    communication steps: every column of the plain FMI 3 controller's run, bit for bit,
    except (per_sample > 1) the controller's inputs between ticks, which a clocked input
    holds (it is set at the ticks only) where the plain one is set at every point."""
    scenario = load_scenario(name).replace(controller="qp", Ts=0.01)
    scenario = scenario.replace(plant_steps_per_sample=per_sample)
    plant = fmus["ForceUnicycle"]
    plain = _run(fmus[PLAIN], plant, scenario, coupling, **changes)
    clocked = _run(fmus[CLOCKED], plant, scenario, coupling, **changes)
    assert clocked.complete and len(clocked) == len(plain)
    assert clocked.data.dtype.names == plain.data.dtype.names
    ticks = slice(0, None, per_sample)
    for column in plain.data.dtype.names:
        a, b = plain.data[column], clocked.data[column]
        if column in CONTROLLER_INPUTS:
            a, b = a[ticks], b[ticks]
        np.testing.assert_array_equal(b, a, err_msg=column)
    assert np.any(clocked.data["controller.u1"] != 0)


def test_our_master_picks_the_event_mode_participant(clocked, fmus):
    slave = open_slave(clocked, "controller")
    try:
        assert isinstance(slave, FMI3ClockedSlave) and slave.clock.name == "sample"
    finally:
        slave.close()
    assert not isinstance(open_slave(fmus[PLAIN], "controller"), FMI3ClockedSlave)


def test_a_clock_interval_off_the_grid_is_refused(clocked, fmus):
    scenario = load_scenario("example1").replace(controller="qp", Ts=0.01)
    with pytest.raises(TimingError, match="ticks every 0.015 s, not a whole number"):
        _run(clocked, fmus["ForceUnicycle"], scenario, "gauss-seidel", Ts=0.015)


# -- fmpy ---------------------------------------------------------------------------------


def _fmpy_instance(path, tmp_path, messages, event_mode=True):
    from fmpy import extract

    md = read_model_description(str(path))
    fmu = FMU3Slave(
        guid=md.guid,
        unzipDirectory=extract(str(path), str(tmp_path / "fmu")),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="controller",
    )
    log = lambda env, status, category, text: messages.append(text.decode())  # noqa: E731
    fmu.instantiate(eventModeUsed=event_mode, logMessage=log)
    return fmu, md, {v.name: v.valueReference for v in md.modelVariables}


def test_fmpy_drives_it_through_its_fmi3_api_like_simulate_fmu_the_plain_one(
    clocked, fmus, tmp_path
):
    """fmpy's FMU3Slave in event mode, the clock set every Ts, the inputs constant: the
    outputs of fmpy's simulate_fmu on the plain FMI 3 controller, bit for bit."""
    plain = simulate_fmu(str(fmus[PLAIN]), stop_time=0.05, output_interval=1e-3, start_values=START)
    messages: list[str] = []
    fmu, md, vr = _fmpy_instance(clocked, tmp_path, messages)
    outputs = [n for n in plain.dtype.names if n != "time"]
    try:
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()  # now in Event Mode
        interval, qualifier = (fmi3Float64 * 1)(), (fmi3IntervalQualifier * 1)()
        clock_vr = (fmi3ValueReference * 1)(vr["sample"])
        fmu.fmi3GetIntervalDecimal(fmu.component, clock_vr, 1, interval, qualifier)
        assert interval[0] == 1e-3  # the parameter Ts
        rows = []
        for n in range(51):
            if n:
                fmu.enterEventMode()
            fmu.setClock([vr["sample"]], [True])
            fmu.setFloat64([vr[k] for k in START], list(START.values()))
            assert not fmu.updateDiscreteStates()[0]
            rows.append([_get(fmu, md, vr, name) for name in outputs])
            fmu.enterStepMode()
            if n < 50:
                fmu.doStep(n * 1e-3, 1e-3)
    finally:
        fmu.freeInstance()
        fmu.freeLibrary()
    for k, name in enumerate(outputs):
        np.testing.assert_array_equal([r[k] for r in rows], plain[name], err_msg=name)
    assert not messages


def _get(fmu, md, vr, name):
    kind = next(v.type for v in md.modelVariables if v.name == name)
    getter = {"Float64": fmu.getFloat64, "Int32": fmu.getInt32, "Boolean": fmu.getBoolean}[kind]
    return getter([vr[name]])[0]


def test_fmpy_simulate_fmu_never_ticks_an_input_clock(clocked):
    """fmpy 0.3.32's simulate_fmu has no clock support: without event mode the FMU refuses
    to be instantiated; with ``use_event_mode`` it runs, but the clock never ticks, so the
    controller never samples and its outputs keep their start values."""
    with pytest.raises(Exception, match="Failed to instantiate"):
        simulate_fmu(str(clocked), stop_time=0.01, start_values=START)
    result = simulate_fmu(str(clocked), stop_time=0.01, start_values=START, use_event_mode=True)
    assert np.all(result["u1"] == 0) and np.all(result["h"] == 0)


def _refused(call, messages, fragment):
    with pytest.raises(FMICallException):
        call()
    assert fragment in messages[-1], messages


def test_the_clock_protocol_is_enforced_with_named_messages(clocked, tmp_path):
    messages: list[str] = []
    fmu, _, vr = _fmpy_instance(clocked, tmp_path, messages)
    try:
        _refused(lambda: fmu.setClock([vr["sample"]], [True]), messages, "after fmi3ExitInit")
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        _refused(lambda: fmu.doStep(0.0, 1e-3), messages, "in Event Mode: call fmi3EnterStep")
        _refused(lambda: fmu.setFloat64([vr["x"]], [1.0]), messages, "x is clocked")
        _refused(lambda: fmu.setClock([vr["x"]], [True]), messages, "not a valid value reference")
        _refused(lambda: fmu.getClock([vr["sample"]]), messages, "input clock")
        fmu.setClock([vr["sample"]], [True])
        fmu.setFloat64([vr["x"]], [1.0])  # now allowed
        fmu.enterStepMode()
        _refused(lambda: fmu.setFloat64([vr["x"]], [2.0]), messages, "not in Step Mode")
        _refused(lambda: fmu.setClock([vr["sample"]], [True]), messages, "in Event Mode only")
        _refused(lambda: fmu.updateDiscreteStates(), messages, "only in Event Mode")
        _refused(lambda: fmu.enterStepMode(), messages, "fmi3EnterStepMode: only in Event Mode")
        fmu.doStep(0.0, 1e-3)
        fmu.enterEventMode()
        _refused(lambda: fmu.enterEventMode(), messages, "fmi3EnterEventMode: only in Step")
    finally:
        fmu.freeInstance()
        fmu.freeLibrary()


def test_without_event_mode_our_master_and_fmpy_are_told_why(clocked, fmus, tmp_path):
    messages: list[str] = []
    with pytest.raises(Exception, match="Failed to instantiate"):
        _fmpy_instance(clocked, tmp_path, messages, event_mode=False)
    assert "instantiate it with eventModeUsed = true" in messages[-1]
    from cosim.engine.participants import FMI3Slave

    with pytest.raises(FMULoadError, match="eventModeUsed = true"):
        FMI3Slave(clocked, "controller")
    assert FMUCallError  # the error type of a refused call in the loop


def test_get_interval_qualifiers(clocked, tmp_path):
    """fixed interval: fmi3IntervalChanged at the first call after initialization, then
    fmi3IntervalUnchanged (FMI 3.0 section 2.2.8.3)."""
    messages: list[str] = []
    fmu, _, vr = _fmpy_instance(clocked, tmp_path, messages)
    try:
        fmu.setFloat64([vr["Ts"]], [0.02])
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        found = []
        for _ in range(2):
            interval, qualifier = (fmi3Float64 * 1)(), (fmi3IntervalQualifier * 1)()
            clock_vr = (fmi3ValueReference * 1)(vr["sample"])
            fmu.fmi3GetIntervalDecimal(fmu.component, clock_vr, 1, interval, qualifier)
            found.append((interval[0], qualifier[0]))
        assert found == [(0.02, 2), (0.02, 1)]  # fmi3IntervalChanged = 2, Unchanged = 1
    finally:
        fmu.freeInstance()
        fmu.freeLibrary()
    assert ctypes.sizeof(fmi3IntervalQualifier) == 4


def test_cosim_run_with_the_clocked_controller_writes_the_plain_run(clocked, fmus, tmp_path):
    from cosim.cli import main

    options = ["run", "--scenario", "corridor", "--ts", "0.01", "--stop-time", "2"]
    files = {}
    for label, controller in (("plain", fmus[PLAIN]), ("clocked", clocked)):
        out = tmp_path / label
        fmu = ["--controller-fmu", str(controller), "--no-figures", "--out", str(out)]
        assert main([*options, *fmu]) == 0
        files[label] = (out / "result.csv").read_bytes()
    assert files["clocked"] == files["plain"]  # byte for byte
