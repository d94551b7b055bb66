"""Continuous-time reference of the closed loop: plant and controller evaluated continuously.

The plant x' = v cos theta, y' = v sin theta, theta' = omega, v' = u1, omega' = u2 is
integrated with u = controller(state) evaluated at every right-hand-side call (no
sampling, no delay), by scipy's ``solve_ivp`` (DOP853). The nominal and PMN laws are
smooth along trajectories; the QP law is only Lipschitz where the active set switches,
which costs step rejections but not accuracy (docs/examples.md, "accuracy").

Pieces: the PMN and the closed-form QP are continuous, but their slope jumps where the
PMN switches on (a = Lf1 calV + alpha = 0) or the QP's active set changes, by a factor
~1/|Lg1 calV| that grows without bound as the tracking error (z, omega_tilde) goes to 0.
Near the goal, in the blend into braking, the braking pushes the state across the switch
again and again; an implicit method whose Newton iterations straddle such a kink cuts its
steps to 1e-11 s and stalls (docs/theory.md, section 4). So the law is integrated one
smooth piece at a time (``Controller.on_piece``: the piece's formula, continued beyond
it): the piece in force is frozen for a segment, its guards are terminal events, and at
the first zero crossing of a guard (``_first_crossing``) the next piece is the law's just
beyond it (``_next_piece``). The law is continuous across the boundaries of its pieces,
so this is its classical solution (no sliding); frozen pieces take steps of at most
PIECE_MAX_STEP. ``pieces = False`` integrates the law as it is. Where the integrator fails
or stalls (STALL_STEP) the run goes on from its last accepted state the other way (the
law itself, or its pieces), at most MAX_TOGGLES times (``solver["toggles"]``).

Events: h(x, y) = 0 (downwards) gives the exact first violation time and rho = 0.01
(downwards) the exact settling time. The solution is returned on a uniform output grid
(``dt_out``, default 1 ms) with the control and the controller's diagnostics evaluated
at the grid points.

Stiffness: where the QP holds the robot in front of an obstacle (both constraints active,
v -> 0) the closed loop turns stiff (a fast eigenvalue growing like -1/v^2, -1.7e5 1/s at
v = 2e-3 m/s) and the explicit method inches along at its stability limit. When the mean
of its last ``STIFF_WINDOW`` accepted steps is below ``STIFF_STEP`` the run continues with
Radau at the same tolerances (docs/examples.md, "Accuracy").

At rest at the goal (optional, ``rest``): once rho + |v| / k_z <= rho_min, with the
remedy's target at the goal and no input limit acting on the braking (k_z |v| <= u1_max,
k_omega |omega| <= u2_max where set), the closed loop is pure braking u = (-k_z v,
-k_omega omega) for good: the robot cannot travel further than |v| / k_z, so it never
leaves the ball rho <= rho_min where the parking weight is 0 (docs/theory.md, section 4).
From there the solution is known in closed form, v = v0 e^(-k_z s), omega = omega0
e^(-k_omega s), theta = theta0 + omega0 (1 - e^(-k_omega s)) / k_omega, and (x, y) its
integral (trapezoidal rule on a 0.1 ms grid). With ``rest`` the integration ends at that
event and the tail is filled in (``solver["t_rest"]``): the crawl through the blend into
braking costs the integrator minutes in some random runs, and the tail is exact. The run
never ends on rho alone: a robot that still turns at the goal turns on in the tail (its
heading settles where braking leaves it), so the metrics see it. The benchmarks use it,
the examples and studies do not.

Budgets: a run stops after ``max_wall`` seconds of wall-clock time or ``max_nfev``
right-hand-side evaluations and returns what it has, marked ``complete = False``.
"""

from __future__ import annotations

import math
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import scipy.integrate
import scipy.optimize
from scipy.integrate import OdeSolver, solve_ivp

from cosim.experiments.metrics import RHO_SETTLE, summarize
from cosim.experiments.scenarios import Scenario
from fmu_controller.controllers import Controller, Piece
from fmu_controller.detour import DWELL, GOAL, N_GUARDS, Supervisor, Target
from fmu_controller.polar import polar_coordinates
from fmu_controller.vocabulary import STATE_NAMES

RTOL = 1e-10
ATOL = 1e-10
METHOD = "DOP853"
DT_OUT = 1e-3
#: Below this rho the closed loop is stiff; the reference switches to Radau.
RHO_STIFF = 1e-4
#: An explicit method whose last STIFF_WINDOW accepted steps average below STIFF_STEP (s)
#: is at its stability limit: the reference switches to Radau.
STIFF_WINDOW = 300
STIFF_STEP = 4e-4
#: An implicit method whose last STIFF_WINDOW accepted steps average below STALL_STEP (s)
#: has stalled on the law (docs/theory.md, section 4): the reference toggles between the
#: pieces of the law and the law itself, at most MAX_TOGGLES times.
STALL_STEP = 1e-9
MAX_TOGGLES = 8
#: Default budgets of one reference run: wall-clock seconds and right-hand-side evaluations.
MAX_WALL = 60.0
MAX_NFEV = 5_000_000
#: The explicit methods of solve_ivp (checked for stiffness).
EXPLICIT = ("RK23", "RK45", "DOP853")
#: Steps (s) along the old piece's flow at which the next piece is looked for, after a
#: guard of the piece in force crossed zero (``_next_piece``).
PIECE_LOOKAHEAD = (1e-9, 1e-7, 1e-5)
#: A piece switch within PIECE_STALL (relative to t) of the last one makes no progress;
#: after PIECE_STALL_EVENTS of them in a row the run goes on with the law itself.
PIECE_STALL = 1e-12
PIECE_STALL_EVENTS = 20
#: Largest step (s) while a piece is frozen (the error estimate cannot see the next
#: piece; a piece whose input is 0 would otherwise take steps of seconds), and samples
#: of the step that ends with a guard's event scanned for an earlier crossing.
PIECE_MAX_STEP = 1e-2
PIECE_SCAN = 32
#: Seconds between the progress lines of a reference run with ``progress``.
LOG_INTERVAL = 10.0
DIAGNOSTICS = (
    "rho",
    "phi",
    "alpha",
    "B",
    "V",
    "active_set",
    "delta1",
    "delta2",
    "feasible",
    "cbf_slack",
    "detour",
    "target_x",
    "target_y",
)


class SimulationError(RuntimeError):
    """The closed loop could not be integrated (controller raised, non-finite state...)."""


@dataclass(frozen=True)
class ReferenceResult:
    """Continuous-time closed-loop solution on a uniform grid.

    Attributes
    ----------
    scenario : Scenario
        The scenario that was run (with its stop time).
    t : ndarray, shape (n,)
    states : ndarray, shape (n, 5)
        (x, y, theta, v, omega).
    u : ndarray, shape (n, 2)
        (u1, u2) = controller(state) at the grid points.
    h : ndarray, shape (n,)
    diagnostics : dict of str to ndarray, shape (n,)
        ``DIAGNOSTICS``: rho, phi, alpha (polar coordinates, alpha wrapped to (-pi, pi]),
        B (as the controller reports it; meaningless where h <= 0), V (the CLF calV),
        active_set (QP: 0 none, 1 CLF, 2 CBF, 3 both; 0 for nominal/PMN), delta1, delta2
        (QP relaxation).
    t_events : dict of str to tuple of float
        ``"h_zero"``: times where h crosses 0 downwards; ``"rho_settle"``: times where
        rho crosses RHO_SETTLE downwards.
    solver : dict
        method, rtol, atol, nfev, status, message, wall_time (s), t_stiff (where the
        explicit method handed over to Radau because of stiffness, else None).
    complete : bool
        False if a budget stopped the run before the stop time (the arrays end there).
    stopped : str or None
        Why the run stopped early (one line), None if complete.
    """

    scenario: Scenario
    t: np.ndarray
    states: np.ndarray
    u: np.ndarray
    h: np.ndarray
    diagnostics: dict[str, np.ndarray]
    t_events: dict[str, tuple[float, ...]]
    solver: dict[str, Any] = field(default_factory=dict)
    complete: bool = True
    stopped: str | None = None

    def summary(self) -> dict[str, Any]:
        """``metrics.summarize`` with the crossing times taken from the exact events.

        A violation detected by the event between two grid points also counts.
        """
        out = summarize(self.t, self.states, self.u, self.h, V=self.diagnostics["V"])
        if self.t_events["h_zero"]:
            out["violated"] = True
            out["t_violation"] = self.t_events["h_zero"][0]
        if self.t_events["rho_settle"] and float(np.hypot(*self.states[0, :2])) >= RHO_SETTLE:
            out["t_rho_001"] = self.t_events["rho_settle"][0]
        out.update(
            scenario=self.scenario.name,
            controller=self.scenario.controller,
            eps=self.scenario.params.eps,
            rtol=self.solver.get("rtol"),
            atol=self.solver.get("atol"),
            nfev=self.solver.get("nfev"),
            complete=self.complete,
            stopped=self.stopped,
        )
        return out


class _Law:
    """The controller on the piece of its law in force (``Controller.on_piece``; None:
    the law itself), one evaluation per state shared by the right-hand side and the
    piece's guard events; ``target()`` is the deadlock remedy's target in force."""

    def __init__(self, controller: Controller, target: Callable[[], Target] | None = None):
        self.controller = controller
        self.target = target or (lambda: GOAL)
        self.piece: Piece | None = None
        self._key: Any = None
        self._value: tuple[Any, tuple[float, ...]] = (None, ())

    def __call__(self, s: np.ndarray) -> tuple[Any, tuple[float, ...]]:
        target = self.target()
        key = (np.asarray(s, dtype=float).tobytes(), target, self.piece)
        if key != self._key:
            if self.piece is None:
                value = (self.controller(s, target), ())
            else:
                value = self.controller.on_piece(s, target, self.piece)
            self._key, self._value = key, value
        return self._value


def _checked(controller: Controller, t: float, s: np.ndarray, evaluate: Callable, *args) -> Any:
    """``evaluate(*args)``, its ValueError (non-finite state, infeasible QP) as a
    SimulationError naming the controller, the time and the state s."""
    try:
        return evaluate(*args)
    except ValueError as exc:
        raise SimulationError(
            f"controller {controller.mode!r} failed at t = {t:.9g} s, "
            f"state = {np.array2string(np.asarray(s), precision=6)}: {exc}"
        ) from exc


def closed_loop_rhs(
    controller: Controller, target: Callable[[], Target] | None = None, law: _Law | None = None
):
    """f(t, state) of the continuous closed loop, raising SimulationError on failure;
    ``target()`` is the deadlock remedy's target in force (None: the goal); ``law`` the
    controller on a piece of its law (default: the law itself)."""
    law = law or _Law(controller, target)

    def rhs(t: float, s: np.ndarray) -> list[float]:
        out = _checked(controller, t, s, law, s)[0]
        if not (math.isfinite(out.u1) and math.isfinite(out.u2)):
            raise SimulationError(
                f"controller {controller.mode!r} returned a non-finite input "
                f"({out.u1}, {out.u2}) at t = {t:.9g} s"
            )
        return [s[3] * math.cos(s[2]), s[3] * math.sin(s[2]), s[4], out.u1, out.u2]

    return rhs


def output_grid(stop_time: float, dt_out: float = DT_OUT) -> np.ndarray:
    """Uniform grid 0, dt_out, ..., ending exactly at stop_time."""
    n = max(1, round(stop_time / dt_out))
    return np.linspace(0.0, stop_time, n + 1)


def evaluate_along(
    controller: Controller, states: np.ndarray, targets: Sequence[Target] | None = None
) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """(u, h, diagnostics) of the controller at each row of ``states`` (n, 5), with the
    remedy's target of each row (``targets``, default the goal)."""
    cols = np.empty((states.shape[0], 13))
    for i, s in enumerate(states):
        o = controller(s) if targets is None else controller(s, targets[i])
        cols[i] = (
            o.u1,
            o.u2,
            o.h,
            o.B,
            o.V,
            o.delta1,
            o.delta2,
            o.active_set,
            o.feasible,
            o.cbf_slack,
            o.detour,
            o.target_x,
            o.target_y,
        )
    rho, phi, alpha = polar_coordinates(states[:, 0], states[:, 1], states[:, 2])
    diagnostics = {"rho": rho, "phi": phi, "alpha": alpha}
    diagnostics.update(zip(("B", "V", "delta1", "delta2"), cols[:, 3:7].T.copy(), strict=True))
    diagnostics["active_set"] = cols[:, 7].astype(int)
    diagnostics["feasible"] = cols[:, 8].astype(bool)
    diagnostics["cbf_slack"] = cols[:, 9].copy()
    diagnostics["detour"] = cols[:, 10].astype(bool)
    diagnostics["target_x"] = cols[:, 11].copy()
    diagnostics["target_y"] = cols[:, 12].copy()
    return cols[:, :2].copy(), cols[:, 2].copy(), diagnostics


class _Watch:
    """Budgets and stiffness of one reference run, checked before every solver step.

    ``solver(method)`` is the solve_ivp method class whose steps it watches; a step it
    refuses ends solve_ivp with status -1 and ``reason`` set (``STIFF`` or a budget).
    """

    STIFF = "stiff"
    STALL = "stalled"

    def __init__(
        self,
        max_wall: float | None,
        max_nfev: int | None,
        stop_time: float,
        progress: bool,
        stall: bool = False,
    ):
        self.start = self.logged = time.perf_counter()
        self.progress = progress
        self.max_wall, self.max_nfev, self.stop_time = max_wall, max_nfev, stop_time
        self.nfev_done = 0  # right-hand sides of the finished phases
        self.reason: str | None = None
        self.t, self.y = 0.0, np.empty(0)  # the last accepted state
        self.starts: deque[float] = deque()  # step start times
        self.explicit = False
        self.stall = stall  # watch the implicit method for stalling (STALL)

    def solver(self, method: str) -> type[OdeSolver]:
        base = getattr(scipy.integrate, method)
        self.reason = None
        self.starts = deque(maxlen=STIFF_WINDOW + 1)
        self.explicit = method in EXPLICIT
        watch = self

        class Watched(base):
            def _step_impl(self):
                reason = watch.check(self)
                return (False, reason) if reason is not None else super()._step_impl()

        return Watched

    def check(self, solver: OdeSolver) -> str | None:
        """None to take the next step, else why not."""
        self.t, self.y = solver.t, solver.y.copy()
        nfev = self.nfev_done + solver.nfev
        where = f"at t = {solver.t:.6g} s of {self.stop_time:g} s ({nfev} right-hand sides)"
        now = time.perf_counter()
        if self.progress and now - self.logged >= LOG_INTERVAL:
            self.logged = now
            print(f"reference: {where}, {now - self.start:.0f} s elapsed", file=sys.stderr)
        if self.max_wall is not None and now - self.start > self.max_wall:
            self.reason = f"wall-clock budget of {self.max_wall:g} s exhausted {where}"
        elif self.max_nfev is not None and nfev > self.max_nfev:
            self.reason = f"budget of {self.max_nfev} right-hand sides exhausted {where}"
        else:
            self.starts.append(solver.t)
            full = len(self.starts) > STIFF_WINDOW
            span = self.starts[-1] - self.starts[0]
            if full and self.explicit and span < STIFF_WINDOW * STIFF_STEP:
                self.reason = self.STIFF
            elif full and self.stall and not self.explicit and span < STIFF_WINDOW * STALL_STEP:
                self.reason = self.STALL
        return self.reason


def simulate_reference(
    scenario: Scenario,
    *,
    stop_time: float | None = None,
    rtol: float = RTOL,
    atol: float = ATOL,
    method: str = METHOD,
    dt_out: float = DT_OUT,
    max_wall: float | None = MAX_WALL,
    max_nfev: int | None = MAX_NFEV,
    progress: bool = False,
    rest: bool = False,
    pieces: bool = True,
) -> ReferenceResult:
    """Integrate the continuous closed loop of a scenario.

    Parameters
    ----------
    scenario : Scenario
        Initial state, parameters and controller (its sampling settings are ignored).
    stop_time : float, optional
        Overrides ``scenario.stop_time``.
    rtol, atol : float
        Tolerances of solve_ivp (see docs/examples.md for the accuracy they give).
    method : str
        solve_ivp method (a name of ``scipy.integrate``'s solver classes).
    dt_out : float
        Output grid spacing (s).
    max_wall : float or None
        Wall-clock budget (s); None: unbounded.
    max_nfev : int or None
        Budget of right-hand-side evaluations; None: unbounded.
    progress : bool
        A line on stderr every LOG_INTERVAL seconds (simulated time reached, evaluations).
    rest : bool
        End the integration where the closed loop is pure braking for good and fill in
        the closed-form tail to the stop time (module docstring); False: integrate to
        the stop time.
    pieces : bool
        Integrate the law one smooth piece at a time, switching at the zero crossings of
        the piece's guards (module docstring); False: the law as it is.

    Returns
    -------
    ReferenceResult
        Up to the stop time, or up to where a budget stopped it (``complete`` False,
        ``stopped`` says why).

    Raises
    ------
    SimulationError
        If the controller raises (e.g. non-finite state), the integrator fails or a
        budget is exhausted before the first step.
    """
    if stop_time is not None:
        scenario = scenario.replace(stop_time=stop_time)
    params = scenario.params
    controller = Controller.of(scenario.settings.continuous())
    supervisor = controller.supervisor

    def h_zero(t: float, s: np.ndarray) -> float:
        return float(params.h(s[0], s[1]))

    def rho_settle(t: float, s: np.ndarray) -> float:
        return math.hypot(s[0], s[1]) - RHO_SETTLE

    for event in (h_zero, rho_settle):
        event.direction = -1
        event.terminal = False

    def rho_stiff(t: float, s: np.ndarray) -> float:
        return math.hypot(s[0], s[1]) - RHO_STIFF

    rho_stiff.direction = -1
    rho_stiff.terminal = True

    def at_rest(t: float, s: np.ndarray) -> float:
        if switches[-1][1].detour:
            return 1.0
        return rest_distance(params, s)

    at_rest.direction = -1
    at_rest.terminal = True
    resting = [at_rest] if rest else []
    t_rest = None
    grid = output_grid(scenario.stop_time, dt_out)
    t0, y0 = 0.0, np.asarray(scenario.initial_state, dtype=float)
    target = GOAL if supervisor is None else supervisor.advance(GOAL, y0, 0.0)
    switches = [(0.0, target)]  # the remedy's target from each time on
    law = _Law(controller, None if supervisor is None else lambda: switches[-1][1])
    law.piece = _checked(controller, 0.0, y0, controller.piece, y0, target) if pieces else None
    rhs = closed_loop_rhs(controller, law=law)
    guard_events = [] if supervisor is None else _guard_events(supervisor, switches)
    piece_switches, stalled, pieces_off = 0, 0, None
    watch = _Watch(max_wall, max_nfev, scenario.stop_time, progress, stall=pieces)
    toggles: list[tuple[float, str]] = []
    ts, ys, events, methods = [], [], ([], []), [method]
    t_stiff, stopped = None, None
    # With ``method`` until rho < RHO_STIFF, where the polar law (rates ~ v / rho) turns
    # stiff, as does the creep in front of an obstacle (module docstring); then Radau
    # (docs/examples.md, "accuracy"). The remedy's switches (``fmu_controller.detour``)
    # end a segment at the event of their guard, or at the end of the dwell time.
    while True:
        phase_method = methods[-1]
        base = [h_zero, rho_settle] + ([rho_stiff] if phase_method == method else []) + resting
        t_end, guards = scenario.stop_time, []
        if supervisor is not None:
            dwell_end = switches[-1][1].since + DWELL
            if t0 < dwell_end:
                t_end = min(t_end, dwell_end)
            else:
                guards = guard_events
        n_piece = len(_checked(controller, t0, y0, law, y0)[1])
        piece_events = _piece_events(law, n_piece) if law.piece is not None else []
        t_eval = grid[(grid >= t0) & (grid <= t_end)]
        extra = t_end < scenario.stop_time and (t_eval.size == 0 or t_eval[-1] < t_end)
        if extra:  # the end of a dwell time between grid points: its state, not kept
            t_eval = np.append(t_eval, t_end)
        sol = solve_ivp(
            rhs,
            (t0, t_end),
            y0,
            method=watch.solver(phase_method),
            t_eval=t_eval,
            events=base + guards + piece_events,
            rtol=rtol,
            atol=atol,
            dense_output=bool(piece_events),
            max_step=PIECE_MAX_STEP if piece_events else np.inf,
        )
        watch.nfev_done += int(sol.nfev)
        y_end = sol.y[:, -1] if np.size(sol.y) else y0
        if extra and sol.status == 0:
            sol.t, sol.y = sol.t[:-1], sol.y[:, :-1]
        failed = sol.status < 0 and watch.reason is None
        toggle = (failed or watch.reason == _Watch.STALL) and pieces and len(toggles) < MAX_TOGGLES
        if toggle:  # the other way: the law itself, or its pieces where it has them
            other = None if law.piece is not None else controller.piece(watch.y, switches[-1][1])
            toggle = law.piece is not None or other is not None
        if failed and not toggle:
            raise SimulationError(
                f"{scenario.name}/{scenario.controller}: integration failed at "
                f"t = {watch.t if watch.t else t0:.9g} s: {sol.message}"
            )
        ts.append(np.asarray(sol.t, dtype=float))
        ys.append(np.asarray(sol.y, dtype=float).reshape(len(STATE_NAMES), -1))
        for i in range(2):
            events[i].extend(float(x) for x in sol.t_events[i])
        if toggle:  # stalled or failed: on from the last accepted state the other way
            t0, y0 = watch.t, watch.y
            law.piece = other
            toggles.append((t0, "law" if other is None else "pieces"))
            continue
        if watch.reason == _Watch.STALL:
            stopped = f"stalled at t = {watch.t:.6g} s after {len(toggles)} toggles"
            break
        if sol.status == 0:  # reached t_end
            if t_end >= scenario.stop_time:
                break
            t0, y0 = t_end, y_end
            new = supervisor.advance(switches[-1][1], y0, t0)
            if new is not switches[-1][1]:
                switches.append((t0, new))
                law.piece = controller.piece(y0, new) if law.piece is not None else None
            continue
        if watch.reason == _Watch.STIFF:
            t0, y0 = watch.t, watch.y
            t_stiff = t0
            methods.append("Radau")
            continue
        if watch.reason is not None:
            stopped = watch.reason
            break
        if resting and sol.t_events[len(base) - 1].size:  # braking for good: the tail
            t_rest = float(sol.t_events[len(base) - 1][0])
            tail_t = grid[grid > t_rest]
            ts.append(tail_t)
            ys.append(braking_tail(params, sol.y_events[len(base) - 1][0], tail_t - t_rest))
            break
        fired = [i for i in range(len(base), len(base) + len(guards)) if sol.t_events[i].size]
        if fired:  # a guard of the remedy: switch at its event
            k = fired[0]
            t0, y0 = float(sol.t_events[k][0]), sol.y_events[k][0]
            new = supervisor.transition(switches[-1][1], y0, k - len(base))
            switches.append((t0, replace(new, since=t0)))
            law.piece = controller.piece(y0, switches[-1][1]) if law.piece is not None else None
            continue
        first = len(base) + len(guards)
        fired = [i for i in range(first, first + len(piece_events)) if sol.t_events[i].size]
        if fired:  # a guard of the law's piece: the next piece from the event on
            k = fired[0]
            t_event, y0 = _first_crossing(sol, law, t0, float(sol.t_events[k][0]))
            if t_event < float(sol.t_events[k][0]):  # an earlier root: drop what follows it
                keep_t = ts[-1] <= t_event
                ts[-1], ys[-1] = ts[-1][keep_t], ys[-1][:, keep_t]
            stalled = stalled + 1 if t_event - t0 <= PIECE_STALL * max(1.0, t0) else 0
            t0 = t_event
            piece_switches += 1
            law.piece = _checked(controller, t0, y0, _next_piece, law, rhs, t0, y0)
            if stalled >= PIECE_STALL_EVENTS:  # no progress between switches: the law itself
                law.piece, pieces_off = None, t0
            continue
        t0, y0 = float(sol.t_events[2][0]), sol.y_events[2][0]  # rho_stiff
        methods.append("Radau")
    wall = time.perf_counter() - watch.start
    t_all = np.concatenate(ts)
    if not t_all.size:
        raise SimulationError(f"{scenario.name}/{scenario.controller}: {stopped}")
    keep = np.concatenate([[True], np.diff(t_all) > 0])  # a grid point on the switch
    t_out, states = t_all[keep], np.concatenate(ys, axis=1)[:, keep].T.copy()
    targets = None if supervisor is None else _targets_at(t_out, switches)
    u, h, diagnostics = evaluate_along(controller, states, targets)
    names = list(dict.fromkeys(methods))
    return ReferenceResult(
        scenario=scenario,
        t=t_out,
        states=states,
        u=u,
        h=h,
        diagnostics=diagnostics,
        t_events={"h_zero": tuple(events[0]), "rho_settle": tuple(events[1])},
        solver={
            "method": "+".join(names),
            "rtol": rtol,
            "atol": atol,
            "nfev": watch.nfev_done,
            "status": 0 if stopped is None else -1,
            "message": "; ".join(names) if stopped is None else stopped,
            "wall_time": wall,
            "t_stiff": t_stiff,
            "t_rest": t_rest,
            "switches": len(switches) - 1,
            "piece_switches": piece_switches,
            "pieces_off": pieces_off,
            "toggles": toggles,
        },
        complete=stopped is None,
        stopped=stopped,
    )


def rest_distance(params: Any, s: Sequence[float]) -> float:
    """<= 0 where the closed loop is pure braking for good (module docstring): the largest
    of (rho + |v| / k_z - rho_min) / rho_min and, for each input limit set, the braking
    input's excess over it (k_z |v| - u1_max, k_omega |omega| - u2_max); continuous."""
    rho = math.hypot(s[0], s[1])
    out = (rho + abs(s[3]) / params.k_z - params.rho_min) / params.rho_min
    if params.u1_max > 0.0:
        out = max(out, params.k_z * abs(s[3]) - params.u1_max)
    if params.u2_max > 0.0:
        out = max(out, params.k_omega * abs(s[4]) - params.u2_max)
    return out


def braking_tail(params: Any, s0: Sequence[float], tau: np.ndarray) -> np.ndarray:
    """The closed-loop state (5, n) at times ``tau`` >= 0 after s0 under pure braking
    u = (-k_z v, -k_omega omega): v, omega, theta in closed form, (x, y) their integral by
    the trapezoidal rule on a grid of at most 1e-4 s (module docstring)."""
    x0, y0, th0, v0, w0 = (float(a) for a in s0)
    kz, kw = params.k_z, params.k_omega
    end = float(tau[-1]) if tau.size else 0.0
    fine = np.union1d(np.linspace(0.0, end, max(2, math.ceil(end / 1e-4) + 1)), tau)
    theta = th0 + w0 * (1.0 - np.exp(-kw * fine)) / kw
    v = v0 * np.exp(-kz * fine)
    x = x0 + scipy.integrate.cumulative_trapezoid(v * np.cos(theta), fine, initial=0.0)
    y = y0 + scipy.integrate.cumulative_trapezoid(v * np.sin(theta), fine, initial=0.0)
    at = np.searchsorted(fine, tau)
    return np.vstack([x[at], y[at], theta[at], v[at], w0 * np.exp(-kw * fine[at])])


def _piece_events(law: _Law, n: int) -> list:
    """solve_ivp event functions of the guards of the law's piece in force (terminal,
    falling: the piece ends where a guard reaches 0 from above)."""

    def make(k: int):
        def guard(t: float, s: np.ndarray) -> float:
            return law(s)[1][k]

        guard.terminal = True
        guard.direction = -1
        return guard

    return [make(k) for k in range(n)]


def _first_crossing(sol: Any, law: _Law, t0: float, t_event: float) -> tuple[float, np.ndarray]:
    """The first zero crossing of a guard of the piece in force within the solver step
    that ended with the event at ``t_event`` (solve_ivp finds a root of a sign change
    between two steps, not necessarily the first one): guards sampled at
    PIECE_SCAN points of the step's dense output, the first fall located by brentq."""
    steps = sol.sol.ts
    j = max(0, int(np.searchsorted(steps, t_event)) - 1)
    grid = np.linspace(max(t0, float(steps[j])), t_event, PIECE_SCAN + 1)
    g = np.array([law(sol.sol(t))[1] for t in grid])
    falls = np.argwhere((g[:-1] > 0.0) & (g[1:] <= 0.0))
    if falls.size and grid[falls[0][0] + 1] < t_event:
        i, k = (int(a) for a in falls[0])
        t = scipy.optimize.brentq(
            lambda tt: law(sol.sol(tt))[1][k], grid[i], grid[i + 1], xtol=1e-15, rtol=1e-15
        )
        return float(t), np.asarray(sol.sol(t), dtype=float)
    return t_event, np.asarray(sol.sol(t_event), dtype=float)


def _next_piece(law: _Law, rhs: Callable, t: float, y: np.ndarray) -> Piece | None:
    """The piece in force just after a guard of ``law.piece`` crossed zero at (t, y): the
    law's piece at y + dt f(y) along the flow of the old piece (which the new one meets
    continuously), for the first of PIECE_LOOKAHEAD that leaves the old piece; the law's
    piece at y if none does (a grazing crossing)."""
    controller, target = law.controller, law.target()
    f = np.asarray(rhs(t, y), dtype=float)
    for dt in PIECE_LOOKAHEAD:
        new = controller.piece(y + dt * f, target)
        if new != law.piece:
            return new
    return controller.piece(y, target)


def _guard_events(supervisor: Supervisor, switches: list[tuple[float, Target]]) -> list:
    """solve_ivp event functions of the remedy's guards for the current target (terminal,
    falling: a guard fires where it reaches 0 from above)."""

    last: dict[str, Any] = {"key": None, "values": ()}

    def values(s: np.ndarray) -> tuple[float, ...]:
        """All guards at s, computed once for the N_GUARDS event functions."""
        key = (id(switches[-1][1]), s.tobytes())
        if key != last["key"]:
            last["key"], last["values"] = key, supervisor.guards(switches[-1][1], s)
        return last["values"]

    def make(k: int):
        def guard(t: float, s: np.ndarray) -> float:
            return values(s)[k]

        guard.terminal = True
        guard.direction = -1
        return guard

    return [make(k) for k in range(N_GUARDS)]


def _targets_at(t: np.ndarray, switches: list[tuple[float, Target]]) -> list[Target]:
    """The target in force at each time of ``t`` (the last switch at or before it)."""
    times = np.array([s for s, _ in switches])
    idx = np.searchsorted(times, t, side="right") - 1
    return [switches[max(0, i)][1] for i in idx]


def tolerance_check(
    scenario: Scenario,
    *,
    rtol: float = RTOL,
    atol: float = ATOL,
    factor: float = 10.0,
    rho_floor: float = 1e-3,
) -> dict[str, Any]:
    """Compare a run at (rtol, atol) with one at ``factor`` times tighter tolerances.

    Near the origin the angles phi and alpha are ill-defined and theta, omega of the two
    runs drift apart once rho is below about 1e-6 (the controller's rho_min); the state
    differences are therefore also reported over the part of the run with
    rho >= ``rho_floor``.

    Returns
    -------
    dict
        ``max_diff``: max absolute difference per state component over the whole run;
        ``max_diff_away``: the same over the samples where rho >= rho_floor in both runs;
        ``max_pos_diff``: max |(x, y)| difference; ``min_h_diff``, ``t_rho_001_diff``
        (NaN if one run never settles), ``nfev`` and ``nfev_tight``.
    """
    a = simulate_reference(scenario, rtol=rtol, atol=atol)
    b = simulate_reference(scenario, rtol=rtol / factor, atol=atol / factor)
    sa, sb = a.summary(), b.summary()
    diff = np.abs(a.states - b.states)
    away = np.minimum(a.diagnostics["rho"], b.diagnostics["rho"]) >= rho_floor
    t_a, t_b = sa["t_rho_001"], sb["t_rho_001"]
    return {
        "max_diff": dict(zip(STATE_NAMES, diff.max(axis=0).tolist(), strict=True)),
        "max_diff_away": dict(zip(STATE_NAMES, diff[away].max(axis=0).tolist(), strict=True)),
        "max_pos_diff": float(np.max(np.hypot(diff[:, 0], diff[:, 1]))),
        "min_h_diff": abs(sa["min_h"] - sb["min_h"]),
        "t_rho_001_diff": abs(t_a - t_b) if t_a is not None and t_b is not None else math.nan,
        "nfev": a.solver["nfev"],
        "nfev_tight": b.solver["nfev"],
    }
