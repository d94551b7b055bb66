"""The paper's three controllers evaluated at a measured state (x, y, theta, v, omega).

- ``nominal``: eqs. (virtual) and (u), Proposition 1;
- ``pmn``: Freeman-Kokotovic pointwise min-norm control for the CLF calV;
- ``qp``: the CLF-CBF gamma-m QP, eq. (QP1), Proposition 5.

Near the origin every division by rho uses rho_r = max(rho, rho_min), and below
2 rho_min the control blends into braking, u = (-k_z v, -k_omega omega), which is all
that is left for rho <= rho_min; outside the safe set (h <= 0) the QP controller brakes
too (docs/theory.md, section 4).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from fmu_controller.detour import GOAL, Supervisor, Target, target_frame_state
from fmu_controller.generated import kernel as _kernel
from fmu_controller.lyapunov import lyapunov_P
from fmu_controller.multi_qp import (
    ACTIVE_CBF_BIT,
    LimitedQPSolver,
    MultiSolution,
    box_bounds,
    solve_multi,
)
from fmu_controller.params import SAFE_SET, ControllerParams
from fmu_controller.polar import polar_coordinates
from fmu_controller.qp import (
    ACTIVE_CBF,
    ACTIVE_CLF,
    ACTIVE_NONE,
    QPSolution,
    gamma_f,
    solve_closed_form,
    solve_on_active_set,
    solve_proxsuite,
)
from fmu_controller.settings import SETTING, ControllerSettings
from fmu_controller.vocabulary import MODE_INDEX, MODES, STATE_NAMES

#: Fixed-point iterations on the input bound of the sampled-data margin, and growth.
MARGIN_ITERATIONS = 8
MARGIN_GROWTH = 1.5
#: Relative slack of the test that the margin QP's input lies within its own bound.
MARGIN_CERTIFY_RTOL = 1e-12
SOLVERS = {"closed_form": solve_closed_form, "proxsuite": solve_proxsuite}


def kernel_parameters(params: ControllerParams) -> tuple[float, ...]:
    """The parameter tuple of the generated kernel, with P from python-control; the
    kernel's h_c0 ... h_cyy are obstacle 1 (the other obstacles: ``obstacle_terms``)."""
    P = lyapunov_P(params.lam, params.k_rho, params.k_alpha)
    values = params.as_dict() | {"p11": P[0, 0], "p12": P[0, 1], "p22": P[1, 1]}
    values |= dict(zip(SAFE_SET, params.obstacles[0], strict=True))
    return tuple(float(values[name]) for name in _kernel.PARAMETERS)


def check_state(state: Sequence[float]) -> tuple[float, ...]:
    """The measured state as 5 finite floats, or ValueError naming the bad component."""
    if len(state) != len(STATE_NAMES):
        raise ValueError(f"state must have 5 components {STATE_NAMES}, got {len(state)}")
    out = tuple(float(s) for s in state)
    for name, value in zip(STATE_NAMES, out, strict=True):
        if not math.isfinite(value):
            raise ValueError(f"state component {name} must be finite, got {value!r}")
    return out


@dataclass(frozen=True)
class ControlOutput:
    """Control and diagnostics at one state (the FMU's outputs)."""

    u1: float
    u2: float
    h: float
    B: float
    V: float
    delta1: float = 0.0
    delta2: float = 0.0
    active_set: int = ACTIVE_NONE
    safe: bool = True
    margin_nu: float = 0.0
    margin_ok: bool = True
    feasible: bool = True
    cbf_slack: float = 0.0
    detour: bool = False
    target_x: float = 0.0
    target_y: float = 0.0

    def __post_init__(self) -> None:
        names = ("u1", "u2", "h", "B", "V", "delta1", "delta2", "margin_nu", "cbf_slack")
        for name in (*names, "target_x", "target_y"):
            object.__setattr__(self, name, float(getattr(self, name)))


@dataclass(frozen=True)
class Piece:
    """One smooth piece of a switching control law (docs/theory.md, section 4).

    The PMN is on (``active = 1``: u_bar = -a L1 / |L1|^2) or off (0); the closed-form QP
    has its active set (``qp.ACTIVE_*``) and, with several obstacles, the obstacle whose
    CBF row binds (``binding``; -1 where no CBF row is active). The law is continuous
    across the boundaries of its pieces, but its slope jumps there, by a factor ~1/|L1|
    that grows without bound as the tracking error (z, omega_tilde) goes to 0; the
    continuous-time reference integrates one piece at a time and switches at the zero
    crossings of its guards (``Controller.on_piece``).
    """

    active: int
    binding: int = -1


class Controller:
    """One of the paper's controllers with fixed parameters.

    Parameters
    ----------
    params : ControllerParams
    mode : {"nominal", "pmn", "qp"}
    solver : {"closed_form", "proxsuite"}
        QP solver of the ``qp`` mode.
    margin_hold : float
        0 (default): the paper's QP. > 0: the QP's CBF constraint carries the
        sampled-data margin for a zero-order hold of this length (s), so that the CBF
        condition holds over the whole hold interval (docs/theory.md, section 5).
    deadlock_mode : int
        0 (default): the paper's CLF about the goal. 1: the deadlock remedy, a hybrid
        target (``fmu_controller.detour``, docs/theory.md section 7): the caller keeps
        the discrete state, advances it with ``supervisor.advance`` and passes it to
        ``__call__``.
    barrier : int
        0 (default): the paper's reciprocal CBF B = 1/h + eta^T H eta. 1: its kinetic
        term faded away from the obstacles, B = 1/h + s(h) eta^T H eta with s = h_fade /
        (h_fade + h) (docs/theory.md, section 8): every obstacle's row divided by its s,
        so that the rows share the kinetic normal Lg2 E, and the QP of several obstacles
        solves them (``solve_multi``), the margin per obstacle with its own bounds.
    """

    def __init__(
        self,
        params: ControllerParams,
        mode: str = "qp",
        solver: str = "closed_form",
        margin_hold: float = 0.0,
        deadlock_mode: int = 0,
        barrier: int = 0,
    ) -> None:
        if mode not in MODE_INDEX:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if solver not in SOLVERS:
            raise ValueError(f"solver must be one of {tuple(SOLVERS)}, got {solver!r}")
        if not (math.isfinite(margin_hold) and margin_hold >= 0.0):
            raise ValueError(f"margin_hold must be finite and >= 0, got {margin_hold!r}")
        self.params = params
        self.mode = mode
        self.solver = solver
        self.margin_hold = float(margin_hold)
        self._kernel_params = kernel_parameters(params)
        self._limited = LimitedQPSolver("proxsuite" if solver == "proxsuite" else "exact")
        self.deadlock_mode = SETTING["deadlock_mode"].check(deadlock_mode)
        self.barrier = SETTING["barrier"].check(barrier)
        self.supervisor = Supervisor(params, self._kernel_params) if deadlock_mode else None

    @classmethod
    def of(cls, settings: ControllerSettings, solver: str = "closed_form") -> Controller:
        """The controller of a settings record (``fmu_controller.settings``): its mode,
        the margin over its hold and its deadlock remedy."""
        return cls(
            settings.params,
            settings.controller,
            solver,
            settings.margin_hold,
            settings.deadlock_mode,
            settings.barrier,
        )

    def kernel(self, state: Sequence[float], target: Target = GOAL) -> dict[str, float]:
        """Every kernel output (symbolic.kernel_expressions) at a measured state; the
        CLF part about ``target`` (the goal unless the deadlock remedy is on)."""
        x, y, theta, v, omega = check_state(state)
        if target.detour:
            rho, phi, alpha = polar_coordinates(*target_frame_state(state, target))
        else:
            rho, phi, alpha = polar_coordinates(x, y, theta)
        rho_r = max(float(rho), self.params.rho_min)
        values = _kernel.kernel(
            rho_r, float(phi), float(alpha), x, y, theta, v, omega, self._kernel_params
        )
        out = dict(zip(_kernel.OUTPUTS, (float(a) for a in values), strict=True))
        out.update(rho=float(rho), rho_r=rho_r, phi=float(phi), alpha=float(alpha))
        return out

    def fade_terms(self, state: Sequence[float], rho_r: float) -> list[dict[str, float]]:
        """h_i, B_i and the CBF terms of barrier 1 of every obstacle
        (symbolic.cbf_expressions with barrier = 1), and each row divided by its fade s_i:
        ``L2`` = (Lg2_E_1, Lg2_E_2), the normal all rows share, and ``b2`` =
        (alpha_B / B_i - Lf2 B_i) / s_i (docs/theory.md, section 8)."""
        x, y, theta, v, omega = (float(s) for s in state)
        out = []
        for c in self.params.obstacles:
            t = dict(
                zip(
                    _kernel.OBSTACLE_FADE_OUTPUTS,
                    _kernel.obstacle_fade(rho_r, x, y, theta, v, omega, *c, self._kernel_params),
                    strict=True,
                )
            )
            t["b2"] = (t["alpha_B_term"] - t["Lf2_B"]) / t["fade"]
            out.append(t)
        return out

    def obstacle_terms(self, state: Sequence[float], rho_r: float) -> list[dict[str, float]]:
        """h_i, B_i and the CBF terms of obstacles 2 .. N (symbolic.cbf_expressions)."""
        x, y, theta, v, omega = (float(s) for s in state)
        return [
            dict(
                zip(
                    _kernel.OBSTACLE_OUTPUTS,
                    _kernel.obstacle(rho_r, x, y, theta, v, omega, *c, self._kernel_params),
                    strict=True,
                )
            )
            for c in self.params.obstacles[1:]
        ]

    def __call__(self, state: Sequence[float], target: Target = GOAL) -> ControlOutput:
        """The control at a measured state, with the CLF about ``target`` (the goal by
        default; a waypoint of the deadlock remedy, docs/theory.md section 7)."""
        return self._call(state, target, None)[0]

    def piece(self, state: Sequence[float], target: Target = GOAL) -> Piece | None:
        """The piece of the law in force at a state (:class:`Piece`); None where the law
        is not split into pieces: the nominal law, the QP with input limits or with the
        sampled-data margin, and outside the safe set."""
        return self._call(state, target, None)[1]

    def on_piece(
        self, state: Sequence[float], target: Target, piece: Piece | None
    ) -> tuple[ControlOutput, tuple[float, ...]]:
        """The control of one piece of the law and the piece's guards at a state.

        Where ``piece`` is the piece in force (``piece(state)``) the control is the law's
        (the same arithmetic); beyond it, the smooth continuation of that piece. The
        guards are continuous and >= 0 where the piece is in force (PMN on: a; off: -a,
        with a = Lf1 calV + alpha; QP: ``qp.solve_on_active_set`` and, with several
        obstacles, b2_i - b2_binding). ``piece = None``: the law itself, no guards.
        """
        out, _, guards = self._call(state, target, piece)
        return out, guards

    def _call(
        self, state: Sequence[float], target: Target, piece: Piece | None
    ) -> tuple[ControlOutput, Piece | None, tuple[float, ...]]:
        if target.forward:  # the mirrored unicycle (theta + pi, -v, -u1): same CBF rows
            x, y, theta, v, omega = check_state(state)
            out, natural, guards = self._evaluate((x, y, theta + math.pi, -v, omega), target, piece)
            return replace(out, u1=-out.u1, delta1=-out.delta1), natural, guards
        return self._evaluate(state, target, piece)

    def _evaluate(
        self, state: Sequence[float], target: Target, piece: Piece | None = None
    ) -> tuple[ControlOutput, Piece | None, tuple[float, ...]]:
        """(output, the natural piece at the state, the guards of ``piece``)."""
        k = self.kernel(state, target)
        if self.barrier:  # every obstacle's faded row, divided by its fade (section 8)
            cbfs = self.fade_terms(state, k["rho_r"])
            k = k | {"Lg2_B_1": cbfs[0]["Lg2_E_1"], "Lg2_B_2": cbfs[0]["Lg2_E_2"]}
        else:
            cbfs = [k, *self.obstacle_terms(state, k["rho_r"])]  # obstacle 1 from the kernel
        v, omega = float(state[3]), float(state[4])
        brake = (-self.params.k_z * v, -self.params.k_omega * omega)
        h = min(c["h"] for c in cbfs)
        safe = h > 0.0
        B = max(c["B"] for c in cbfs) if safe else 0.0  # B is undefined outside the safe set
        delta, active, nu, margin_ok = (0.0, 0.0), ACTIVE_NONE, 0.0, True
        feasible, slack = True, 0.0
        natural: Piece | None = None
        guards: tuple[float, ...] = ()
        pieces = self.margin_hold == 0.0 and self.solver == "closed_form"
        if self.mode == "nominal":
            u = (k["u1_nom"], k["u2_nom"])
        elif self.mode == "pmn":
            if piece is None:
                u_bar = pmn_u_bar(k)
                natural = Piece(int(bool(u_bar.any())))
            else:
                u_bar, guards = pmn_on_piece(k, piece.active)
            u = (k["rho_r"] * u_bar[0], u_bar[1])
        elif not safe:  # outside the safe set B is undefined: brake (docs/theory.md)
            u = brake
        elif piece is not None and not self.params.has_limits:  # one piece of the QP
            sol, active, guards = self._qp_on_piece(k, cbfs, piece)
            u = (k["rho_r"] * sol.u_bar[0], sol.u_bar[1])
            delta = (sol.delta[0], sol.delta[1])
        elif len(cbfs) == 1 and not self.params.has_limits and not self.barrier:  # (QP1)
            sol = self.solve_qp(k)
            if self.margin_hold > 0.0:
                sol, nu, margin_ok = self.solve_qp_with_margin(k, state, sol)
            u = (k["rho_r"] * sol.u_bar[0], sol.u_bar[1])
            delta, active = (sol.delta[0], sol.delta[1]), sol.active_set
            if pieces:
                natural = Piece(active, 0 if active & ACTIVE_CBF else -1)
        else:  # several obstacles and/or input limits (docs/theory.md, section 6)
            multi, nu, margin_ok = self.solve_multi(k, cbfs, state)
            u = (k["rho_r"] * multi.u_bar[0], multi.u_bar[1])
            delta, active = (multi.delta[0], multi.delta[1]), multi.active_set
            feasible, slack = multi.feasible, multi.cbf_slack
            if pieces and not self.params.has_limits:
                natural = self._multi_piece(cbfs, active)
        w = parking_weight(k["rho"], self.params.rho_min)
        u = self.saturate(w * u[0] + (1 - w) * brake[0], w * u[1] + (1 - w) * brake[1])
        out = ControlOutput(
            *u,
            h,
            B,
            k["calV"],
            *delta,
            active,
            safe,
            nu,
            margin_ok,
            feasible,
            slack,
            target.detour,
            target.x,
            target.y,
        )
        return out, natural, guards

    def _multi_piece(self, cbfs: list[dict[str, float]], active: int) -> Piece:
        """The piece of the closed-form QP with several obstacles: the CLF bit, the CBF
        bit and the first obstacle attaining min_i b2_i where a CBF row is active."""
        b2 = self.cbf_bounds(cbfs)
        cbf = active & ~ACTIVE_CLF != 0
        return Piece(
            (active & ACTIVE_CLF) | (ACTIVE_CBF if cbf else 0), b2.index(min(b2)) if cbf else -1
        )

    def _qp_on_piece(
        self, k: dict[str, float], cbfs: list[dict[str, float]], piece: Piece
    ) -> tuple[QPSolution, int, tuple[float, ...]]:
        """The closed-form QP on one active set with the CBF row of obstacle
        ``piece.binding`` (min_i b2_i where no CBF row is active): the solution, the
        active-set output and the guards (``on_piece``)."""
        L1, b1, L2, _ = self.qp_data(k)
        b2 = self.cbf_bounds(cbfs)
        cbf = piece.active & ACTIVE_CBF
        j = piece.binding if cbf and 0 <= piece.binding < len(b2) else b2.index(min(b2))
        sol, guards = solve_on_active_set(L1, b1, L2, b2[j], self.params.m, piece.active)
        if cbf:  # the binding row stays the least
            guards += tuple(b - b2[j] for i, b in enumerate(b2) if i != j)
            active = (piece.active & ACTIVE_CLF) | (ACTIVE_CBF_BIT << j)
        else:  # every CBF row must hold: the guard of the least one
            lam1 = sol.multipliers[0]
            g12 = float(np.asarray(L1) @ np.asarray(L2))
            guards = guards[:1] + tuple(b + lam1 * g12 for b in b2)
            active = piece.active
        return sol, active, guards

    def saturate(self, u1: float, u2: float) -> tuple[float, float]:
        """u clipped to the input limits |u_i| <= u_i_max (where set)."""
        p = self.params
        if p.u1_max > 0.0:
            u1 = min(p.u1_max, max(-p.u1_max, u1))
        if p.u2_max > 0.0:
            u2 = min(p.u2_max, max(-p.u2_max, u2))
        return u1, u2

    def cbf_bounds(self, cbfs: list[dict[str, float]]) -> list[float]:
        """b2_i = -(Lf2 B_i - alpha_B(1/B_i)) of every obstacle's CBF row (eq. QP1); the
        rows share the normal L2 = Lg2 B (``multi_qp``). Barrier 1: the rows divided by
        their fades, which share the normal Lg2 E (``fade_terms``)."""
        if self.barrier:
            return [c["b2"] for c in cbfs]
        return [-(c["Lf2_B"] - c["alpha_B_term"]) for c in cbfs]

    def solve_multi(
        self, k: dict[str, float], cbfs: list[dict[str, float]], state: Sequence[float]
    ) -> tuple[MultiSolution, float, bool]:
        """The QP of several obstacles and limits (``multi_qp``), with the sampled-data
        margin on every CBF row when ``margin_hold > 0`` (as ``solve_qp_with_margin``;
        the limits cap the input bound U). Returns (solution, max nu_B, certified)."""
        L1, b1, L2, _ = self.qp_data(k)
        p, rho_r = self.params, k["rho_r"]
        box = box_bounds(rho_r, p.u1_max, p.u2_max)
        plain = solve_multi(L1, b1, L2, self.cbf_bounds(cbfs), p.m, box, self._limited)
        if self.margin_hold == 0.0:
            return plain, 0.0, True
        x, y, _, v, omega = (float(s) for s in state)
        limits = (p.u1_max, p.u2_max)
        U = [abs(rho_r * plain.u_bar[0]), abs(plain.u_bar[1])]
        for _ in range(MARGIN_ITERATIONS):
            U = [min(U[i], limits[i]) if limits[i] > 0.0 else U[i] for i in range(2)]
            bounds, nus = [], []
            for coefficients, cbf in zip(p.obstacles, cbfs, strict=True):
                margin = _kernel.obstacle_margin_fade if self.barrier else _kernel.obstacle_margin
                h_lo, B_hi, nu = margin(
                    x,
                    y,
                    v,
                    omega,
                    U[0],
                    U[1],
                    self.margin_hold,
                    *coefficients,
                    self._kernel_params,
                )
                if self.barrier:  # the faded row, divided by its fade
                    bounds.append((p.alpha_B / B_hi - nu - cbf["Lf2_B"]) / cbf["fade"])
                else:
                    bounds.append(p.alpha_B / B_hi - nu - cbf["Lf2_B"])
                nus.append(float(nu))
                if not h_lo > 0.0 or (not L2.any() and bounds[-1] < 0.0):
                    return plain, 0.0, False
            sol = solve_multi(L1, b1, L2, bounds, p.m, box, self._limited)
            if not sol.feasible:
                return plain, 0.0, False
            u = (abs(rho_r * sol.u_bar[0]), abs(sol.u_bar[1]))
            if all(u[i] <= U[i] * (1 + MARGIN_CERTIFY_RTOL) for i in range(2)):
                return sol, max(nus), True
            U = [MARGIN_GROWTH * max(U[i], u[i]) for i in range(2)]
        return plain, 0.0, False

    def qp_data(self, k: dict[str, float]) -> tuple[np.ndarray, float, np.ndarray, float]:
        """(L1, b1, L2, b2) of the gamma-m QP (eq. QP1) from kernel outputs."""
        L1 = np.array([k["Lg1_calV_1"], k["Lg1_calV_2"]])
        b1 = -gamma_f(k["Lf1_calV"] + k["alpha_clf"], self.params.gamma)
        L2 = np.array([k["Lg2_B_1"], k["Lg2_B_2"]])
        b2 = -(k["Lf2_B"] - k["alpha_B_term"])
        return L1, b1, L2, b2

    def solve_qp(self, k: dict[str, float]) -> QPSolution:
        L1, b1, L2, b2 = self.qp_data(k)
        return SOLVERS[self.solver](L1, b1, L2, b2, self.params.m)

    def solve_qp_with_margin(
        self, k: dict[str, float], state: Sequence[float], plain: QPSolution
    ) -> tuple[QPSolution, float, bool]:
        """The QP with the sampled-data margin (docs/theory.md, section 5).

        The CBF constraint becomes Lf2 B + Lg2 B u_bar <= alpha_B / B_hi - nu_B, with
        h_lo, B_hi, nu_B bounds over the hold interval for inputs |u_i| <= U_i. U starts
        at |u| of the plain QP and grows until the solution satisfies its own bound
        (certified). Returns (solution, nu_B, certified); if the margin cannot be met
        (h_lo <= 0, no control authority, or no certified bound in MARGIN_ITERATIONS),
        the plain QP's solution with certified = False (the documented fallback).
        """
        L1, b1, L2, b2 = self.qp_data(k)
        x, y, _, v, omega = (float(s) for s in state)
        rho_r, m = k["rho_r"], self.params.m
        U = [abs(rho_r * plain.u_bar[0]), abs(plain.u_bar[1])]
        for _ in range(MARGIN_ITERATIONS):
            h_lo, B_hi, nu = _kernel.margin(
                x, y, v, omega, U[0], U[1], self.margin_hold, self._kernel_params
            )
            if not h_lo > 0.0:
                break
            b2_margin = self.params.alpha_B / B_hi - nu - k["Lf2_B"]
            if not L2.any() and b2_margin < 0.0:
                break
            sol = SOLVERS[self.solver](L1, b1, L2, b2_margin, m)
            u = (abs(rho_r * sol.u_bar[0]), abs(sol.u_bar[1]))
            if all(u[i] <= U[i] * (1 + MARGIN_CERTIFY_RTOL) for i in range(2)):
                return sol, float(nu), True
            U = [MARGIN_GROWTH * max(U[i], u[i]) for i in range(2)]
        return plain, 0.0, False


def parking_weight(rho: float, rho_min: float) -> float:
    """Weight of the control law against braking near the origin (docs/theory.md, sec. 4).

    1 for rho >= 2 rho_min, 0 for rho <= rho_min, linear in between: inside rho_min the
    polar coordinates carry no information and the controller only brakes.
    """
    return min(1.0, max(0.0, rho / rho_min - 1.0))


def pmn_u_bar(k: dict[str, float]) -> np.ndarray:
    """Pointwise min-norm u_bar for calV (Freeman & Kokotovic).

    The smallest |u_bar| with Lf1 calV + alpha + Lg1 calV u_bar <= 0:
    u_bar = -a Lg1^T / |Lg1|^2 if a = Lf1 calV + alpha > 0, else 0. Where Lg1 calV = 0
    (z = omega_tilde = 0) a = (mu - eps) LfV/(V+1) <= 0, so u_bar = 0 there.
    """
    a = k["Lf1_calV"] + k["alpha_clf"]
    L1 = np.array([k["Lg1_calV_1"], k["Lg1_calV_2"]])
    n2 = float(L1 @ L1)
    if a <= 0.0 or n2 == 0.0:
        return np.zeros(2)
    return -a * L1 / n2


def pmn_on_piece(k: dict[str, float], active: int) -> tuple[np.ndarray, tuple[float, ...]]:
    """u_bar of one piece of the PMN law and its guard (``Controller.on_piece``): on,
    u_bar = -a Lg1^T / |Lg1|^2 for any sign of a (0 where Lg1 = 0), guard a; off, u_bar =
    0, guard -a (a = Lf1 calV + alpha)."""
    a = k["Lf1_calV"] + k["alpha_clf"]
    if not active:
        return np.zeros(2), (-a,)
    L1 = np.array([k["Lg1_calV_1"], k["Lg1_calV_2"]])
    n2 = float(L1 @ L1)
    return (np.zeros(2) if n2 == 0.0 else -a * L1 / n2), (a,)
