"""The gamma-m QP (eq. QP1) in the variables w = (u_bar, delta), with two solvers.

    min 1/2 (|u_bar|^2 + m |delta|^2)
    s.t. c1 w <= b1,  c1 = [L1, L1],   b1 = -gamma_f(Lf1 calV + alpha)   (CLF, F1 <= 0)
         c2 w <= b2,  c2 = [L2, 0, 0], b2 = -(Lf2 B - alpha_B(1/B))     (CBF, F2 <= 0)

with L1 = Lg1 calV and L2 = Lg2 B. ``solve_closed_form`` enumerates the four active
sets of the KKT conditions (docs/theory.md, "closed-form QP"); ``solve_proxsuite`` hands
the same problem to proxsuite's dense solver. Both return the same ``QPSolution``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ACTIVE_NONE, ACTIVE_CLF, ACTIVE_CBF, ACTIVE_BOTH = 0, 1, 2, 3
#: Relative tolerance of the KKT feasibility tests (also the FMU's, via params.h).
FEAS_TOL = 1e-12


@dataclass(frozen=True)
class QPSolution:
    """Solution of the gamma-m QP.

    Attributes
    ----------
    u_bar, delta : ndarray, shape (2,)
        Optimal (u1/rho, u2) and relaxation.
    active_set : int
        0 none, 1 CLF, 2 CBF, 3 both.
    multipliers : ndarray, shape (2,)
        KKT multipliers (lambda_CLF, lambda_CBF) >= 0.
    """

    u_bar: np.ndarray
    delta: np.ndarray
    active_set: int
    multipliers: np.ndarray


def gamma_f(s: float, gamma: float) -> float:
    """gamma_f(s) = gamma s for s >= 0, s for s < 0 (after eq. QP)."""
    return gamma * s if s >= 0.0 else s


def constraint_rows(L1, b1, L2, b2) -> tuple[np.ndarray, np.ndarray]:
    """(C, b) with the two constraints C w <= b, w = (u_bar1, u_bar2, delta1, delta2)."""
    C = np.array([[L1[0], L1[1], L1[0], L1[1]], [L2[0], L2[1], 0.0, 0.0]], dtype=float)
    return C, np.array([b1, b2], dtype=float)


def _feasible(value: float, bound: float, scale: float) -> bool:
    """value <= bound up to rounding; scale bounds the magnitude of the terms of value."""
    return value <= bound + FEAS_TOL * (abs(bound) + scale)


def _gram(L1: np.ndarray, L2: np.ndarray, m: float) -> tuple[float, float, float]:
    """G11 = (1 + 1/m)|L1|^2, G12 = L1.L2, G22 = |L2|^2 (the Gram matrix of the rows)."""
    return (1.0 + 1.0 / m) * float(L1 @ L1), float(L1 @ L2), float(L2 @ L2)


def _solution(L1, L2, m: float, active: int, lam1: float, lam2: float) -> QPSolution:
    """w = -W^-1 (lambda1 c1 + lambda2 c2)^T of the multipliers."""
    u_bar = -(lam1 * L1 + lam2 * L2)
    delta = -(lam1 / m) * L1
    return QPSolution(u_bar, delta, active, np.array([lam1, lam2]))


def solve_closed_form(L1, b1: float, L2, b2: float, m: float) -> QPSolution:
    """Exact KKT solution by enumeration of the active sets none, CLF, CBF, both.

    With W = diag(1, 1, m, m) the stationarity condition gives
    w = -W^-1 (lambda1 c1 + lambda2 c2)^T; the Gram entries are
    G11 = (1 + 1/m)|L1|^2, G12 = L1.L2, G22 = |L2|^2. The QP is strictly convex, so
    the first active set whose multipliers are >= 0 and whose inactive constraint holds
    gives the unique optimum.

    Raises
    ------
    ValueError
        If no active set satisfies the KKT conditions (the QP is infeasible).
    """
    L1 = np.asarray(L1, dtype=float)
    L2 = np.asarray(L2, dtype=float)
    g11, g12, g22 = _gram(L1, L2, m)
    candidates: list[tuple[int, float, float]] = []
    n1, n2 = np.sqrt(g11), np.sqrt(g22)
    if _feasible(0.0, b1, 0.0) and _feasible(0.0, b2, 0.0):
        candidates.append((ACTIVE_NONE, 0.0, 0.0))
    if g11 > 0.0:
        lam1 = -b1 / g11
        if lam1 >= 0.0 and _feasible(-lam1 * g12, b2, lam1 * n1 * n2):
            candidates.append((ACTIVE_CLF, lam1, 0.0))
    if g22 > 0.0:
        lam2 = -b2 / g22
        if lam2 >= 0.0 and _feasible(-lam2 * g12, b1, lam2 * n1 * n2):
            candidates.append((ACTIVE_CBF, 0.0, lam2))
    det = g11 * g22 - g12 * g12
    if det > 0.0:
        lam1 = (-b1 * g22 + b2 * g12) / det
        lam2 = (-b2 * g11 + b1 * g12) / det
        if lam1 >= 0.0 and lam2 >= 0.0:
            candidates.append((ACTIVE_BOTH, lam1, lam2))
    if not candidates:
        raise ValueError("gamma-m QP infeasible: no active set satisfies the KKT conditions")
    active, lam1, lam2 = candidates[0]
    return _solution(L1, L2, m, active, lam1, lam2)


def solve_on_active_set(
    L1, b1: float, L2, b2: float, m: float, active: int
) -> tuple[QPSolution, tuple[float, ...]]:
    """The KKT point of one active set, whether or not it is the optimum, and its guards.

    On the region of the state space where ``active`` is the optimal active set this is
    ``solve_closed_form`` (the same arithmetic); beyond it, it is the smooth continuation
    of that piece of the law. The guards are continuous functions of the data that are
    >= 0 exactly where the active set's KKT conditions hold: none: (b1, b2); CLF:
    (lambda1 G11, b2 + lambda1 G12); CBF: (lambda2 G22, b1 + lambda2 G12); both:
    (lambda1 det G, lambda2 det G). The continuous-time reference integrates one piece at
    a time and switches where a guard crosses zero (docs/theory.md, section 4).
    """
    L1 = np.asarray(L1, dtype=float)
    L2 = np.asarray(L2, dtype=float)
    g11, g12, g22 = _gram(L1, L2, m)
    lam1 = lam2 = 0.0
    if active == ACTIVE_NONE:
        guards: tuple[float, ...] = (b1, b2)
    elif active == ACTIVE_CLF:
        lam1 = -b1 / g11 if g11 > 0.0 else 0.0
        guards = (-b1, b2 + lam1 * g12)
    elif active == ACTIVE_CBF:
        lam2 = -b2 / g22 if g22 > 0.0 else 0.0
        guards = (-b2, b1 + lam2 * g12)
    else:
        det = g11 * g22 - g12 * g12
        n1, n2 = -b1 * g22 + b2 * g12, -b2 * g11 + b1 * g12
        if det > 0.0:
            lam1, lam2 = n1 / det, n2 / det
        guards = (n1, n2)
    return _solution(L1, L2, m, active, lam1, lam2), guards


def solve_proxsuite(L1, b1: float, L2, b2: float, m: float) -> QPSolution:
    """The same QP solved numerically by proxsuite's dense ProxQP.

    The absolute tolerance starts at 1e-13 and is relaxed tenfold (to at most 1e-11)
    when ProxQP stops at its iteration limit, as it does on a few badly scaled problems.
    """
    from proxsuite import proxqp

    C, b = constraint_rows(L1, b1, L2, b2)
    H = np.diag([1.0, 1.0, m, m])
    for eps_abs in (1e-13, 1e-12, 1e-11):
        result = proxqp.dense.solve(
            H,
            np.zeros(4),
            None,
            None,
            C,
            np.full(2, -1e30),
            b,
            eps_abs=eps_abs,
            eps_rel=0.0,
            max_iter=10000,
        )
        if result.info.status == proxqp.QPSolverOutput.PROXQP_SOLVED:
            break
    else:
        raise ValueError(f"gamma-m QP: proxsuite did not solve it ({result.info.status})")
    w = np.asarray(result.x)
    mult = np.maximum(np.asarray(result.z), 0.0)
    slack = C @ w - b
    active = int(slack[0] > -1e-9 and mult[0] > 0) * ACTIVE_CLF
    active += int(slack[1] > -1e-9 and mult[1] > 0) * ACTIVE_CBF
    return QPSolution(w[:2].copy(), w[2:].copy(), active, mult)
