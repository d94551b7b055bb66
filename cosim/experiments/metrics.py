"""Summary metrics of one closed-loop run, from sampled arrays only.

The functions here know nothing about how the data was produced (continuous reference,
sampled-data co-simulation, measured logs): they take time, state, input and h samples.
Crossing times are interpolated linearly between the two samples that bracket them.

Thresholds (module constants, all overridable by keyword):

- ``RHO_CONVERGED = 1e-3`` m: ``converged`` means rho < 1e-3 at the last sample;
- ``RHO_SETTLE = 1e-2`` m: ``t_rho_001`` is the first time rho < 0.01;
- ``REST_SPEED = 5e-2`` (m/s and rad/s) and ``RHO_STUCK = 5e-2`` m:
  ``undesirable_equilibrium`` means the run ends at rest, |v| < 0.05 and |omega| < 0.05
  at the last sample, while rho >= 0.05, i.e. stuck (or creeping) away from the origin.
  The gamma-m QP can do this because it puts safety before stability (paper, after
  Proposition 5). A sampled QP in front of an obstacle chatters (|omega| ~ 0.2 rad/s
  while rho does not move), so this instantaneous test misses it; ``stuck`` does not.
- ``STUCK_WINDOW = 2`` s and ``STUCK_PROGRESS = 0.02``: ``stuck`` means no progress
  over the trailing window of ``STUCK_WINDOW`` seconds: the means of rho over its first
  and last quarters differ by less than ``STUCK_PROGRESS`` relative, calV (the CLF, if
  given) decreased by less than ``STUCK_PROGRESS`` relative between them, and rho >=
  ``RHO_STUCK`` in the last quarter. Window means, not speeds, so chattering inputs do not
  hide it; a run shorter than the window, or with non-finite values in it, is not stuck.
- ``DIVERGE_FACTOR = 2`` and ``DIVERGE_SPEED = 100`` (m/s and rad/s): a run ``diverged``
  (:func:`diverged`) if it did not complete (an error, or stopped by the divergence rule;
  a run stopped at its first violation is judged on what it simulated), its min h is
  non-finite, its final rho is non-finite or above ``DIVERGE_FACTOR`` times its initial
  rho, or it ends with |v| or |omega| above ``DIVERGE_SPEED`` (a blown-up loop that has
  not yet gone far). ``cosim.experiments.stopping`` derives the mid-run rule from the same
  two constants. A
  stabilizing controller that ends more than twice as far from the goal as it started has
  failed, whatever its min h: such a run (Example 2 with limits at Ts = 100 ms, d = 1:
  rho 6.8 m -> 19 m, min h 17) is not "the safest" cell of a map.
- The parking rule (``PARK_WINDOW = 1`` s, ``PARK_RHO = 1e-3`` m, ``THETA_PARKED = 0.1``
  rad, ``PARK_SPEED = 1e-2`` m/s, ``PARK_OMEGA = 1e-2`` rad/s, defined here once and
  recorded in every summary as ``park_window``, ``park_rho``, ``park_theta``, ``park_v``
  and ``park_omega``): a run is ``parked`` if at every sample of its last ``PARK_WINDOW``
  seconds rho <= ``PARK_RHO``, |theta| <= ``THETA_PARKED`` (theta wrapped to (-pi, pi]),
  |v| <= ``PARK_SPEED`` and |omega| <= ``PARK_OMEGA``: at the goal pose and at rest, not
  passing through it or spinning on it. A run shorter than the window is not parked.
  ``t_park`` is the first sample time from which the four conditions hold at every sample
  to the end (a sample time, not interpolated; None if the run is not parked);
  ``reached`` is ``converged`` (rho < ``RHO_CONVERGED`` at the last sample, whatever the
  heading and the speeds); ``final_theta`` is the last heading, wrapped.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fmu_controller.params import ControllerParams

RHO_CONVERGED = 1e-3
RHO_SETTLE = 1e-2
REST_SPEED = 5e-2
RHO_STUCK = 5e-2
STUCK_WINDOW = 2.0
STUCK_PROGRESS = 2e-2
DIVERGE_FACTOR = 2.0
DIVERGE_SPEED = 100.0
THETA_PARKED = 0.1
PARK_WINDOW = 1.0
PARK_RHO = RHO_CONVERGED
PARK_SPEED = 1e-2
PARK_OMEGA = 1e-2

SUMMARY_KEYS = (
    "min_h",
    "violated",
    "t_violation",
    "converged",
    "final_rho",
    "t_rho_001",
    "max_abs_u1",
    "max_abs_u2",
    "undesirable_equilibrium",
    "stuck",
    "initial_rho",
    "final_h",
    "final_v",
    "final_omega",
    "stop_time",
    "final_theta",
    "parked",
    "t_park",
    "reached",
    "park_window",
    "park_rho",
    "park_theta",
    "park_v",
    "park_omega",
)


def parking_rule() -> dict[str, float]:
    """The parking rule's thresholds as every summary records them (module docstring):
    window (s), rho (m), |theta| (rad), |v| (m/s), |omega| (rad/s)."""
    return {
        "park_window": PARK_WINDOW,
        "park_rho": PARK_RHO,
        "park_theta": THETA_PARKED,
        "park_v": PARK_SPEED,
        "park_omega": PARK_OMEGA,
    }


def wrap_angle(angle: ArrayLike) -> np.ndarray:
    """Angles wrapped to (-pi, pi] (pi stays pi, -pi becomes pi)."""
    a = np.asarray(angle, dtype=float)
    return a - 2.0 * math.pi * np.ceil((a - math.pi) / (2.0 * math.pi))


def park_time(
    t: ArrayLike,
    states: ArrayLike,
    *,
    window: float = PARK_WINDOW,
    rho_parked: float = PARK_RHO,
    theta_parked: float = THETA_PARKED,
    speed_parked: float = PARK_SPEED,
    omega_parked: float = PARK_OMEGA,
) -> float | None:
    """The parking rule (module docstring): the first sample time from which rho <=
    ``rho_parked``, |theta| <= ``theta_parked`` (theta wrapped to (-pi, pi]), |v| <=
    ``speed_parked`` and |omega| <= ``omega_parked`` hold at every sample to the end, if
    that time is at least ``window`` seconds before the last sample; else None (not
    parked).

    Parameters
    ----------
    t : array_like, shape (n,)
        Increasing sample times (s).
    states : array_like, shape (n, 5)
        (x, y, theta, v, omega) at the sample times.
    window, rho_parked, theta_parked, speed_parked, omega_parked : float
        Thresholds (module docstring).

    Returns
    -------
    float or None
    """
    t = np.asarray(t, dtype=float)
    s = np.asarray(states, dtype=float).reshape(-1, 5)
    ok = (
        (np.hypot(s[:, 0], s[:, 1]) <= rho_parked)
        & (np.abs(wrap_angle(s[:, 2])) <= theta_parked)
        & (np.abs(s[:, 3]) <= speed_parked)
        & (np.abs(s[:, 4]) <= omega_parked)
    )
    if t.size == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    since = float(t[0] if bad.size == 0 else t[bad[-1] + 1])
    return since if since <= t[-1] - window * (1.0 - 1e-9) else None


def first_crossing(t: ArrayLike, g: ArrayLike, level: float = 0.0) -> float | None:
    """First time at which the samples g reach ``level`` from above (g <= level).

    Linear interpolation between the last sample above and the first sample at or below
    the level; ``t[0]`` if the first sample is already at or below it.

    Parameters
    ----------
    t : array_like, shape (n,)
        Increasing sample times.
    g : array_like, shape (n,)
        Samples of the signal.
    level : float

    Returns
    -------
    float or None
        The crossing time, or None if g > level at every sample.
    """
    t = np.asarray(t, dtype=float)
    d = np.asarray(g, dtype=float) - level
    below = np.flatnonzero(~(d > 0.0))  # NaN counts as a crossing
    if below.size == 0:
        return None
    i = int(below[0])
    if i == 0:
        return float(t[0])
    d0, d1 = d[i - 1], d[i]
    if not np.isfinite(d1) or d0 == d1:
        return float(t[i])
    return float(t[i - 1] + (t[i] - t[i - 1]) * d0 / (d0 - d1))


def stuck(
    t: ArrayLike,
    rho: ArrayLike,
    V: ArrayLike | None = None,
    *,
    window: float = STUCK_WINDOW,
    progress: float = STUCK_PROGRESS,
    rho_stuck: float = RHO_STUCK,
) -> bool:
    """No progress towards the goal over the trailing ``window`` seconds (module docstring).

    Parameters
    ----------
    t : array_like, shape (n,)
        Increasing sample times (s).
    rho : array_like, shape (n,)
        Distance to the goal at the samples.
    V : array_like, shape (n,), optional
        The CLF calV at the samples; without it the test uses rho alone.
    window, progress, rho_stuck : float
        Window length (s), relative progress threshold, smallest rho that counts.

    Returns
    -------
    bool
        True if rho moved by less than ``progress`` relative and calV decreased by less
        than ``progress`` relative between the first and the last quarter of the window,
        with rho >= ``rho_stuck`` in the last quarter.
    """
    t = np.asarray(t, dtype=float)
    if t.size < 2 or t[-1] - t[0] < window:
        return False
    start = t[-1] - window
    first = (t >= start) & (t <= start + window / 4)
    last = t >= t[-1] - window / 4
    signals = [np.asarray(rho, dtype=float)] + ([] if V is None else [np.asarray(V, dtype=float)])
    means = [(float(np.mean(x[first])), float(np.mean(x[last]))) for x in signals]
    if not all(np.isfinite(m).all() for m in means):
        return False
    (rho_a, rho_b), *rest = means
    if rho_b < rho_stuck or abs(rho_a - rho_b) >= progress * rho_a:
        return False
    return all(va - vb < progress * abs(va) for va, vb in rest)


def diverged(
    row: dict[str, Any], factor: float = DIVERGE_FACTOR, speed: float = DIVERGE_SPEED
) -> bool:
    """A run that blew up or failed: not complete (an error, or ``stopped`` by the
    divergence rule; a run stopped at its first violation counts by its values), non-finite
    min h, a non-finite final rho or one above ``factor`` times the initial rho, or a final
    |v| or |omega| above ``speed``.

    Parameters
    ----------
    row : dict
        A summary (``summarize``) or sweep row; ``complete``, ``error``, ``stopped``,
        ``initial_rho``, ``final_v`` and ``final_omega`` are used where present.
    factor, speed : float

    Returns
    -------
    bool
    """
    if row.get("error") or row.get("stopped") == "diverged":
        return True
    if row.get("complete") is False and row.get("stopped") != "violation":
        return True
    values = [row.get("min_h"), row.get("final_rho")]
    if any(v is None or not math.isfinite(float(v)) for v in values):
        return True
    rho0 = row.get("initial_rho")
    if rho0 is not None and float(row["final_rho"]) > factor * float(rho0):
        return True
    ends = [row.get(k) for k in ("final_v", "final_omega")]
    return any(v is not None and not abs(float(v)) <= speed for v in ends)


def summarize(
    t: ArrayLike,
    states: ArrayLike,
    u: ArrayLike,
    h: ArrayLike | None = None,
    params: ControllerParams | None = None,
    *,
    V: ArrayLike | None = None,
    rho_converged: float = RHO_CONVERGED,
    rho_settle: float = RHO_SETTLE,
    rest_speed: float = REST_SPEED,
    rho_stuck: float = RHO_STUCK,
    theta_parked: float = THETA_PARKED,
) -> dict[str, Any]:
    """Safety and convergence summary of one run.

    Parameters
    ----------
    t : array_like, shape (n,)
        Increasing sample times (s).
    states : array_like, shape (n, 5)
        (x, y, theta, v, omega) at the sample times.
    u : array_like, shape (n, 2)
        (u1, u2) at the sample times.
    h : array_like, shape (n,), optional
        Safe-set function at the samples; computed from ``params`` if None.
    params : ControllerParams, optional
        Needed only when ``h`` is None.
    V : array_like, shape (n,), optional
        The CLF calV at the samples, for ``stuck`` (rho alone without it).
    rho_converged, rho_settle, rest_speed, rho_stuck, theta_parked : float
        Thresholds, see the module docstring.

    Returns
    -------
    dict
        JSON-serializable; keys ``SUMMARY_KEYS``: ``min_h``, ``violated`` (h <= 0 at
        some sample), ``t_violation`` (first h <= 0, interpolated, or None),
        ``converged`` (rho < rho_converged at the last sample), ``final_rho``,
        ``t_rho_001`` (first rho < rho_settle, interpolated, or None), ``max_abs_u1``,
        ``max_abs_u2``, ``undesirable_equilibrium``, ``stuck`` (:func:`stuck`),
        ``initial_rho``, ``final_h``, ``final_v``, ``final_omega``, ``stop_time`` (the
        last sample time), ``final_theta`` (wrapped to (-pi, pi]), ``parked`` and
        ``t_park`` (the parking rule, :func:`park_time`, with ``theta_parked``),
        ``reached`` (= ``converged``) and the parking rule's thresholds
        (:func:`parking_rule`).
    """
    t = np.asarray(t, dtype=float)
    states = np.asarray(states, dtype=float)
    u = np.asarray(u, dtype=float)
    n = t.shape[0]
    if t.ndim != 1 or n == 0 or states.shape != (n, 5) or u.shape != (n, 2):
        raise ValueError(
            f"expected t (n,), states (n, 5), u (n, 2); got {t.shape}, {states.shape}, {u.shape}"
        )
    if h is None:
        if params is None:
            raise ValueError("summarize needs h or params")
        h = params.h(states[:, 0], states[:, 1])
    h = np.asarray(h, dtype=float)
    if h.shape != (n,):
        raise ValueError(f"expected h of shape ({n},), got {h.shape}")
    if V is not None and np.shape(V) != (n,):
        raise ValueError(f"expected V of shape ({n},), got {np.shape(V)}")
    rho = np.hypot(states[:, 0], states[:, 1])
    t_violation = first_crossing(t, h, 0.0)
    final_rho = float(rho[-1])
    v_end, omega_end = float(states[-1, 3]), float(states[-1, 4])
    at_rest = abs(v_end) < rest_speed and abs(omega_end) < rest_speed
    final_theta = float(wrap_angle(states[-1, 2]))
    converged = bool(final_rho < rho_converged)
    t_park = park_time(t, states, theta_parked=theta_parked)
    return {
        "min_h": float(np.min(h)),
        "violated": t_violation is not None,
        "t_violation": t_violation,
        "converged": converged,
        "final_rho": final_rho,
        "t_rho_001": first_crossing(t, rho, rho_settle),
        "max_abs_u1": float(np.max(np.abs(u[:, 0]))),
        "max_abs_u2": float(np.max(np.abs(u[:, 1]))),
        "undesirable_equilibrium": bool(at_rest and final_rho >= rho_stuck),
        "stuck": stuck(t, rho, V, rho_stuck=rho_stuck),
        "initial_rho": float(rho[0]),
        "final_h": float(h[-1]),
        "final_v": v_end,
        "final_omega": omega_end,
        "stop_time": float(t[-1]),
        "final_theta": final_theta,
        "parked": t_park is not None,
        "t_park": t_park,
        "reached": converged,
        **parking_rule() | {"park_theta": theta_parked},
    }


class SummaryStream:
    """:func:`summarize` over a run that arrives block by block, in bounded memory.

    ``update`` takes consecutive blocks of rows (t, states, u, h as :func:`summarize`, no
    V); ``summary()`` returns what ``summarize`` returns on all the rows concatenated, bit
    for bit: minima, maxima and crossings are carried over the blocks (a crossing's
    interpolation uses the last row of the block before), and ``stuck`` is computed on
    the trailing ``STUCK_WINDOW`` seconds, kept as the rows come.
    """

    def __init__(
        self,
        *,
        rho_converged: float = RHO_CONVERGED,
        rho_settle: float = RHO_SETTLE,
        rest_speed: float = REST_SPEED,
        rho_stuck: float = RHO_STUCK,
        theta_parked: float = THETA_PARKED,
        window: float = STUCK_WINDOW,
    ) -> None:
        self.rho_converged, self.rho_settle = rho_converged, rho_settle
        self.rest_speed, self.rho_stuck, self.theta_parked = rest_speed, rho_stuck, theta_parked
        self.window = window
        self.rows = 0
        self.t0 = self.rho0 = math.nan
        self.min_h = self.max_u1 = self.max_u2 = None
        self.crossings: dict[str, float | None] = {"h": None, "rho": None}
        self.found = {"h": False, "rho": False}
        self.previous: tuple[float, float, float] | None = None  # t, h, rho of the last row
        self.last_bad = False  # the last row seen is not parked
        self.any_bad = False
        self.t_after_bad: float | None = None
        self.tail_t = np.empty(0)
        self.tail_rho = np.empty(0)
        self.last: tuple[float, ...] = ()

    def _crossing(self, key: str, t: np.ndarray, g: np.ndarray, level: float, prev: float) -> None:
        """``first_crossing`` carried over blocks (``prev``: g of the row before, or nan)."""
        if self.found[key]:
            return
        d = g - level
        below = np.flatnonzero(~(d > 0.0))
        if below.size == 0:
            return
        self.found[key] = True
        i = int(below[0])
        if i == 0 and self.rows == 0:
            self.crossings[key] = float(t[0])
            return
        if i == 0:
            assert self.previous is not None
            t0, d0 = self.previous[0], prev - level
        else:
            t0, d0 = t[i - 1], d[i - 1]
        d1 = d[i]
        if not np.isfinite(d1) or d0 == d1:
            self.crossings[key] = float(t[i])
        else:
            self.crossings[key] = float(t0 + (t[i] - t0) * d0 / (d0 - d1))

    def update(self, t: ArrayLike, states: ArrayLike, u: ArrayLike, h: ArrayLike) -> None:
        """The next rows: t (n,), states (n, 5), u (n, 2), h (n,)."""
        t = np.asarray(t, dtype=float)
        states = np.asarray(states, dtype=float)
        u = np.asarray(u, dtype=float)
        h = np.asarray(h, dtype=float)
        n = t.shape[0]
        if n == 0:
            return
        rho = np.hypot(states[:, 0], states[:, 1])
        if self.rows == 0:
            self.t0, self.rho0 = float(t[0]), float(rho[0])
        prev_h = self.previous[1] if self.previous else math.nan
        prev_rho = self.previous[2] if self.previous else math.nan
        self._crossing("h", t, h, 0.0, np.float64(prev_h))
        self._crossing("rho", t, rho, self.rho_settle, np.float64(prev_rho))
        block_min = np.min(h)
        self.min_h = block_min if self.min_h is None else np.minimum(self.min_h, block_min)
        m1, m2 = np.max(np.abs(u[:, 0])), np.max(np.abs(u[:, 1]))
        self.max_u1 = m1 if self.max_u1 is None else np.maximum(self.max_u1, m1)
        self.max_u2 = m2 if self.max_u2 is None else np.maximum(self.max_u2, m2)
        ok = (  # the parking rule of park_time
            (rho <= PARK_RHO)
            & (np.abs(wrap_angle(states[:, 2])) <= self.theta_parked)
            & (np.abs(states[:, 3]) <= PARK_SPEED)
            & (np.abs(states[:, 4]) <= PARK_OMEGA)
        )
        if self.last_bad:  # the row after the last bad one opens this block
            self.t_after_bad = float(t[0])
        bad = np.flatnonzero(~ok)
        if bad.size:
            self.any_bad = True
            j = int(bad[-1])
            self.t_after_bad = float(t[j + 1]) if j + 1 < n else None
        self.last_bad = not bool(ok[-1])
        keep_t = np.concatenate([self.tail_t, t])
        keep_rho = np.concatenate([self.tail_rho, rho])
        # the rows of the trailing window and the one before it (so that the tail spans
        # at least the window, as the whole run does when it is long enough)
        first = max(0, int(np.searchsorted(keep_t, keep_t[-1] - self.window, side="left")) - 1)
        self.tail_t, self.tail_rho = keep_t[first:], keep_rho[first:]
        self.previous = (float(t[-1]), float(h[-1]), float(rho[-1]))
        self.last = (*(float(x) for x in states[-1]), float(h[-1]), float(rho[-1]))
        self.rows += n

    def summary(self) -> dict[str, Any]:
        """The summary of every row so far (:func:`summarize`'s keys and values)."""
        if self.rows == 0:
            raise ValueError("no rows")
        _, _, theta, v_end, omega_end, final_h, final_rho = self.last
        at_rest = abs(v_end) < self.rest_speed and abs(omega_end) < self.rest_speed
        final_theta = float(wrap_angle(theta))
        converged = bool(final_rho < self.rho_converged)
        t_end = float(self.tail_t[-1])
        if t_end - self.t0 < self.window:
            is_stuck = False
        else:  # the window lies in the tail: stuck() on it sees the same rows
            is_stuck = stuck(self.tail_t, self.tail_rho, rho_stuck=self.rho_stuck)
        t_park = None
        if not self.last_bad:  # parked since t0 or the row after the last one that was not
            since = self.t0 if not self.any_bad else self.t_after_bad
            assert since is not None
            t_park = since if since <= t_end - PARK_WINDOW * (1.0 - 1e-9) else None
        t_violation = self.crossings["h"]
        return {
            "min_h": float(self.min_h),
            "violated": t_violation is not None,
            "t_violation": t_violation,
            "converged": converged,
            "final_rho": final_rho,
            "t_rho_001": self.crossings["rho"],
            "max_abs_u1": float(self.max_u1),
            "max_abs_u2": float(self.max_u2),
            "undesirable_equilibrium": bool(at_rest and final_rho >= self.rho_stuck),
            "stuck": is_stuck,
            "initial_rho": self.rho0,
            "final_h": final_h,
            "final_v": v_end,
            "final_omega": omega_end,
            "stop_time": t_end,
            "final_theta": final_theta,
            "parked": t_park is not None,
            "t_park": t_park,
            "reached": converged,
            **parking_rule() | {"park_theta": self.theta_parked},
        }
