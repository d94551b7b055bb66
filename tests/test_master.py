"""The co-simulation master: grid, coupling order, loop delay, drop-in, recording, errors."""

from __future__ import annotations

import itertools
import zipfile

import numpy as np
import pytest
from fmpy.util import read_csv

from cosim.engine.master import (
    CosimError,
    FMUCallError,
    FMULoadError,
    Slave,
    Timing,
    TimingError,
    cosimulate,
)
from cosim.experiments.drop_in import ComponentSlave
from cosim.experiments.run import controller_values, plant_values, timing
from cosim.experiments.scenarios import load_scenario
from fmu_controller.controllers import Controller
from fmu_controller.vocabulary import CONTROL_NAMES, EXAMPLES, MODES, STATE_NAMES

CONFIGS = list(itertools.product(EXAMPLES, MODES, (0, 1), (1, 4)))
DROP_IN_TOL = 1e-9


@pytest.fixture(scope="module")
def pair(fmus):
    return fmus["SafetyController"], fmus["ForceUnicycle"]


def _scenario(name, mode="qp", d=0, K=1, Ts=0.01, L=0, stop=None):
    s = load_scenario(name)
    return s.replace(
        controller=mode,
        delay_samples=d,
        plant_steps_per_sample=K,
        Ts=Ts,
        latency_steps=L,
        stop_time=stop or s.stop_time,
    )


def _run(controller, plant, scenario, **plant_extra):
    return cosimulate(
        controller,
        plant,
        timing(scenario),
        controller_values=controller_values(scenario),
        plant_values=plant_values(scenario) | plant_extra,
    )


def _max_diff(a, b, names):
    return np.max([np.abs(a[n].astype(float) - b[n].astype(float)) for n in names], axis=0)


class ReplaySlave(Slave):
    """A plant that replays recorded outputs (x..omega at t_n) and records its inputs."""

    inputs = ("u1", "u2")
    outputs = STATE_NAMES

    def __init__(self, states):
        self.name, self.label = "plant", "replay plant"
        self.states = np.asarray(states, dtype=float)
        self.recorded = tuple((n, "real") for n in self.outputs + self.inputs)
        self._u = np.zeros(2)

    def setup(self, start_time, values):
        pass

    def get_outputs(self, row):
        self.reals[row, :5] = self.states[row]

    def set_inputs(self, row):
        self._u = self.source[row, :2].copy() if row >= 0 else np.zeros(2)

    def record(self, row):
        self.get_outputs(row)
        self.reals[row, 5:] = self._u

    def do_step(self, t, h):
        pass


# -- timing -------------------------------------------------------------------------------
def test_grid_is_computed_by_multiplication(pair):
    s = _scenario("example1", Ts=0.003, K=3, stop=0.5)
    r = _run(*pair, s)
    n = np.arange(len(r))
    assert len(r) == round(0.5 / 0.001) + 1
    assert np.array_equal(r.t, n * 0.001)  # exactly, no accumulated rounding
    assert r.info["steps_per_sample"] == 3 and r.info["step_size"] == pytest.approx(0.001)


@pytest.mark.parametrize(
    ("Ts", "h"), [(0.01, 0.003), (0.001, 0.002), (0.01, 0.0101), (0.0015, 0.001)]
)
def test_ts_not_a_multiple_of_the_step_is_refused(Ts, h):
    with pytest.raises(TimingError, match="not an integer multiple of the communication step"):
        Timing(1.0, h, Ts)


@pytest.mark.parametrize("latency", [-1, 1.5, True])
def test_bad_latency_is_refused(latency):
    with pytest.raises(TimingError, match="latency_steps must be"):
        Timing(1.0, 0.001, 0.001, latency)


def test_stop_time_without_a_step_is_refused():
    with pytest.raises(TimingError, match="leaves no communication step"):
        Timing(0.0005, 0.001)


# -- connections and recording ------------------------------------------------------------------
def test_inputs_without_a_matching_output_are_refused(pair, fmus):
    s = _scenario("example1", stop=0.1)
    with pytest.raises(CosimError, match="F_cmd, tau_cmd have no output of the same name"):
        cosimulate(pair[0], fmus["DynamicUnicycle"], timing(s), controller_values={"mode": 0})


def test_every_variable_of_both_fmus_is_recorded(pair):
    from fmpy import read_model_description

    r = _run(*pair, _scenario("example1", stop=0.1))
    assert r.names[0] == "time"
    for prefix, path in zip(("controller", "plant"), pair, strict=True):
        md = read_model_description(str(path))
        expected = [
            f"{prefix}.{v.name}"
            for v in md.modelVariables
            if v.causality in ("input", "output", "local")
        ]
        assert [n for n in r.names if n.startswith(prefix + ".")] == expected
    assert r["controller.active_set"].dtype == np.int32
    assert r["controller.safe"].dtype == np.bool_
    assert r.complete and r.error is None


def test_csv_is_read_back_exactly_by_fmpy(pair, tmp_path):
    r = _run(*pair, _scenario("example2", mode="qp", K=2, stop=0.5))
    path = r.write_csv(tmp_path / "result.csv")
    back = read_csv(path)
    assert back.dtype.names == r.names
    for name in r.names:
        np.testing.assert_array_equal(back[name], r[name].astype(float), err_msg=name)
    assert not list(tmp_path.glob(".*tmp"))  # the temporary file was renamed


# -- loop delay ---------------------------------------------------------------------------------
@pytest.mark.parametrize(("d", "L", "K"), [(0, 0, 1), (1, 0, 1), (0, 3, 1), (2, 1, 2), (1, 5, 4)])
def test_loop_delay_is_exactly_d_ts_plus_l_h(pair, d, L, K):
    """plant input at t_n = K(y(t_j)) with t_j the sample d Ts + L h earlier (0 before)."""
    s = _scenario("example1", mode="nominal", d=d, K=K, L=L, stop=0.3)
    r = _run(*pair, s)
    law = Controller(s.params, "nominal")
    states, u = r.columns("plant", STATE_NAMES), r.columns("plant", CONTROL_NAMES)
    n = np.arange(len(r))
    k = (n - L) // K - d  # index of the sample whose u reaches the plant at t_n
    expected = np.zeros_like(u)
    for i in np.flatnonzero((n - L >= 0) & (k >= 0)):
        out = law(states[k[i] * K])
        expected[i] = out.u1, out.u2
    np.testing.assert_allclose(u, expected, rtol=0, atol=1e-9)
    assert np.all(u[: L + d * K] == 0.0)  # zero before the first value arrives
    # one communication step more or less would be seen
    assert np.max(np.abs(u[1:] - expected[:-1])) > 1e-3
    assert np.max(np.abs(u[:-1] - expected[1:])) > 1e-3


def test_controller_output_at_a_sample_is_direct_feedthrough(pair):
    """d = L = 0: u read at t_k is computed from y(t_k) set just before (no added delay)."""
    s = _scenario("example2", mode="qp", K=1, stop=0.2)
    r = _run(*pair, s)
    law = Controller(s.params, "qp")
    for i in range(0, len(r), 7):
        out = law(r.columns("plant", STATE_NAMES)[i])
        assert r["controller.u1"][i] == pytest.approx(out.u1, abs=1e-9)
        assert r["plant.u1"][i] == r["controller.u1"][i]


# -- the Python component is a drop-in replacement ---------------------------------------------
@pytest.mark.parametrize(("name", "mode", "d", "K"), CONFIGS)
def test_python_component_replays_the_fmu_exactly(pair, name, mode, d, K):
    """Fed the same measurements at every communication point (the FMU run's plant
    trajectory, whole run), the Python controller outputs what the FMU output."""
    s = _scenario(name, mode, d, K)
    fmu_run = _run(*pair, s)
    replay = _run(ComponentSlave(), ReplaySlave(fmu_run.columns("plant", STATE_NAMES)), s)
    names = [n for n in fmu_run.names if n.startswith("controller.")]
    assert len(replay) == len(fmu_run)
    assert _max_diff(fmu_run, replay, names).max() <= DROP_IN_TOL


@pytest.mark.parametrize(("name", "mode", "d", "K"), CONFIGS)
def test_python_component_closed_loop_equals_the_fmu(pair, name, mode, d, K):
    """Closed loops with the FMU and with the Python controller agree to 1e-9 on the
    whole trajectory, as long as the loop itself keeps rounding-level differences small.

    Some sampled loops amplify rounding errors exponentially (the QP of Example 2 chatters
    from t = 0.1 s on; the PMN and QP loops as rho approaches 1e-3 and the polar angles
    become ill-conditioned): there a run of the FMU loop from an initial x perturbed by
    one part in 1e15 departs just as fast, and the comparison stops where that perturbed
    run departs by 1e-10. The nominal loops are compared over the whole run; the replay
    test above compares every configuration over the whole run.
    """
    s = _scenario(name, mode, d, K)
    fmu_run = _run(*pair, s)
    py_run = _run(ComponentSlave(), pair[1], s)
    x0 = s.initial_state[0]
    perturbed = _run(*pair, s, x0=x0 * (1 + 1e-15))
    names = [n for n in fmu_run.names if n != "time"]
    sensitive = np.flatnonzero(_max_diff(fmu_run, perturbed, names) > 1e-10)
    end = sensitive[0] if sensitive.size else len(fmu_run)
    diff = _max_diff(fmu_run, py_run, names)[:end]
    assert diff.max() <= DROP_IN_TOL, f"compared up to t = {fmu_run.t[end - 1]}"
    if mode == "nominal":  # a well-conditioned loop is compared over the whole run
        assert end == len(fmu_run)


# -- errors -------------------------------------------------------------------------------------
def test_missing_fmu_names_the_file(pair, tmp_path):
    missing = tmp_path / "nope" / "Plant.fmu"
    s = _scenario("example1", stop=0.1)
    with pytest.raises(FMULoadError, match=f"plant FMU not found: {missing}"):
        _run(pair[0], missing, s)


def test_broken_fmu_names_the_file(pair, tmp_path):
    garbage = tmp_path / "Garbage.fmu"
    garbage.write_bytes(b"this is not a zip file" * 10)
    s = _scenario("example1", stop=0.1)
    with pytest.raises(FMULoadError, match=f"cannot read controller FMU {garbage}"):
        _run(garbage, pair[1], s)
    no_binary = tmp_path / "NoBinary.fmu"
    with zipfile.ZipFile(pair[1]) as src, zipfile.ZipFile(no_binary, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item))
    with pytest.raises(FMULoadError, match=f"cannot load plant FMU {no_binary}"):
        _run(pair[0], no_binary, s)


def test_fmu_error_mid_run_reports_fmu_time_status_log_and_partial_result(pair):
    """Nominal controller at Ts = 0.5 s: the sampled loop is unstable, omega grows until
    the plant's integrator needs more than its 1000 internal steps (the default of
    integratorMaxSteps) for one communication step."""
    s = _scenario("example1", mode="nominal", Ts=0.5, stop=10.0)
    with pytest.raises(FMUCallError) as info:
        _run(*pair, s)
    exc = info.value
    assert exc.fmu == f"plant FMU {pair[1]}"
    assert exc.function == "fmi2DoStep" and exc.status == "Error"
    assert exc.time == pytest.approx(2.0)
    assert any("more than 1000 internal steps (integratorMaxSteps)" in m for m in exc.messages)
    assert "plant FMU" in str(exc) and "t = 2 s" in str(exc)
    partial = exc.result
    assert not partial.complete and partial.error == str(exc)
    assert partial.t[-1] == pytest.approx(2.0) and len(partial) == 5


def test_fmu_refusing_a_start_value_is_reported(pair):
    s = _scenario("example1", stop=0.1)
    with pytest.raises(FMUCallError, match="plant FMU .*integratorTolerance") as info:
        _run(*pair, s, integratorTolerance=1.0)
    assert any("out of range" in m for m in info.value.messages)


def test_unknown_values_are_refused(pair):
    s = _scenario("example1", stop=0.1)
    with pytest.raises(ValueError, match="has no variable.*'nonsense'"):
        _run(*pair, s, nonsense=1.0)
    with pytest.raises(ValueError, match="has no parameter.*'nonsense'"):
        cosimulate(ComponentSlave(), pair[1], timing(s), controller_values={"nonsense": 1})


def test_the_sample_period_is_an_ordinary_controller_setting(pair):
    """The engine sets no parameter by name: the run passes the scenario's Ts among the
    controller's values, equal to the sample period of the timing built from it."""
    for Ts in (1e-3, 0.01, 0.05):
        s = load_scenario("example1").replace(Ts=Ts, plant_steps_per_sample=5)
        assert controller_values(s)["Ts"] == timing(s).sample_period == Ts
    s = load_scenario("example1").replace(Ts=0.002, plant_steps_per_sample=2, stop_time=0.1)
    result = _run(*pair, s)
    assert result.complete and result.info["sample_period"] == 0.002
