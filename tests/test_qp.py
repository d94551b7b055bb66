"""The gamma-m QP (eq. QP1): closed form against proxsuite, KKT, continuity, PMN."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import random_states
from hypothesis import given, settings
from hypothesis import strategies as st

from fmu_controller.controllers import Controller, pmn_u_bar
from fmu_controller.params import EXAMPLE1, EXAMPLE2
from fmu_controller.qp import (
    ACTIVE_BOTH,
    ACTIVE_CBF,
    ACTIVE_CLF,
    ACTIVE_NONE,
    constraint_rows,
    solve_closed_form,
    solve_proxsuite,
)


def _qp_cases(n: int, seed: int = 7):
    """QP data (L1, b1, L2, b2, m) from random safe states of both examples."""
    rng = np.random.default_rng(seed)
    cases = []
    for params in (EXAMPLE1, EXAMPLE2):
        c = Controller(params, "qp")
        for s in random_states(rng, 40 * n):
            if len(cases) >= n * (1 + (params is EXAMPLE2)):
                break
            k = c.kernel(s)
            if k["h"] > 0:
                cases.append((*c.qp_data(k), params.m))
    return cases


CASES = _qp_cases(1500)


def _assert_kkt(sol, L1, b1, L2, b2, m, tol=1e-9):
    C, b = constraint_rows(L1, b1, L2, b2)
    w = np.concatenate([sol.u_bar, sol.delta])
    lam = sol.multipliers
    scale = 1.0 + np.abs(b) + np.linalg.norm(C, axis=1) * np.linalg.norm(w)
    W = np.diag([1.0, 1.0, m, m])
    assert np.all(lam >= 0)  # dual feasibility
    assert np.all(C @ w - b <= tol * scale)  # primal feasibility
    assert np.all(np.abs(lam * (C @ w - b)) <= tol * scale * (1 + lam))  # complementarity
    grad = W @ w + C.T @ lam  # stationarity
    assert np.linalg.norm(grad) <= tol * (1 + np.linalg.norm(C.T @ lam))


def test_closed_form_equals_proxsuite_on_random_states():
    counts = dict.fromkeys((ACTIVE_NONE, ACTIVE_CLF, ACTIVE_CBF, ACTIVE_BOTH), 0)
    for L1, b1, L2, b2, m in CASES:
        exact = solve_closed_form(L1, b1, L2, b2, m)
        numeric = solve_proxsuite(L1, b1, L2, b2, m)
        w_exact = np.concatenate([exact.u_bar, exact.delta])
        w_num = np.concatenate([numeric.u_bar, numeric.delta])
        assert np.max(np.abs(w_exact - w_num)) <= 1e-8 * (1 + np.max(np.abs(w_exact)))
        _assert_kkt(exact, L1, b1, L2, b2, m)
        counts[exact.active_set] += 1
    assert len(CASES) >= 3000
    assert all(n >= 20 for n in counts.values()), counts


# well-scaled data: each entry 0 or of magnitude 1e-3..1e3 (proxsuite, an iterative
# solver, cannot resolve constraint rows of norm 1e-12 to 1e-8 anyway)
finite = st.one_of(
    st.just(0.0),
    st.floats(min_value=1e-3, max_value=1e3),
    st.floats(min_value=-1e3, max_value=-1e-3),
)


@settings(max_examples=500, deadline=None)
@given(finite, finite, finite, finite, finite, finite, st.floats(min_value=1, max_value=50))
def test_closed_form_kkt_on_arbitrary_data(a1, a2, b1, c1, c2, b2, m):
    """KKT holds for any data where the QP is feasible (L1 != 0 or b1 >= 0, same for L2)."""
    L1, L2 = np.array([a1, a2]), np.array([c1, c2])
    if (not L1.any() and b1 < 0) or (not L2.any() and b2 < 0):
        with pytest.raises(ValueError, match="infeasible"):
            solve_closed_form(L1, b1, L2, b2, m)
        return
    sol = solve_closed_form(L1, b1, L2, b2, m)
    _assert_kkt(sol, L1, b1, L2, b2, m, tol=1e-8)
    entries = np.abs([a1, a2, b1, c1, c2, b2])
    if entries.max() > 1e3 * entries[entries > 0].min(initial=np.inf):
        return  # beyond what an iterative solver resolves to 1e-7
    numeric = solve_proxsuite(L1, b1, L2, b2, m)
    w = np.concatenate([sol.u_bar, sol.delta])
    w_num = np.concatenate([numeric.u_bar, numeric.delta])
    assert np.max(np.abs(w - w_num)) <= 1e-7 * (1 + np.max(np.abs(w)))


def test_control_is_continuous_across_active_set_switches():
    """At every active-set switch along segments of state space, the QP solution on
    both sides of the switch (located by bisection to 1e-12) agrees (Proposition 5)."""
    rng = np.random.default_rng(11)
    c = Controller(EXAMPLE2, "qp")

    def solve(q):
        sol = c.solve_qp(c.kernel(q))
        return sol.active_set, np.concatenate([sol.u_bar, sol.delta])

    switches = 0
    for _ in range(60):
        a, b = random_states(rng, 2, box=4.0)
        grid = [a + s * (b - a) for s in np.linspace(0.0, 1.0, 401)]
        ks = [c.kernel(q) for q in grid]
        polar = np.array([[k["phi"], k["alpha"]] for k in ks])
        if (
            min(k["h"] for k in ks) <= 0.05
            or min(k["rho"] for k in ks) < 0.2
            or np.max(np.abs(np.diff(polar, axis=0))) > 0.5  # crosses a branch cut
        ):
            continue
        sets = [solve(q)[0] for q in grid]
        for i in np.nonzero(np.diff(sets))[0]:
            lo, hi = 0.0, 1.0
            p0, p1 = grid[i], grid[i + 1]
            for _ in range(45):
                mid = (lo + hi) / 2
                if solve(p0 + mid * (p1 - p0))[0] == sets[i]:
                    lo = mid
                else:
                    hi = mid
            w_lo = solve(p0 + lo * (p1 - p0))[1]
            w_hi = solve(p0 + hi * (p1 - p0))[1]
            assert np.max(np.abs(w_lo - w_hi)) <= 1e-6 * (1 + np.max(np.abs(w_lo)))
            switches += 1
    assert switches >= 5


def test_pmn_is_min_norm_and_qp_matches_it_when_cbf_inactive():
    """PMN meets the CLF condition with equality at least norm; with gamma m/(m+1) = 1
    and the CBF inactive, the QP's u_bar equals PMN's (Jankovic 2018)."""
    rng = np.random.default_rng(5)
    c = Controller(EXAMPLE1, "qp")
    checked = 0
    for s in random_states(rng, 3000):
        k = c.kernel(s)
        if k["h"] <= 0:
            continue
        L1 = np.array([k["Lg1_calV_1"], k["Lg1_calV_2"]])
        a = k["Lf1_calV"] + k["alpha_clf"]
        u = pmn_u_bar(k)
        if a <= 0:
            assert not u.any()
            continue
        assert a + L1 @ u == pytest.approx(0.0, abs=1e-9 * (1 + abs(a)))
        cross = u[0] * L1[1] - u[1] * L1[0]  # u_bar is parallel to Lg1 calV
        assert abs(cross) <= 1e-9 * np.linalg.norm(u) * np.linalg.norm(L1)
        sol = c.solve_qp(k)
        if sol.active_set == ACTIVE_CLF:
            np.testing.assert_allclose(sol.u_bar, u, rtol=1e-10, atol=1e-12)
            checked += 1
    assert checked > 100
