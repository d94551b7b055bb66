"""Several obstacles and input limits (issue 14): the QP, the FMU against its Python twin,
the relaxation when the constraints cannot all hold, and the limits on every output."""

from __future__ import annotations

import numpy as np
import pytest
import qp_native
from helpers import random_states
from test_controller_fmu import Slave

from cosim.experiments.reference import simulate_reference
from cosim.experiments.scenarios import load_scenario
from cosim.reports.plots import bounded_unsafe_boxes
from fmu_controller.controllers import Controller
from fmu_controller.fmu import build_controller_fmu
from fmu_controller.multi_qp import qp_rows
from fmu_controller.params import EXAMPLE2, MAX_OBSTACLES
from fmu_controller.qp_general import kkt_residuals

ROOT_FMUS = "build/fmus"


def disc(cx: float, cy: float, r: float) -> tuple[float, ...]:
    """Keep-out disc (x-cx)^2 + (y-cy)^2 > r^2 as the coefficients of h > 0."""
    return (cx * cx + cy * cy - r * r, -2 * cx, -2 * cy, 1.0, 0.0, 1.0)


def with_obstacles(n: int, u1_max: float = 0.0, u2_max: float = 0.0):
    """Example 2 with n - 1 further keep-out discs on a circle of radius 4 around the origin."""
    extra = tuple(
        disc(4 * np.cos(2 * np.pi * k / 7), 4 * np.sin(2 * np.pi * k / 7), 0.6)
        for k in range(n - 1)
    )
    return EXAMPLE2.replace(obstacles=(*EXAMPLE2.obstacles, *extra), u1_max=u1_max, u2_max=u2_max)


def safe_states(params, rng, n):
    return [s for s in random_states(rng, 4 * n) if params.h(s[0], s[1]) > 0.05][:n]


@pytest.fixture(scope="module")
def controller_fmu():
    return build_controller_fmu(ROOT_FMUS)


@pytest.mark.parametrize("n", range(1, MAX_OBSTACLES + 1))
@pytest.mark.parametrize("limits", [(0.0, 0.0), (50.0, 50.0), (5.0, 0.0)])
def test_fmu_equals_the_python_component_on_random_states(controller_fmu, n, limits):
    params = with_obstacles(n, *limits)
    python = Controller(params, "qp")
    slave = Slave(controller_fmu, params, "qp", Ts=1e-3)
    rng = np.random.default_rng(n)
    for i, state in enumerate(safe_states(params, rng, 25)):
        slave.set_inputs(state)
        got, want = slave.outputs(), python(state)
        for name in ("u1", "u2", "h", "B", "delta1", "delta2", "cbf_slack"):
            scale = 1.0 + abs(getattr(want, name))
            assert abs(got[name] - getattr(want, name)) <= 1e-9 * scale, (name, state)
        assert got["feasible"] == want.feasible and got["safe"] == want.safe
        slave.do_step(i * 1e-3, 1e-3)


@pytest.mark.parametrize("n", [1, 3, 8])
def test_no_output_ever_exceeds_a_limit(controller_fmu, n):
    params = with_obstacles(n, u1_max=5.0, u2_max=3.0)
    rng = np.random.default_rng(10 + n)
    for mode in ("nominal", "pmn", "qp"):
        slave = Slave(controller_fmu, params, mode, Ts=1e-3)
        python = Controller(params, mode)
        for i, state in enumerate(random_states(rng, 40)):  # safe and unsafe states
            slave.set_inputs(state)
            out = slave.outputs()
            assert abs(out["u1"]) <= 5.0 and abs(out["u2"]) <= 3.0
            want = python(state)
            assert abs(want.u1) <= 5.0 and abs(want.u2) <= 3.0
            assert np.isfinite([out[k] for k in ("u1", "u2", "h", "B", "cbf_slack")]).all()
            slave.do_step(i * 1e-3, 1e-3)


def test_infeasible_constraints_are_relaxed_and_reported_never_nan(controller_fmu):
    """Close to the boundary, moving fast towards it, a tight u1 limit cannot keep the CBF
    row: the relaxation reports feasible = False and the slack; the FMU warns once."""
    params = EXAMPLE2.replace(u1_max=0.5, u2_max=0.5)
    state = (0.95, 0.0, 0.0, 3.0, 0.0)  # h = 0.05, v = 3 m/s towards the obstacle
    want = Controller(params, "qp")(state)
    assert not want.feasible and want.cbf_slack > 0.0
    assert abs(want.u1) <= 0.5 and np.isfinite([want.u1, want.u2, want.cbf_slack]).all()
    slave = Slave(controller_fmu, params, "qp", Ts=1e-3)
    slave.set_inputs(state)
    out = slave.outputs()
    assert out["feasible"] is False and out["cbf_slack"] == pytest.approx(want.cbf_slack, rel=1e-9)
    assert out["u1"] == pytest.approx(want.u1, rel=1e-9, abs=1e-12)
    status = slave.fmu.doStep(0.0, 1e-3)
    assert status is None or status in (0, 1)
    warnings = [m for s, _, m in slave.log.messages if s == 1]
    assert any("relaxing every CBF row" in m for m in warnings)


def test_multi_qp_equals_the_native_solver_and_meets_the_kkt_conditions():
    """The QP rows of a 3-obstacle, limited case: proxsuite's solution (Python) equals the
    native Goldfarb-Idnani solver's (the FMU's) and is a KKT point of the rows."""
    params = with_obstacles(3, 20.0, 20.0)
    ctl = Controller(params, "qp")
    rng = np.random.default_rng(3)
    checked = 0
    for state in safe_states(params, rng, 40):
        k = ctl.kernel(state)
        cbfs = [k, *ctl.obstacle_terms(state, k["rho_r"])]
        L1, b1, L2, _ = ctl.qp_data(k)
        C, b, _ = qp_rows(L1, b1, L2, min(ctl.cbf_bounds(cbfs)), (20.0 / k["rho_r"], 20.0))
        d = np.array([1.0, 1.0, params.m, params.m])
        status, w, lam, _ = qp_native.solve(d, C, b)
        multi, _, _ = ctl.solve_multi(k, cbfs, state)
        assert (status == 0) == multi.feasible
        if status != 0:
            continue
        checked += 1
        got = np.concatenate([multi.u_bar, multi.delta])
        assert np.allclose(got, w, rtol=1e-8, atol=1e-8 * (1 + np.abs(w).max()))
        residuals = kkt_residuals(d, C, b, w, lam)
        assert max(residuals) <= 1e-9, residuals
    assert checked >= 20


def test_continuous_time_qp_is_safe_from_random_initial_states_in_the_corridor():
    """Unbounded inputs: the reciprocal CBFs keep every h_i > 0 in continuous time, from
    random safe states moving in any direction at up to 3 m/s (Theorem 1, per obstacle)."""
    base = load_scenario("corridor")
    rng = np.random.default_rng(7)
    runs = 0
    while runs < 6:
        x, y = rng.uniform(-7.0, 2.0), rng.uniform(-1.0, 5.0)
        if base.params.h(x, y) < 0.3:
            continue
        theta, v, omega = rng.uniform(-np.pi, np.pi), *rng.uniform(-3.0, 3.0, 2)
        r = simulate_reference(base.replace(initial_state=(x, y, theta, v, omega), stop_time=3.0))
        each = base.params.h_each(r.states[:, 0], r.states[:, 1])
        assert min(float(h.min()) for h in each) > 0.0, (x, y, theta, v, omega)
        runs += 1


def test_bounding_boxes_of_the_keep_out_ellipses_touch_them():
    """Each box is centred on its ellipse (h_i = -1 there) and touches it: h_i >= 0 on the
    box's edges with minimum 0, so the path figure frames every obstacle."""
    params = load_scenario("corridor").params
    boxes = bounded_unsafe_boxes(params)
    assert len(boxes) == 3
    t = np.linspace(0.0, 1.0, 4001)
    for k, (lo, hi) in enumerate(boxes):
        center = (lo + hi) / 2
        assert params.h_each(*center)[k] == pytest.approx(-1.0, abs=1e-12)
        edges = np.concatenate(
            [
                np.stack([lo[0] + t * (hi[0] - lo[0]), np.full_like(t, y)], axis=1)
                for y in (lo[1], hi[1])
            ]
            + [
                np.stack([np.full_like(t, x), lo[1] + t * (hi[1] - lo[1])], axis=1)
                for x in (lo[0], hi[0])
            ]
        )
        h = params.h_each(edges[:, 0], edges[:, 1])[k]
        assert h.min() >= -1e-9 and h.min() == pytest.approx(0.0, abs=1e-5)


GET_IN_INITIALIZATION = """
import sys
sys.path.insert(0, {tests!r})
from fmu_helpers import Log, instantiate, value_refs
vr = value_refs({fmu!r}); log = Log(); fmu = instantiate({fmu!r}, log=log)
fmu.setupExperiment(startTime=0.0); fmu.enterInitializationMode()
for n in (9, 1000, 0, -3):
    fmu.setInteger([vr["n_obstacles"]], [n])
    assert all(abs(x) < 1e300 for x in fmu.getReal([vr["u1"], vr["u2"], vr["h"]]))
"""


def test_outputs_in_initialization_mode_with_n_obstacles_out_of_range(controller_fmu):
    """n_obstacles is checked at the exit of Initialization Mode; a get before that must
    not read past the obstacle table (it crashed the FMU: found by the FMI 3 worker)."""
    import subprocess
    import sys
    from pathlib import Path

    code = GET_IN_INITIALIZATION.format(tests=str(Path(__file__).parent), fmu=str(controller_fmu))
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
