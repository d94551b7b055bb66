"""The deadlock remedy (deadlock_mode = 1, ``fmu_controller.detour``) in SafetyController.fmu
(``fmu/detour.c``) against the Python component, step by step on closed-loop runs past
keep-out ellipses; its discrete state in the FMU state; its parameter range; and the new
outputs with the remedy off."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmu_helpers import BOOLEANS, REALS, ControllerSlave, Log, instantiate, value_refs

from cosim.experiments.obstacles import ellipse_coefficients
from fmu_controller.component import OUTPUT_NAMES, SampledController
from fmu_controller.detour import DWELL, MAX_NEST, N_GUARDS, Supervisor
from fmu_controller.params import ControllerParams
from fmu_controller.settings import ControllerSettings

#: Relative (to 1 + |value|) tolerance of the FMU against the Python component.
TOL = 1e-9
#: Substeps of the test's RK4 plant per communication step.
PLANT_SUBSTEPS = 4


@pytest.fixture(scope="module")
def controller_fmu(fmus):
    return fmus["SafetyController"]


def keep_out(*ellipses: tuple[tuple[float, float], tuple[float, float]]) -> ControllerParams:
    """The paper's weights with H = I and keep-out ellipses (center, semi-axes) as the
    obstacles, the first one as h."""
    coefficients = tuple(ellipse_coefficients(center, axes) for center, axes in ellipses)
    return ControllerParams(H_v=1.0, H_omega=1.0, obstacles=coefficients)


def DetourSlave(  # noqa: N802 - used like the class it returns
    path, params: ControllerParams, Ts: float, deadlock_mode: int = 1, **component
):
    """The controller FMU (mode qp) with the remedy on unless told otherwise."""
    return ControllerSlave(path, params, "qp", Ts, deadlock_mode=deadlock_mode, **component)


def rk4(state, u: tuple[float, float], h: float) -> list[float]:
    """The force-controlled unicycle over h under the held u (classical RK4)."""

    def f(q):
        return [q[3] * math.cos(q[2]), q[3] * math.sin(q[2]), q[4], u[0], u[1]]

    x, dt = [float(s) for s in state], h / PLANT_SUBSTEPS
    for _ in range(PLANT_SUBSTEPS):
        k1 = f(x)
        k2 = f([a + dt / 2 * b for a, b in zip(x, k1, strict=True)])
        k3 = f([a + dt / 2 * b for a, b in zip(x, k2, strict=True)])
        k4 = f([a + dt * b for a, b in zip(x, k3, strict=True)])
        x = [
            a + dt / 6 * (b + 2 * c + 2 * d + e)
            for a, b, c, d, e in zip(x, k1, k2, k3, k4, strict=True)
        ]
    return x


def _diff(got: float, want: float) -> float:
    return abs(got - want) / (1.0 + abs(want))


def closed_loop(fmu, params, start, Ts, stop, substeps=1, **component) -> dict:
    """FMU and Python component fed the same measured state at every communication point
    of a closed loop driven by the component's outputs; every output compared there.
    Returns the largest difference and the component's target at each sample."""
    python = SampledController(
        ControllerSettings(Ts=Ts, deadlock_mode=1, params=params, **component)
    )
    python.initialize(0.0)
    slave = DetourSlave(fmu, params, Ts, **component)
    h, x = Ts / substeps, list(start)
    worst, detour, forward = 0.0, [], []
    for n in range(round(stop / h)):
        slave.set_inputs(x)
        python.set_inputs(x)
        got, want = slave.outputs(), python.outputs()
        for name in OUTPUT_NAMES:
            if name in BOOLEANS:
                assert got[name] == bool(want[name]), (n, name, got, want)
            elif name != "active_set":
                diff = _diff(got[name], float(want[name]))
                assert diff <= TOL, (n, name, got[name], want[name])
                worst = max(worst, diff)
        if n % substeps == 0:
            detour.append(want["detour"])
            forward.append(python.get_state().target.forward)
        slave.do_step(n * h, h)
        python.do_step(n * h, h)
        x = rk4(x, (want["u1"], want["u2"]), h)
    assert not slave.log.errors()
    return {"worst": worst, "detour": detour, "forward": forward, "end": x}


def switches(flags: list[bool]) -> int:
    return sum(a != b for a, b in zip(flags[:-1], flags[1:], strict=True))


ONE = keep_out(((-3.0, 0.2), (1.5, 2.0)))
TWO = keep_out(((-3.0, 0.2), (1.5, 2.0)), ((-3.0, -3.0), (1.0, 1.0)))
CLOSE_PAIR = keep_out(((-3.0, 0.0), (1.0, 1.5)), ((1.5, 0.5), (0.5, 0.7)))
RUNS = {  # (params, start, Ts, stop, substeps, component): a detour and back before stop
    "one ellipse": (ONE, (-7.0, 0.0, 0.0, 0.0, 0.0), 0.01, 5.0, 1, {}),
    "one ellipse, d = 1 predicted": (
        ONE,
        (-9.0, 0.0, 0.1, 0.0, 0.0),
        0.01,
        5.0,
        2,
        {"delay_samples": 1, "predict_delay": True},
    ),
    "one ellipse, margin": (ONE, (-7.0, 0.2, 0.0, 1.0, 0.0), 0.01, 4.5, 1, {"margin_mode": 1}),
    "two ellipses": (TWO, (-7.5, 0.0, 0.0, 0.0, 0.0), 0.05, 6.0, 1, {}),
    "two ellipses, replanning": (CLOSE_PAIR, (-9.0, 0.2, 0.0, 0.0, 0.0), 0.01, 10.0, 1, {}),
}


#: The runs with waypoints approached driving forwards (the mirrored unicycle).
MIRRORED = ("one ellipse", "two ellipses", "two ellipses, replanning")


@pytest.mark.parametrize("name", RUNS)
def test_fmu_equals_the_python_component_in_closed_loop(controller_fmu, name):
    """Every output of the FMU equals the Python component's at every communication
    point, and the runs do go into a detour and back to the goal."""
    params, start, Ts, stop, substeps, component = RUNS[name]
    result = closed_loop(controller_fmu, params, start, Ts, stop, substeps, **component)
    detour = result["detour"]
    assert not detour[0] and any(detour), "the run never took a detour"
    assert switches(detour) >= 2, "the run never came back to the goal"
    mirrored = [f for f, d in zip(result["forward"], detour, strict=True) if d]
    assert any(mirrored) == (name in MIRRORED)


def test_fmu_equals_the_python_component_on_a_random_walk(controller_fmu, monkeypatch):
    """Measured states wandering among four keep-out ellipses, Ts = DWELL: every guard
    fires and plans nest up to MAX_NEST deep; every output as the Python component's."""
    fired, depths = Counter(), Counter()
    transition, plan, waypoint = Supervisor.transition, Supervisor.plan, Supervisor.waypoint
    nest = []

    def counting_transition(self, target, state, guard):
        fired[guard] += 1
        return transition(self, target, state, guard)

    def counting_plan(self, sides, state):
        nest.append(0)
        out = plan(self, sides, state)
        depths[nest.pop()] += 1
        return out

    def counting_waypoint(*args):
        nest[-1] += 1
        return waypoint(*args)

    monkeypatch.setattr(Supervisor, "transition", counting_transition)
    monkeypatch.setattr(Supervisor, "plan", counting_plan)
    monkeypatch.setattr(Supervisor, "waypoint", staticmethod(counting_waypoint))
    params = keep_out(
        ((-3.0, 0.0), (1.0, 1.5)),
        ((-3.0, -3.2), (1.0, 1.0)),
        ((-5.5, -1.5), (0.6, 0.8)),
        ((-1.0, 2.0), (0.8, 0.5)),
    )
    Ts, rng = DWELL, np.random.default_rng(1)
    python = SampledController(ControllerSettings(Ts=Ts, deadlock_mode=1, params=params))
    python.initialize(0.0)
    slave = DetourSlave(controller_fmu, params, Ts)
    x = np.array([-6.0, 0.0, 0.0, 0.0, 0.0])
    for n in range(1500):
        x = x + np.concatenate([rng.normal(0, 0.4, 2), rng.normal(0, 0.5, 3)])
        x[:2] = np.clip(x[:2], -8.0, 2.0)
        slave.set_inputs(x)
        python.set_inputs(x)
        got, want = slave.outputs(), python.outputs()
        for name in OUTPUT_NAMES:
            if name in BOOLEANS:
                assert got[name] == bool(want[name]), (n, name)
            elif name != "active_set":
                assert _diff(got[name], float(want[name])) <= TOL, (n, name)
        slave.do_step(n * Ts, Ts)
        python.do_step(n * Ts, Ts)
    assert set(fired) == set(range(N_GUARDS)), fired
    assert set(range(1, MAX_NEST + 1)) <= set(depths), depths  # waypoints per plan


def test_fmu_state_round_trip_in_a_detour(controller_fmu):
    """fmi2GetFMUstate in a detour (and its serialized copy) restores the target: the
    continuation, back to the goal, is the same."""
    params, start, Ts = ONE, (-9.0, 0.0, 0.1, 0.0, 0.0), 0.01
    slave = DetourSlave(controller_fmu, params, Ts, delay_samples=1, predict_delay=True)
    x, n = list(start), 0
    while True:
        slave.set_inputs(x)
        out = slave.outputs()
        if out["detour"]:
            break
        slave.do_step(n * Ts, Ts)
        x, n = rk4(x, (out["u1"], out["u2"]), Ts), n + 1
        assert n < 500, "no detour"
    saved, x0, n0 = slave.fmu.getFMUstate(), list(x), n
    serialized = slave.fmu.serializeFMUstate(saved)

    def continuation():
        rows, x = [], list(x0)
        for k in range(n0, n0 + 350):
            slave.set_inputs(x)
            out = slave.outputs()
            rows.append(out)
            slave.do_step(k * Ts, Ts)
            x = rk4(x, (out["u1"], out["u2"]), Ts)
        return rows

    first = continuation()
    assert first[0]["detour"] and not first[-1]["detour"]
    slave.fmu.setFMUstate(saved)
    assert continuation() == first
    restored = slave.fmu.deSerializeFMUstate(serialized)
    slave.fmu.setFMUstate(restored)
    assert continuation() == first
    slave.fmu.freeFMUstate(saved)
    slave.fmu.freeFMUstate(restored)


@pytest.mark.parametrize("value", [2, -1])
def test_deadlock_mode_out_of_range_refused(controller_fmu, value):
    vr = value_refs(controller_fmu)
    log = Log()
    fmu = instantiate(controller_fmu, log=log)
    fmu.setupExperiment(startTime=0.0)
    fmu.setInteger([vr["deadlock_mode"]], [value])
    fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        fmu.exitInitializationMode()
    errors = " ".join(log.errors())
    assert "parameter deadlock_mode" in errors, errors
    fmu.freeInstance()


def test_remedy_off_leaves_the_new_outputs_at_the_goal(controller_fmu):
    """deadlock_mode = 0: detour false, target (0, 0) at every point of a run that would
    take a detour with the remedy on, and every output as the Python component's."""
    params, Ts = ONE, 0.01
    python = SampledController(ControllerSettings(Ts=Ts, params=params))
    python.initialize(0.0)
    slave = DetourSlave(controller_fmu, params, Ts, deadlock_mode=0)
    x = [-6.0, 0.0, 0.0, 0.0, 0.0]
    for n in range(200):
        slave.set_inputs(x)
        python.set_inputs(x)
        got, want = slave.outputs(), python.outputs()
        assert got["detour"] is False and got["target_x"] == 0.0 and got["target_y"] == 0.0
        for name in ("u1", "u2", "h", "B", "V", "delta1", "delta2"):
            assert _diff(got[name], want[name]) <= TOL, (n, name)
        slave.do_step(n * Ts, Ts)
        python.do_step(n * Ts, Ts)
        x = rk4(x, (want["u1"], want["u2"]), Ts)


def test_remedy_never_fails_on_bad_states(controller_fmu):
    """States at and inside the keep-out ellipses (the center: a waypoint from radius 0),
    far away and fast, with a half-plane and a keep-in ellipse among the obstacles that
    are not planned around: the FMU's outputs stay finite and the calls succeed."""
    params = keep_out(((-3.0, 0.2), (1.5, 2.0)), ((1.0, 1.0), (0.5, 0.5)))
    params = params.replace(
        obstacles=(
            *params.obstacles,
            (10.0, 1.0, 0.0, 0.0, 0.0, 0.0),  # the half-plane x > -10
            (25.0, 0.0, 0.0, -1.0, 0.0, -1.0),  # inside the circle of radius 5
        )
    )
    slave = DetourSlave(controller_fmu, params, 0.01, delay_samples=2, predict_delay=True)
    rng = np.random.default_rng(7)
    states = [(-3.0, 0.2, 0.0, 0.0, 0.0), (1.0, 1.0, 2.0, -1.0, 0.5), (-3.0, 0.2, 1.0, 1e6, 0.0)]
    states += [(*rng.uniform(-8, 8, 2), *rng.uniform(-4, 4, 3)) for _ in range(150)]
    states += [(1e8, -1e8, 0.0, 1e3, 1e3), (0.0, 0.0, 0.0, 0.0, 0.0)]
    for n, s in enumerate(states):
        slave.set_inputs(s)
        out = slave.outputs()
        assert all(math.isfinite(out[k]) for k in REALS), (s, out)
        slave.do_step(n * 0.01, 0.01)
    assert not slave.log.errors()
