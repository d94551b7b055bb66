"""The plants' ``.mo`` files through an independent Modelica compiler: pymoca (PyPI, with its
CasADi backend) compiles ``plants/ForceUnicycle.mo`` and ``plants/DynamicUnicycle.mo``; its
equations, integrated here with scipy's DOP853, give the plant FMU's trajectory to 1e-9
with the same inputs and initial state (docs/plants.md, "In another Modelica tool").

Nothing of the project's own Modelica parser or C generator (``plants.modelica``,
``plants.c_model``) is used on the pymoca side: the model is pymoca's reading of the file.
"""

from __future__ import annotations

import numpy as np
import pytest
from fmu_helpers import instantiate, value_refs
from scipy.integrate import solve_ivp

from plants import PLANT_FILES

pymoca = pytest.importorskip("pymoca", reason="pymoca compiles the .mo files (pip install pymoca)")
ca = pytest.importorskip(
    "casadi", reason="pymoca's CasADi backend needs casadi (pip install casadi)"
)

#: Communication step, length of the run and the piecewise-constant inputs (one value per step).
H, STOP = 0.01, 5.0
STEPS = round(STOP / H)
#: Initial state (the parameters x0 ... omega0) and the input signals of each plant.
START = {"x0": 1.0, "y0": -2.0, "theta0": 0.3, "v0": 0.5, "omega0": 1.0}
SIGNALS = {
    "ForceUnicycle": {"u1": (0.7, 1.3), "u2": (-0.4, 2.1)},
    "DynamicUnicycle": {"F_cmd": (7.0, 1.3), "tau_cmd": (-0.4, 2.1)},
}
#: The bound of the issue. Measured (max |FMU - pymoca| over every state and step): with the
#: FMU's integratorTolerance 1e-12, ForceUnicycle 5.2e-14 (theta), DynamicUnicycle 4.0e-12
#: (its actuator state F, time constant 20 ms); with the default 1e-10, 5.2e-14 and 4.1e-10.
TOLERANCE = 1e-9


def _inputs(name: str) -> dict[str, np.ndarray]:
    """``{input: value on each step}``: amplitude * cos(frequency * t_n)."""
    t = H * np.arange(STEPS)
    return {u: a * np.cos(w * t) for u, (a, w) in SIGNALS[name].items()}


def _pymoca_model(name: str):
    """pymoca's CasADi model of ``plants/<name>.mo``."""
    from pymoca.backends.casadi import generator
    from pymoca.backends.casadi.api import transfer_model

    # pymoca 0.12.0 maps "/" onto MX.__div__, which CasADi 3.6+ no longer has under Python 3
    generator.OP_MAP["/"] = "__truediv__"
    folder = PLANT_FILES[name].parent
    return transfer_model(str(folder), name, {"replace_constants": True, "cache": False})


def _right_hand_side(model) -> tuple[ca.Function, list[str], list[str], list[str]]:
    """``f(x, u, p) -> x'`` from pymoca's implicit equations, solved for the derivatives and
    the algebraic variables (they enter linearly: checked), and the names of x, u, p."""
    x = ca.vertcat(*(s.symbol for s in model.states))
    dx = ca.vertcat(*(s.symbol for s in model.der_states))
    z = ca.vertcat(dx, *(s.symbol for s in model.alg_states))
    u = ca.vertcat(*(s.symbol for s in model.inputs))
    p = ca.vertcat(*(s.symbol for s in model.parameters))
    residual = ca.vertcat(*model.equations)
    jacobian = ca.jacobian(residual, z)
    assert not ca.depends_on(jacobian, z), "the equations are not linear in x' and y"
    solved = ca.solve(jacobian, -ca.substitute(residual, z, ca.DM.zeros(z.shape)))
    derivative = solved[: dx.shape[0]]
    names = [[str(s.symbol) for s in group] for group in (model.states, model.inputs)]
    parameters = [str(s.symbol) for s in model.parameters]
    return ca.Function("f", [x, u, p], [derivative]), names[0], names[1], parameters


def _pymoca_run(name: str) -> np.ndarray:
    """The states at every communication point: pymoca's equations, inputs held over each
    step, DOP853 (rtol = atol = 1e-13) restarted at each step."""
    model = _pymoca_model(name)
    f, states, inputs, parameters = _right_hand_side(model)
    values = {str(s.symbol): float(s.value) for s in model.parameters} | START
    p = np.array([values[n] for n in parameters])
    start = {str(s.symbol): s.start for s in model.states}
    starts = ca.Function(
        "start",
        [ca.vertcat(*(s.symbol for s in model.parameters))],
        [ca.vertcat(*(ca.MX(start[n]) for n in states))],
    )
    x = np.array(starts(p)).ravel()
    signals = _inputs(name)
    rows = [x]
    for n in range(STEPS):
        u = np.array([signals[i][n] for i in inputs])
        sol = solve_ivp(
            lambda t, y, u=u: np.array(f(y, u, p)).ravel(),
            (n * H, (n + 1) * H),
            x,
            method="DOP853",
            rtol=1e-13,
            atol=1e-13,
        )
        x = sol.y[:, -1]
        rows.append(x)
    return np.array(rows), states


def _fmu_run(fmu, name: str, states: list[str], tolerance: float = 1e-12) -> np.ndarray:
    """The plant FMU (Co-Simulation, ``integratorTolerance`` = ``tolerance``), the same
    inputs."""
    vr = value_refs(fmu)
    slave = instantiate(fmu)
    slave.setupExperiment(startTime=0.0)
    slave.setReal([vr[k] for k in START], list(START.values()))
    slave.setReal([vr["integratorTolerance"]], [tolerance])
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    signals = _inputs(name)
    out = [vr[s] for s in states]
    rows = [slave.getReal(out)]
    for n in range(STEPS):
        slave.setReal([vr[u] for u in signals], [float(signals[u][n]) for u in signals])
        slave.doStep(n * H, H)
        rows.append(slave.getReal(out))
    slave.terminate()
    slave.freeInstance()
    return np.array(rows)


def test_pymoca_reads_the_models_as_written():
    """pymoca sees the variables and equations of the files: the states and their
    parameter starts, the inputs, the algebraic variables of DynamicUnicycle."""
    force = _pymoca_model("ForceUnicycle")
    assert [str(s.symbol) for s in force.states] == ["x", "y", "theta", "v", "omega"]
    assert [str(s.start) for s in force.states] == ["x0", "y0", "theta0", "v0", "omega0"]
    assert [str(s.symbol) for s in force.inputs] == ["u1", "u2"]
    assert len(force.equations) == 5 and not force.alg_states
    dynamic = _pymoca_model("DynamicUnicycle")
    assert [str(s.symbol) for s in dynamic.alg_states] == ["a", "alpha"]
    assert {str(s.symbol): float(s.value) for s in dynamic.parameters}["m"] == 10.0


@pytest.mark.parametrize("name", list(PLANT_FILES))
def test_pymoca_model_equals_the_plant_fmu(plant_fmus, name):
    reference, states = _pymoca_run(name)
    fmu = _fmu_run(plant_fmus[name], name, states)
    assert fmu.shape == reference.shape == (STEPS + 1, len(states))
    error = np.max(np.abs(fmu - reference))
    assert error <= TOLERANCE, (name, error)
    assert np.max(np.abs(reference[-1] - reference[0])) > 1.0  # the robot moved
