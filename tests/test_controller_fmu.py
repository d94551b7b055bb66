"""SafetyController.fmu against its Python twin, its timing semantics, and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from fmu_helpers import REALS, ControllerSlave, Log, instantiate, value_refs
from helpers import random_states

from fmu_controller.component import OUTPUT_NAMES, SampledController
from fmu_controller.controllers import Controller
from fmu_controller.params import EXAMPLE1, EXAMPLE2
from fmu_controller.settings import ControllerSettings

STATE = ("x", "y", "theta", "v", "omega")


@pytest.fixture(scope="module")
def controller_fmu(fmus):
    return fmus["SafetyController"]


#: The controller FMU through fmpy (``fmu_helpers.ControllerSlave``).
Slave = ControllerSlave


def _rel(a: float, b: float) -> float:
    return abs(a - b) / (1.0 + abs(b))


@pytest.mark.parametrize("mode", ["nominal", "pmn", "qp"])
@pytest.mark.parametrize("params", [EXAMPLE1, EXAMPLE2], ids=["example1", "example2"])
def test_fmu_equals_python_on_random_states(controller_fmu, params, mode):
    """1500 random states (inside and outside the safe set, down to rho = 1e-3) per
    example and mode: every output equal to 1e-9 relative."""
    slave = Slave(controller_fmu, params, mode)
    python = Controller(params, mode)
    rng = np.random.default_rng(2024)
    ties = 0
    for n, s in enumerate(random_states(rng, 1500, box=8.0, rho_min=1e-3)):
        slave.set_inputs(s)
        got = slave.outputs()
        ref = python(s)
        for name in REALS:
            assert _rel(got[name], getattr(ref, name)) <= 1e-9, (name, s, got, ref)
        assert got["safe"] == ref.safe
        ties += got["active_set"] != ref.active_set  # same w, different label at a tie
        slave.do_step(n * 1e-3, 1e-3)
    assert ties <= 3


@pytest.mark.parametrize(
    ("delay_samples", "substeps", "margin_mode", "predict_delay"),
    [
        (0, 1, 0, False),
        (1, 1, 0, False),
        (3, 1, 0, False),
        (0, 4, 0, False),
        (1, 4, 0, False),
        (3, 4, 0, False),
        (0, 1, 1, False),
        (1, 4, 1, False),
        (2, 1, 0, True),
        (2, 4, 1, True),
    ],
)
def test_timing_semantics_equal_python_component(
    controller_fmu, delay_samples, substeps, margin_mode, predict_delay
):
    """Sample, hold, delay, margin and predictor: the FMU and the component give the
    same output sequence for inputs that change at every communication point."""
    Ts = 0.01
    h = Ts / substeps
    slave = Slave(
        controller_fmu,
        EXAMPLE2,
        "qp",
        Ts,
        delay_samples,
        margin_mode=margin_mode,
        predict_delay=predict_delay,
    )
    python = SampledController(
        ControllerSettings(
            params=EXAMPLE2,
            Ts=Ts,
            delay_samples=delay_samples,
            margin_mode=margin_mode,
            predict_delay=predict_delay,
        )
    )
    python.initialize(0.0)
    rng = np.random.default_rng(delay_samples + 10 * substeps)
    states = random_states(rng, 200, box=3.0)
    for n, s in enumerate(states):
        t = n * h
        slave.set_inputs(s)
        python.set_inputs(s)
        got, ref = slave.outputs(), python.outputs()
        for name in OUTPUT_NAMES:
            if name != "active_set":
                assert _rel(float(got[name]), float(ref[name])) <= 1e-9, (n, name, got, ref)
        slave.do_step(t, h)
        python.do_step(t, h)


def test_component_delay_and_hold():
    """u computed at t_k is applied on [t_{k+d}, t_{k+d+1}); zero before."""
    Ts, d, substeps = 0.02, 2, 5
    comp = SampledController(ControllerSettings("nominal", Ts, d))
    comp.initialize(0.0)
    rng = np.random.default_rng(3)
    samples = random_states(rng, 12, box=3.0)
    computed = [Controller(EXAMPLE1, "nominal")(s).u1 for s in samples]
    for n in range(len(samples) * substeps):
        k, j = divmod(n, substeps)
        comp.set_inputs(samples[k] if j == 0 else samples[k] * 1.1)  # only samples count
        expected = computed[k - d] if k >= d else 0.0
        assert comp.outputs()["u1"] == expected, (n, k)
        comp.do_step(n * Ts / substeps, Ts / substeps)


def test_fmu_state_round_trip(controller_fmu):
    """fmi2GetFMUstate / SetFMUstate restores the held values and the sample counter."""
    slave = Slave(controller_fmu, EXAMPLE1, "qp", 0.01, 2)
    rng = np.random.default_rng(4)
    states = random_states(rng, 40, box=3.0)
    for n, s in enumerate(states[:10]):
        slave.set_inputs(s)
        slave.do_step(n * 0.005, 0.005)
    saved = slave.fmu.getFMUstate()

    def run():
        out = []
        for n, s in enumerate(states[10:], start=10):
            slave.set_inputs(s)
            out.append(slave.outputs()["u1"])
            slave.do_step(n * 0.005, 0.005)
        return out

    first = run()
    slave.fmu.setFMUstate(saved)
    assert run() == first


def test_component_state_round_trip():
    comp = SampledController(ControllerSettings("qp", 0.01, 1, params=EXAMPLE2))
    comp.initialize(0.0)
    states = random_states(np.random.default_rng(5), 30, box=3.0)
    for n, s in enumerate(states[:10]):
        comp.set_inputs(s)
        comp.do_step(n * 0.01, 0.01)
    saved = comp.get_state()
    first = [comp.set_inputs(s) or comp.outputs()["u2"] for s in states[10:]]
    comp.set_state(saved)
    assert [comp.set_inputs(s) or comp.outputs()["u2"] for s in states[10:]] == first


BAD_PARAMETERS = [
    ("Ts", 0.0, "Ts"),
    ("Ts", -1e-3, "Ts"),
    ("lambda", 0.0, "lambda"),
    ("k_rho", -2.0, "k_rho"),
    ("m", 0.5, "m "),
    ("gamma", 0.9, "gamma"),
    ("eps", 0.0, "eps"),
    ("eps", 1.0, "eps"),
    ("H_v", 0.0, "H_v"),
    ("alpha_B", -1.0, "alpha_B"),
    ("rho_min", 0.0, "rho_min"),
    ("mode", 3, "mode"),
    ("delay_samples", -1, "delay_samples"),
    ("delay_samples", 1001, "delay_samples"),
    ("margin_mode", 2, "margin_mode"),
    ("n_obstacles", 0, "n_obstacles"),
    ("n_obstacles", 9, "n_obstacles"),
    ("u1_max", -1.0, "u1_max"),
    ("u2_max", -0.5, "u2_max"),
]


@pytest.mark.parametrize(("name", "value", "mention"), BAD_PARAMETERS)
def test_bad_parameter_refused_at_exit_initialization(controller_fmu, name, value, mention):
    vr = value_refs(controller_fmu)
    log = Log()
    fmu = instantiate(controller_fmu, log=log)
    fmu.setupExperiment(startTime=0.0)
    if isinstance(value, int):
        fmu.setInteger([vr[name]], [value])
    else:
        fmu.setReal([vr[name]], [value])
    fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        fmu.exitInitializationMode()
    errors = " ".join(log.errors())
    assert f"parameter {mention}" in errors, errors


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_refused(controller_fmu, bad):
    slave = Slave(controller_fmu)
    slave.set_inputs((1.0, 0.1, 0.2, 0.3, 0.4))
    before = slave.outputs()
    with pytest.raises(FMICallException):
        slave.fmu.setReal([slave.vr["v"]], [bad])
    assert any("v" in m for m in slave.log.errors())
    after = slave.outputs()
    assert after == before and all(np.isfinite([after[n] for n in REALS]))


def test_outside_safe_set_warns_and_brakes(controller_fmu):
    slave = Slave(controller_fmu, EXAMPLE1, "qp")
    state = (-5.0, 0.0, 0.3, 1.0, -2.0)  # h = 1 - 5 = -4
    slave.set_inputs(state)
    out = slave.outputs()
    assert not out["safe"] and out["B"] == 0.0 and out["h"] == pytest.approx(-4.0)
    assert (out["u1"], out["u2"]) == (-EXAMPLE1.k_z * 1.0, EXAMPLE1.k_omega * 2.0)
    status = slave.fmu.fmi2DoStep(slave.fmu.component, 0.0, 1e-3, 1)
    assert status == 1  # fmi2Warning
    assert any("outside the safe set" in m for s, _, m in slave.log.messages if s == 1)


@pytest.mark.parametrize("mode", ["nominal", "pmn", "qp"])
def test_origin_gives_finite_continuous_outputs(controller_fmu, mode):
    """rho -> 0 along a ray: outputs finite, and continuous across the ends of the
    parking blend rho = rho_min and rho = 2 rho_min."""
    slave = Slave(controller_fmu, EXAMPLE1, mode)
    r0 = EXAMPLE1.rho_min
    radii = [
        1e-2,
        1e-4,
        2 * r0 * (1 + 1e-12),
        2 * r0 * (1 - 1e-12),
        r0 * (1 + 1e-12),
        r0 * (1 - 1e-12),
        1e-9,
        0.0,
    ]
    values = []
    for n, rho in enumerate(radii):
        slave.set_inputs((rho * 0.8, rho * 0.6, 0.3, 1e-3, -1e-3))
        out = slave.outputs()
        assert all(np.isfinite([out[n] for n in REALS])), out
        values.append([out["u1"], out["u2"]])
        slave.do_step(n * 1e-3, 1e-3)
    np.testing.assert_allclose(values[2], values[3], rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(values[4], values[5], rtol=1e-6, atol=1e-8)
    brake = [-EXAMPLE1.k_z * 1e-3, EXAMPLE1.k_omega * 1e-3]
    np.testing.assert_allclose(values[-1], brake, rtol=1e-12)  # pure braking inside


def test_step_longer_than_Ts_refused(controller_fmu):
    slave = Slave(controller_fmu, Ts=1e-3)
    slave.set_inputs((1.0, 0.1, 0.2, 0.3, 0.4))
    with pytest.raises(FMICallException):
        slave.do_step(0.0, 2e-3)
    assert any("exceeds the sample period" in m for m in slave.log.errors())


def test_component_refuses_bad_arguments():
    with pytest.raises(ValueError, match="Ts"):
        SampledController(ControllerSettings(Ts=0.0))
    with pytest.raises(ValueError, match="delay_samples"):
        SampledController(ControllerSettings(delay_samples=-1))
    with pytest.raises(ValueError, match="controller"):
        SampledController(ControllerSettings(controller="lqr"))
    comp = SampledController(ControllerSettings(Ts=1e-3))
    comp.initialize(0.0)
    with pytest.raises(ValueError, match="input v must be finite"):
        comp.set_inputs((1.0, 0.0, 0.0, math.nan, 0.0))
    comp.set_inputs((1.0, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="exceeds the sample period"):
        comp.do_step(0.0, 2e-3)


def test_fmpy_validate(controller_fmu):
    assert validate_fmu(str(controller_fmu)) == []


def test_component_logs_entering_unsafe_set(caplog):
    comp = SampledController(ControllerSettings(Ts=1e-3))
    comp.initialize(0.0)
    with caplog.at_level("WARNING", logger="fmu_controller"):
        for n, s in enumerate(
            [(1.0, 0.0, 0.0, 0.0, 0.0), (-5.0, 0.0, 0.3, 1.0, -2.0), (-5.0, 0.0, 0.3, 1.0, -2.0)]
        ):
            comp.set_inputs(s)
            comp.do_step(n * 1e-3, 1e-3)
    assert len([r for r in caplog.records if "outside the safe set" in r.message]) == 1


def test_fmutool_check(controller_fmu):
    """The second, independent validator (fmu-manipulation-toolbox)."""
    import subprocess
    import sys
    from pathlib import Path

    tool = Path(sys.executable).parent / "fmutool"
    if not tool.exists():
        pytest.skip("fmutool not installed")
    res = subprocess.run(
        [str(tool), "-input", str(controller_fmu), "-check"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    text = res.stdout + res.stderr
    assert "compliant with FMI-2.0" in text and "No semantic error" in text, text
