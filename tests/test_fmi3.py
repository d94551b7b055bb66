"""The FMI 3.0 controller (``build/fmus/fmi3/SafetyController.fmu``): the same C files
through the runtime's FMI 3 API layer (fmi_runtime/c/fmi3Functions.c), in fmpy and in our
master (``cosim.engine.master.FMI3Slave``); random call sequences in ``fmi3_worker.py``."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave
from fmpy.util import read_csv
from fmpy.validation import validate_fmu
from hypothesis import given, settings
from hypothesis import strategies as st
from test_plant_robustness import ERROR, OK, RANDOM, Worker, check_reply, floats, steps

from cosim.cli import main
from cosim.engine.master import (
    COUPLINGS,
    FMI2Slave,
    FMI3Slave,
    FMUCallError,
    Timing,
    cosimulate,
    open_slave,
)
from cosim.experiments.run import controller_values, plant_values, timing
from cosim.experiments.scenarios import load_scenario
from fmu_controller.fmu import controller_spec

START = {"x": 1.5, "y": 0.4, "theta": 0.3, "v": 0.2, "omega": -0.1}


@pytest.fixture(scope="module")
def fmu3(fmus):
    return fmus["fmi3/SafetyController"]


def test_valid_and_typed_like_the_fmi2_variables(fmu3):
    assert validate_fmu(str(fmu3)) == []
    md = read_model_description(str(fmu3))
    assert md.fmiVersion == "3.0" and md.coSimulation is not None and md.modelExchange is None
    spec = controller_spec()
    kinds = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
    variables = {v.name: v for v in md.modelVariables}
    assert variables["time"].causality == "independent" and variables["time"].valueReference == 0
    assert [v.name for v in md.modelVariables[1:]] == [v.name for v in spec.variables]
    for v in spec.variables:
        assert variables[v.name].type == kinds[v.type]
    assert len({v.valueReference for v in md.modelVariables}) == len(md.modelVariables)
    assert {u.variable.name for u in md.outputs} == {
        v.name for v in spec.variables if v.causality == "output"
    }


def test_fmpy_simulate_fmu_equals_the_fmi2_controller(fmu3, fmus):
    """fmpy's own CS loop on both FMUs, same inputs: every output equal."""
    runs = [
        simulate_fmu(str(path), stop_time=0.05, output_interval=1e-3, start_values=START)
        for path in (fmus["SafetyController"], fmu3)
    ]
    names = [n for n in runs[0].dtype.names if n != "time"]
    assert names and set(names) <= set(runs[1].dtype.names)
    for name in names:
        np.testing.assert_array_equal(runs[1][name], runs[0][name], err_msg=name)
    assert np.any(runs[1]["u1"] != 0)


def _instance(path, tmp_path, messages):
    from fmpy import extract

    md = read_model_description(str(path))
    fmu = FMU3Slave(
        guid=md.guid,
        unzipDirectory=extract(str(path), str(tmp_path / "fmu")),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="controller",
    )
    fmu.instantiate(logMessage=lambda env, status, category, text: messages.append(text.decode()))
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def test_bad_parameter_gives_fmi3_error_and_names_it(fmu3, tmp_path):
    messages: list[str] = []
    fmu, vr = _instance(fmu3, tmp_path, messages)
    try:
        fmu.enterInitializationMode(startTime=0.0)
        fmu.setFloat64([vr["mu"]], [-1.0])
        with pytest.raises(FMICallException) as exc:
            fmu.exitInitializationMode()
        assert exc.value.status == 3  # fmi3Error
        assert any("mu" in m and "must be" in m for m in messages), messages
        with pytest.raises(FMICallException):
            fmu.setFloat64([vr["time"]], [1.0])
        assert "time cannot be set" in messages[-1]
        with pytest.raises(FMICallException):
            fmu.getInt32([vr["x"]])
        assert "not a valid value reference of a Int32" in messages[-1]
    finally:
        fmu.freeInstance()
        fmu.freeLibrary()


# -- in our master ------------------------------------------------------------------------
#: Closed-loop equality of the FMI 3 and the FMI 2 controller, every recorded column
#: (measured: 0, bit for bit).
EQUAL_TOL = 1e-12


def _closed_loop(controller, plant, scenario, coupling):
    return cosimulate(
        controller,
        plant,
        timing(scenario, None, coupling),
        controller_values=controller_values(scenario),
        plant_values=plant_values(scenario),
    )


@pytest.mark.parametrize("coupling", COUPLINGS)
@pytest.mark.parametrize("name", ["example1", "example2", "corridor"])
def test_closed_loop_in_our_master_equals_the_fmi2_controller(fmu3, fmus, name, coupling):
    """QP at Ts = 10 ms against the FMI 2 plant: every column of both runs equal."""
    scenario = load_scenario(name).replace(controller="qp", Ts=0.01)
    plant = fmus["ForceUnicycle"]
    fmi2 = _closed_loop(fmus["SafetyController"], plant, scenario, coupling)
    fmi3 = _closed_loop(fmu3, plant, scenario, coupling)
    assert fmi3.complete and len(fmi3) == len(fmi2) == round(scenario.stop_time / 0.01) + 1
    assert fmi3.data.dtype.names == fmi2.data.dtype.names
    for column in fmi2.data.dtype.names:
        a, b = fmi2.data[column], fmi3.data[column]
        assert a.dtype == b.dtype, column
        np.testing.assert_allclose(b.astype(float), a.astype(float), rtol=0, atol=EQUAL_TOL)
    assert fmi3.info["coupling"] == coupling and fmi3.info["controller"].endswith(
        "fmi3/SafetyController.fmu"
    )
    assert np.any(fmi3.data["controller.u1"] != 0)
    if (name, coupling) == ("example2", "jacobi"):  # leaves the safe set (docs/integration.md)
        assert not np.all(fmi3.data["controller.safe"])  # the 1-byte fmi3Boolean, both values


def test_open_slave_picks_the_class_of_the_fmi_version(fmu3, fmus):
    for path, cls, types in (
        (fmus["SafetyController"], FMI2Slave, ("Real", "Integer", "Boolean")),
        (fmu3, FMI3Slave, ("Float64", "Int32", "Boolean")),
    ):
        slave = open_slave(path, "controller")
        try:
            assert type(slave) is cls
            assert {v.type for v in slave.model_description.modelVariables} >= set(types)
            assert slave.inputs == ("x", "y", "theta", "v", "omega")
            assert "time" not in dict(slave.recorded) and "Ts" in slave.parameters
        finally:
            slave.close()


class _NaNPlant(FMI2Slave):
    """The FMI 2 plant whose measured x turns NaN at row 5 (t = 0.05 s)."""

    def get_outputs(self, row: int) -> None:
        super().get_outputs(row)
        if row == 5:
            self.reals[row, 0] = math.nan


def test_fmi3_error_mid_run_names_the_function_and_the_fmu_log(fmu3, fmus):
    scenario = load_scenario("example2").replace(controller="qp", Ts=0.01, stop_time=0.2)
    with pytest.raises(FMUCallError) as info:
        _closed_loop(fmu3, _NaNPlant(fmus["ForceUnicycle"], "plant"), scenario, COUPLINGS[0])
    exc = info.value
    assert exc.fmu == f"controller FMU {fmu3}" and exc.status == "Error"
    assert exc.function == "fmi3SetFloat64" and exc.time == pytest.approx(0.05)
    assert any("non-finite" in m and "for x" in m for m in exc.messages), exc.messages
    assert "fmi3SetFloat64 returned Error at t = 0.05 s" in str(exc) and "non-finite" in str(exc)
    assert not exc.result.complete and len(exc.result) == 5


def test_communication_step_longer_than_ts_gives_fmu_call_error(fmu3, fmus):
    """h = 20 ms on a controller with Ts = 10 ms: fmi3DoStep refuses the first step."""
    ctl = open_slave(fmu3, "controller")
    try:
        ctl.parameters = tuple(p for p in ctl.parameters if p != "Ts")  # the master sets Ts = h
        with pytest.raises(FMUCallError) as info:
            cosimulate(
                ctl, fmus["ForceUnicycle"], Timing(0.1, 0.02), controller_values={"Ts": 0.01}
            )
    finally:
        ctl.close()
    exc = info.value
    assert exc.function == "fmi3DoStep" and exc.status == "Error" and exc.time == 0.0
    assert any("exceeds the sample period Ts = 0.01 s" in m for m in exc.messages), exc.messages
    assert len(exc.result) == 1


def test_cosim_run_with_the_fmi3_controller_equals_the_fmi2_run(fmu3, fmus, tmp_path):
    options = ["run", "--scenario", "example2", "--ts", "0.01", "--stop-time", "2", "--no-figures"]
    runs = {}
    for label, controller in (("fmi2", fmus["SafetyController"]), ("fmi3", fmu3)):
        out = tmp_path / label
        assert main([*options, "--controller-fmu", str(controller), "--out", str(out)]) == 0
        runs[label] = read_csv(out / "result.csv")
    assert runs["fmi3"].dtype.names == runs["fmi2"].dtype.names
    for column in runs["fmi2"].dtype.names:
        np.testing.assert_array_equal(runs["fmi3"][column], runs["fmi2"][column], err_msg=column)


# -- random and bad FMI 3 call sequences (tests/fmi3_worker.py) --------------------------------
class FMI3Worker(Worker):
    """The FMI 2 robustness worker's protocol, on ``fmi3_worker.py`` (FMI 3 calls)."""

    def start(self) -> None:
        here = Path(__file__).parent
        script = [sys.executable, str(here / "fmi3_worker.py")]
        self.proc = subprocess.Popen(
            script, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=here
        )


@pytest.fixture(scope="module")
def worker3():
    w = FMI3Worker()
    yield w
    w.close()


@pytest.fixture(scope="module")
def vr3(fmu3) -> dict[str, int]:
    return {v.name: v.valueReference for v in read_model_description(str(fmu3)).modelVariables}


INIT3 = [["enterInit", 0.0, None], ["exitInit"]]
#: Initialized, measured state set, one good step: deeper into Step Mode.
STEPPED = [*INIT3, ["setFloat64", [1, 2, 3, 4, 5], list(START.values())], ["doStep", 0.0, 1e-3]]


def _refused(reply: dict, fragment: str) -> None:
    """The last call returned fmi3Error and logged a message containing ``fragment``."""
    r = reply["results"][-1]
    assert r["status"] == ERROR and any(fragment in m for m in r["errors"]), r


def test_instantiation_is_refused_with_a_message(worker3, fmu3):
    reply = worker3(fmu3, [], token="{00000000-0000-0000-0000-000000000000}")
    assert not reply["instantiated"] and any("wrong GUID" in m for _, _, m in reply["log"])
    reply = worker3(fmu3, [], eventModeUsed=True)
    assert not reply["instantiated"] and any("no event mode" in m for _, _, m in reply["log"])


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_values_are_refused(worker3, fmu3, vr3, bad):
    x, mu = vr3["x"], vr3["mu"]
    _refused(worker3(fmu3, [*INIT3, ["setFloat64", [x], [bad]]]), "non-finite")
    _refused(worker3(fmu3, [["setFloat64", [mu], [bad]]]), "non-finite")
    reply = worker3(
        fmu3,
        [*INIT3, ["setFloat64", [x], [0.5]], ["setFloat64", [x], [bad]], ["getFloat64", [x]]],
    )
    assert [r["status"] for r in reply["results"]] == [OK, OK, OK, ERROR, OK]
    assert reply["results"][-1]["values"] == [0.5]  # a refused set changes nothing


def test_wrong_calls_are_refused_with_a_named_message(worker3, fmu3, vr3):
    _refused(worker3(fmu3, [["doStep", 0.0, 1e-3]]), "must not be called in state Instantiated")
    _refused(worker3(fmu3, [*INIT3, ["enterInit", 0.0, None]]), "must not be called")
    _refused(worker3(fmu3, [*INIT3, ["doStep", 0.0, 0.01]]), "exceeds the sample period")
    _refused(worker3(fmu3, [*INIT3, ["setFloat64", [0], [1.0]]]), "time cannot be set")
    _refused(worker3(fmu3, [*INIT3, ["getInt32", [vr3["x"]]]]), "of a Int32 variable")
    _refused(worker3(fmu3, [*INIT3, ["getBoolean", [999]]]), "999 is not a valid value reference")
    _refused(worker3(fmu3, [*INIT3, ["getFloat32", [1]]]), "fmi3GetFloat32: the model has no")
    _refused(worker3(fmu3, [*INIT3, ["enterEventMode"]]), "fmi3EnterEventMode: there is no event")
    _refused(worker3(fmu3, [*INIT3, ["enterStepMode"]]), "fmi3EnterStepMode")
    _refused(worker3(fmu3, [["enterConfigurationMode"]]), "no structural parameters")
    reply = worker3(fmu3, [*INIT3, ["doStep", 0.0, 1e-3], ["getFloat64", [0]], ["terminate"]])
    assert [r["status"] for r in reply["results"]] == [OK] * 5
    assert reply["results"][2]["values"] == [False, False, False, 1e-3]  # no event, no early
    assert reply["results"][3]["values"] == [1e-3]  # time


def _fmi3_calls(n_float64: int, n_int32: int, n_bool: int) -> st.SearchStrategy:
    """Calls of every kind the worker knows, on valid and invalid value references."""
    n = 1 + n_float64 + n_int32 + n_bool
    vrs = st.lists(st.integers(0, n + 2), min_size=1, max_size=4)
    inputs = list(range(1, 6))  # x, y, theta, v, omega
    ints = st.one_of(st.integers(-2, 4), st.integers(-(2**31), 2**31 - 1))
    first_int, first_bool = 1 + n_float64, 1 + n_float64 + n_int32

    def typed(name: str, values: st.SearchStrategy) -> st.SearchStrategy:
        return vrs.flatmap(
            lambda v: st.lists(values, min_size=len(v), max_size=len(v)).map(lambda x: [name, v, x])
        )

    return st.one_of(
        st.builds(lambda t, stop: ["enterInit", t, stop], floats, st.one_of(st.none(), floats)),
        st.sampled_from(
            [["enterInit", 0.0, None], ["exitInit"], ["terminate"], ["reset"]]
            + [["enterEventMode"], ["enterStepMode"], ["enterConfigurationMode"]]
            + [["getFMUState"], ["getFloat64", list(range(first_int))]]
            + [["getInt32", list(range(first_int, first_bool))], ["getBoolean", [first_bool]]]
        ),
        typed("setFloat64", floats),
        typed("setInt32", ints),
        typed("setBoolean", st.booleans()),
        vrs.flatmap(
            lambda v: st.sampled_from(["getFloat64", "getInt32", "getBoolean"]).map(
                lambda name: [name, v]
            )
        ),
        st.lists(st.floats(-10, 10), min_size=5, max_size=5).map(
            lambda x: ["setFloat64", inputs, x]
        ),
        st.builds(lambda vr, i: ["setInt32", [vr], [i]], st.integers(first_int, first_bool), ints),
        st.builds(lambda h: ["doStep", None, h], st.sampled_from([1e-4, 5e-4, 1e-3, 2e-3])),
        st.builds(lambda h: ["doStep", None, h], steps),
        st.builds(lambda t, h: ["doStep", t, h], floats, steps),
        st.integers(0, 3).flatmap(
            lambda i: st.sampled_from(["setFMUState", "freeFMUState", "serializeRoundTrip"]).map(
                lambda name: [name, i]
            )
        ),
    )


def _counts(fmu3) -> tuple[int, int, int]:
    md = read_model_description(str(fmu3))
    types = [v.type for v in md.modelVariables[1:]]
    return types.count("Float64"), types.count("Int32"), types.count("Boolean")


@settings(RANDOM, max_examples=400)
@given(st.data())
def test_random_fmi3_call_sequences(worker3, fmu3, data):
    """No crash; every call returns OK or fmi3Error, an error with a logged message."""
    start = data.draw(st.sampled_from([[], INIT3, INIT3[:1], STEPPED]))
    calls = data.draw(st.lists(_fmi3_calls(*_counts(fmu3)), max_size=30))
    check_reply(worker3(fmu3, start + calls))
