"""The plants as FMI 3.0 FMUs, Co-Simulation and Model Exchange (``build/fmus/fmi3/``): the
same ``model.c`` through the runtime's FMI 3 API layer (fmi_runtime/c/fmi3Functions.c), in
fmpy, in our master against the FMI 3 controller, and under random FMI 3 call sequences
(``fmi3_worker.py``, both interfaces)."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from hypothesis import given, settings
from hypothesis import strategies as st
from test_fmi3 import INIT3, FMI3Worker, _counts, _fmi3_calls
from test_plant_robustness import ERROR, OK, RANDOM, check_reply, floats

from cosim.cli import main
from cosim.engine.master import COUPLINGS, FMI3Slave, cosimulate, open_slave
from cosim.experiments.run import controller_values, plant_values, timing
from cosim.experiments.scenarios import load_scenario
from plants import PLANT_FILES, plant_spec

PLANTS = list(PLANT_FILES)
#: Initial state and constant inputs of the open-loop runs (docs/plants.md's accuracy run).
START = {"x0": 1.0, "y0": -2.0, "theta0": 0.3, "v0": 0.5, "omega0": 1.0}
INPUTS = {"ForceUnicycle": ("u1", "u2"), "DynamicUnicycle": ("F_cmd", "tau_cmd")}


@pytest.fixture(scope="module")
def plants3(fmus) -> dict[str, object]:
    return {name: fmus[f"fmi3/{name}"] for name in PLANTS}


@pytest.mark.parametrize("name", PLANTS)
def test_valid_both_interfaces_and_typed_like_the_fmi2_plant(plants3, name):
    fmu = plants3[name]
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.fmiVersion == "3.0" and md.coSimulation is not None and md.modelExchange is not None
    assert md.coSimulation.modelIdentifier == md.modelExchange.modelIdentifier == name
    spec = plant_spec(name)
    variables = {v.name: v for v in md.modelVariables}
    assert variables["time"].causality == "independent" and variables["time"].valueReference == 0
    assert [v.name for v in md.modelVariables[1:]] == [v.name for v in spec.variables]
    for v in spec.variables:
        got = variables[v.name]
        assert (got.type, got.causality, got.variability) == ("Float64", v.causality, v.variability)
        assert got.unit == v.unit, v.name
    states = {s.name for s, _ in spec.states()}
    derivatives = [u.variable for u in md.derivatives]
    assert {d.derivative.name for d in derivatives} == states  # derivative="<vr of the state>"


def _open_loop(fmu, name, kind):
    inputs = np.array(
        [(0.0, 0.7, -0.4)], dtype=[("time", float), *((n, float) for n in INPUTS[name])]
    )
    options = {"step_size": 1e-3} if kind == "CoSimulation" else {"relative_tolerance": 1e-10}
    return simulate_fmu(
        str(fmu),
        fmi_type=kind,
        stop_time=5.0,
        output_interval=1e-3,
        start_values=START,
        input=inputs,
        output=["x", "y", "theta", "v", "omega"],
        **options,
    )


@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
@pytest.mark.parametrize("name", PLANTS)
def test_fmpy_simulates_the_fmi3_plant_like_the_fmi2_one(plants3, fmus, name, kind):
    """fmpy's FMI 3 simulation (its CS loop; ME with its CVode) of 5 s with constant inputs:
    the FMI 2 plant's trajectory, bit for bit (measured: max difference 0)."""
    fmi2, fmi3 = (_open_loop(f, name, kind) for f in (fmus[name], plants3[name]))
    assert len(fmi3) == len(fmi2) == 5001
    for column in fmi2.dtype.names:
        np.testing.assert_array_equal(fmi3[column], fmi2[column], err_msg=column)
    assert fmi3["x"][-1] != START["x0"]


@pytest.mark.parametrize("coupling", COUPLINGS)
@pytest.mark.parametrize("scenario_name", ["example1", "example2", "corridor"])
def test_fmi3_pair_in_our_master_equals_the_fmi2_pair(fmus, scenario_name, coupling):
    """FMI 3 controller against FMI 3 plant, QP at Ts = 10 ms: every recorded column of the
    FMI 2 pair's run, bit for bit."""
    scenario = load_scenario(scenario_name).replace(controller="qp", Ts=0.01)
    runs = [
        cosimulate(
            fmus[f"{prefix}SafetyController"],
            fmus[f"{prefix}ForceUnicycle"],
            timing(scenario, None, coupling),
            controller_values=controller_values(scenario),
            plant_values=plant_values(scenario),
        )
        for prefix in ("", "fmi3/")
    ]
    fmi2, fmi3 = (r.data for r in runs)
    assert runs[1].complete and len(fmi3) == len(fmi2) == round(scenario.stop_time / 0.01) + 1
    assert fmi3.dtype.names == fmi2.dtype.names
    for column in fmi2.dtype.names:
        assert fmi3[column].dtype == fmi2[column].dtype, column
        np.testing.assert_array_equal(fmi3[column], fmi2[column], err_msg=column)
    assert runs[1].info["plant"].endswith("fmi3/ForceUnicycle.fmu")


def test_open_slave_takes_the_fmi3_plant(plants3):
    slave = open_slave(plants3["ForceUnicycle"], "plant")
    try:
        assert isinstance(slave, FMI3Slave)
    finally:
        slave.close()


def test_cosim_run_with_both_fmi3_fmus_equals_the_fmi2_run(fmus, tmp_path):
    from fmpy.util import read_csv

    options = ["run", "--scenario", "example2", "--ts", "0.01", "--stop-time", "2", "--no-figures"]
    runs = {}
    for label in ("", "fmi3/"):
        out = tmp_path / (label or "fmi2").strip("/")
        fmu_options = ["--controller-fmu", str(fmus[f"{label}SafetyController"])]
        fmu_options += ["--plant-fmu", str(fmus[f"{label}ForceUnicycle"])]
        assert main([*options, *fmu_options, "--out", str(out)]) == 0
        runs[label] = read_csv(out / "result.csv")
    assert runs["fmi3/"].dtype.names == runs[""].dtype.names
    for column in runs[""].dtype.names:
        np.testing.assert_array_equal(runs["fmi3/"][column], runs[""][column], err_msg=column)


# -- FMI 3 call sequences, Co-Simulation and Model Exchange (tests/fmi3_worker.py) ------------


@pytest.fixture(scope="module")
def worker3():
    w = FMI3Worker()
    yield w
    w.close()


def _refused(reply: dict, fragment: str) -> None:
    r = reply["results"][-1]
    assert r["status"] == ERROR and any(fragment in m for m in r["errors"]), r


ME_START = [*INIT3, ["updateDiscreteStates"], ["enterContinuousTimeMode"]]


def test_model_exchange_runs_through_the_fmi3_calls(worker3, plants3):
    """Initialization, event mode, continuous-time mode: the states, derivatives and
    numbers the FMI 2 core gives (x' = v cos(theta) at the start pose)."""
    fmu = plants3["ForceUnicycle"]
    vr = {v.name: v.valueReference for v in read_model_description(str(fmu)).modelVariables}
    start = [["setFloat64", [vr[k] for k in START], list(START.values())]]
    calls = [
        ["getNumberOfContinuousStates"],
        ["getNumberOfEventIndicators"],
        ["getContinuousStates", 5],
        ["setTime", 0.5],
        ["setContinuousStates", [1.0, 2.0, 0.0, 2.0, 0.5]],
        ["getDerivatives", 5],
        ["getNominals", 5],
        ["getEventIndicators", 0],
        ["completedIntegratorStep"],
        ["getFloat64", [0, vr["x"]]],
        ["enterEventMode"],
        ["updateDiscreteStates"],
    ]
    reply = worker3(fmu, start + ME_START + calls, kind="ModelExchange")
    results = reply["results"]
    assert [r["status"] for r in results] == [OK] * len(results), results
    values = {r["call"][0]: r["values"] for r in results[len(start) + len(ME_START) :]}
    assert values["getNumberOfContinuousStates"] == [5]
    assert values["getNumberOfEventIndicators"] == [0]
    assert values["getContinuousStates"] == list(START.values())
    assert values["getDerivatives"] == [2.0, 0.0, 0.5, 0.0, 0.0]  # u = 0
    assert values["getNominals"] == [1.0] * 5
    assert values["completedIntegratorStep"] == [False, False]
    assert values["getFloat64"] == [0.5, 1.0]  # time, x
    assert values["updateDiscreteStates"] == [False, False, False, False, False, 0.0]


def test_wrong_interface_calls_are_refused_with_a_named_message(worker3, plants3):
    fmu = plants3["ForceUnicycle"]
    cs = [*INIT3, ["enterContinuousTimeMode"]]
    _refused(worker3(fmu, cs), "fmi3EnterContinuousTimeMode: only in Model Exchange")
    _refused(worker3(fmu, [*INIT3, ["setTime", 1.0]]), "fmi3SetTime: only in Model Exchange")
    _refused(worker3(fmu, [*INIT3, ["enterEventMode"]]), "fmi3EnterEventMode: only in Model")
    me = [*ME_START, ["doStep", 0.0, 1e-3]]
    _refused(worker3(fmu, me, kind="ModelExchange"), "fmi2DoStep")
    _refused(worker3(fmu, [*ME_START, ["setContinuousStates", [1.0]]], kind="ModelExchange"), "5")
    in_event_mode = [*INIT3, ["setContinuousStates", [0.0] * 5]]  # continuous-time mode only
    _refused(worker3(fmu, in_event_mode, kind="ModelExchange"), "fmi2SetContinuousStates")


def _me_calls(nx: int) -> st.SearchStrategy:
    """Model Exchange calls with good and bad arguments (``nx``: the model's number of states,
    the right size most of the time)."""
    sizes = st.one_of(st.just(nx), st.just(nx), st.integers(0, nx + 1))
    states = sizes.flatmap(
        lambda n: st.lists(st.one_of(floats, st.floats(-5, 5)), min_size=n, max_size=n)
    )
    return st.one_of(
        st.sampled_from(
            [["updateDiscreteStates"], ["enterContinuousTimeMode"], ["completedIntegratorStep"]]
            + [["enterEventMode"], ["getNumberOfContinuousStates"]]
            + [["getNumberOfEventIndicators"], ["getEventIndicators", 0]]
        ),
        st.builds(lambda t: ["setTime", t], st.one_of(floats, st.floats(0, 10))),
        st.builds(lambda x: ["setContinuousStates", x], states),
        st.builds(
            lambda name, n: [name, n],
            st.sampled_from(["getContinuousStates", "getDerivatives", "getNominals"]),
            sizes,
        ),
    )


@settings(RANDOM, max_examples=300)
@given(st.data())
def test_random_fmi3_call_sequences_on_the_plants(worker3, plants3, data):
    """Both interfaces, FMI 3 Co-Simulation and Model Exchange calls mixed: no crash; every
    call returns OK or fmi3Error, an error with a logged message."""
    name = data.draw(st.sampled_from(PLANTS))
    kind = data.draw(st.sampled_from(["CoSimulation", "ModelExchange"]))
    fmu = plants3[name]
    nx = len(plant_spec(name).states())
    me = _me_calls(nx)
    start = data.draw(st.sampled_from([[], INIT3, INIT3[:1], ME_START]))
    calls = data.draw(
        st.lists(
            st.one_of(_fmi3_calls(*_counts(fmu)), me, me)
            if kind == "ModelExchange"
            else st.one_of(_fmi3_calls(*_counts(fmu)), me),
            max_size=30,
        )
    )
    check_reply(worker3(fmu, start + calls, kind=kind))
