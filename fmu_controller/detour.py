"""The deadlock remedy: a hybrid target with hysteresis (docs/theory.md, section 7).

With the remedy on (variant ``+detour``) the CLF of the QP is the paper's CLF about a
*target* pose,
which is the goal (the origin, theta = 0) or a detour waypoint beside a keep-out ellipse
that blocks the straight way. The CBF rows are not touched. The target is the discrete
state of a hybrid controller; it changes only when a guard fires:

- goal, ``GUARD_BLOCKED``: the robot is within R_NEAR (normalized radius) of a keep-out
  ellipse and the segment from the robot to the goal comes closer than R_ENTER to it
  (the QP is about to hold the robot in front of it): plan a waypoint around it;
- waypoint, ``GUARD_VISIBLE``: the segment to the goal clears every ellipse by R_LEAVE
  > R_ENTER (hysteresis): back to the goal (both thresholds are smaller for an ellipse
  close to the goal, ``goal_thresholds``, so that the goal can become visible at all);
- waypoint, ``GUARD_ARRIVED``: the robot is within R_ARRIVE of the waypoint (in the
  normalized coordinates of the ellipse it goes around): plan again from here;
- waypoint, ``GUARD_WAY_BLOCKED``: the robot is within R_NEAR of another ellipse that
  comes closer than R_ENTER to the segment to the waypoint: plan again.

Every guard is a continuous function of the position that fires where it is <= 0, so
the continuous-time reference locates the switches as events and the sampled controller
tests them at each sample; both then apply the same ``transition``, and neither switches
again within DWELL seconds (every transition changes the target, so the dwell time is
what rules out Zeno behaviour). An ellipse is a
keep-out ellipse if its Hessian is positive definite and h < 0 at its center; other
quadratic obstacles (half-planes, parabolas, keep-in ellipses) are not planned around.
The geometry (normalized coordinates, h along a segment) is ``symbolic.frame_expressions``
and ``symbolic.segment_expressions``, generated into both kernels; ``fmu/detour.c`` is the
C twin of this module.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

from fmu_controller.generated import kernel as _kernel
from fmu_controller.params import MAX_OBSTACLES, ControllerParams

#: Normalized clearance of the segment to the goal below which the way is blocked.
R_ENTER = 1.4
#: Normalized radius within which the robot is near an ellipse (a detour may start).
R_NEAR = 2.0
#: Normalized clearance of the segment to the goal above which the goal is visible again.
R_LEAVE = 1.6
#: With the goal near an ellipse, r_leave is at most this share of the way from 1 to the
#: goal's own normalized radius (``goal_thresholds``).
LEAVE_SHARE = 0.9
#: Radius (normalized) of the circle around a blocking ellipse that waypoints go around.
R_WAYPOINT = 1.8
#: Normalized distance at which a waypoint counts as reached.
R_ARRIVE = 0.5
#: Least and largest turn (rad) of the way around the circle that one waypoint covers
#: (the least keeps a waypoint beyond R_ARRIVE of a robot on the circle).
TURN_MIN = math.pi / 8
TURN_MAX = math.pi / 4
#: Largest number of nested waypoints of one plan (a waypoint around an ellipse that
#: blocks the way to the previous waypoint).
MAX_NEST = 3
#: Least time (s) between two switches of the target: no Zeno behaviour, and the same
#: switching rule for the sampled controller and the continuous-time reference.
DWELL = 0.1
#: Guards, in the order ``guards`` returns them.
GUARD_BLOCKED, GUARD_VISIBLE, GUARD_ARRIVED, GUARD_WAY_BLOCKED = range(4)
N_GUARDS = 4
#: The value of a guard that cannot fire in the current discrete state.
GUARD_OFF = 1.0


@dataclass(frozen=True)
class Frame:
    """A keep-out ellipse h = (p - c)^T Q (p - c) + h_min in normalized coordinates
    q = M (p - c), where it is the unit disk (``symbolic.frame_expressions``)."""

    index: int
    coefficients: tuple[float, ...]
    xc: float
    yc: float
    h_min: float
    m: tuple[float, float, float]  # M = [[m11, m12], [m12, m22]]
    m_inv: tuple[float, float, float]
    r_enter: float = R_ENTER  # this ellipse's thresholds (``goal_thresholds``)
    r_leave: float = R_LEAVE

    def to_normalized(self, x: float, y: float) -> tuple[float, float]:
        dx, dy = x - self.xc, y - self.yc
        m11, m12, m22 = self.m
        return m11 * dx + m12 * dy, m12 * dx + m22 * dy

    def from_normalized(self, qx: float, qy: float) -> tuple[float, float]:
        i11, i12, i22 = self.m_inv
        return self.xc + i11 * qx + i12 * qy, self.yc + i12 * qx + i22 * qy


def goal_thresholds(r_goal: float) -> tuple[float, float]:
    """(r_enter, r_leave) of an ellipse whose normalized radius at the goal is r_goal.

    A segment that ends at the goal clears the ellipse by at most r_goal, so with the goal
    closer than R_LEAVE the goal could never become visible again: both thresholds then
    shrink towards 1 in proportion, keeping r_enter < r_leave <= 1 + LEAVE_SHARE
    (r_goal - 1) < r_goal. Far from the goal (r_goal >= 1 + (R_LEAVE - 1) / LEAVE_SHARE)
    they are R_ENTER and R_LEAVE.
    """
    k = min(1.0, LEAVE_SHARE * (r_goal - 1.0) / (R_LEAVE - 1.0))
    return 1.0 + k * (R_ENTER - 1.0), 1.0 + k * (R_LEAVE - 1.0)


def keep_out_frames(params: ControllerParams, kernel_params: Sequence[float]) -> list[Frame]:
    """The frames of the obstacles that are keep-out ellipses (the others are skipped),
    with their thresholds for the goal (``goal_thresholds``)."""
    frames = []
    for i, c in enumerate(params.obstacles):
        try:
            values = _kernel.frame(*(float(a) for a in c), kernel_params)
        except (ZeroDivisionError, ValueError):  # det Q <= 0 or h_min = 0: no ellipse
            continue
        out = dict(zip(_kernel.FRAME_OUTPUTS, values, strict=True))
        if c[3] > 0.0 and out["det_Q"] > 0.0 and out["h_min"] < 0.0:
            frame = Frame(
                i,
                tuple(c),
                float(out["xc"]),
                float(out["yc"]),
                float(out["h_min"]),
                (float(out["m11"]), float(out["m12"]), float(out["m22"])),
                (float(out["i11"]), float(out["i12"]), float(out["i22"])),
            )
            r_enter, r_leave = goal_thresholds(math.hypot(*frame.to_normalized(0.0, 0.0)))
            frames.append(replace(frame, r_enter=r_enter, r_leave=r_leave))
    return frames


def segment_clearance(
    frame: Frame, a: Sequence[float], b: Sequence[float], kernel_params: Sequence[float]
) -> tuple[float, float]:
    """(r, s): the least normalized radius r of the ellipse along the segment a -> b and
    the segment parameter s in [0, 1] where it is attained (h is quadratic in s)."""
    h0, h1, h2 = _kernel.segment(a[0], a[1], b[0], b[1], *frame.coefficients, kernel_params)
    s = min(1.0, max(0.0, -h1 / (2.0 * h2))) if h2 > 0.0 else (0.0 if h0 <= h0 + h1 + h2 else 1.0)
    h = h0 + h1 * s + h2 * s * s
    return math.sqrt(max(0.0, 1.0 - h / frame.h_min)), s


@dataclass(frozen=True)
class Target:
    """The discrete state of the remedy: the pose the CLF is taken about.

    ``detour`` False: the goal (the origin, theta = 0, the paper's CLF). True: a waypoint
    (x, y, theta) beside keep-out obstacle ``obstacle``; ``forward``: approached driving
    forwards (the kernel sees theta + pi and -v, docs/theory.md section 7). ``sides``
    keeps the side (+1 counterclockwise, -1 clockwise, 0 not yet chosen) each obstacle
    is passed on, so that a replan never changes its mind.
    """

    detour: bool = False
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    forward: bool = False
    obstacle: int = -1
    sides: tuple[int, ...] = (0,) * MAX_OBSTACLES
    since: float = -math.inf  # time of the last switch


GOAL = Target()


class Supervisor:
    """Guards, transitions and plans of the remedy for one controller's obstacles."""

    def __init__(self, params: ControllerParams, kernel_params: Sequence[float]) -> None:
        self.kernel_params = tuple(kernel_params)
        self.frames = keep_out_frames(params, self.kernel_params)

    def clearances(
        self, a: Sequence[float], b: Sequence[float], skip: int = -1
    ) -> list[tuple[Frame, float, float]]:
        """(frame, r, s) of ``segment_clearance`` for every keep-out ellipse but ``skip``."""
        return [
            (f, *segment_clearance(f, a, b, self.kernel_params))
            for f in self.frames
            if f.index != skip
        ]

    def first_blocker(self, a: Sequence[float], b: Sequence[float], skip: int = -1):
        """The first ellipse along a -> b (least s) that it passes within its r_enter, or
        None (the guards fire at equality, so this counts r = r_enter as blocked too)."""
        first, first_s = None, math.inf
        for f, r, s in self.clearances(a, b, skip):
            if r <= f.r_enter and s < first_s:
                first, first_s = f, s
        return first

    def near_and_blocking(self, p: Sequence[float], aim: Sequence[float], skip: int = -1) -> float:
        """min over the ellipses (but ``skip``) of max(r_i(p) - R_NEAR, c_i - r_enter_i),
        with r_i the normalized radius of p and c_i the clearance of the segment p -> aim:
        <= 0 where the robot is near an ellipse that blocks its way (continuous in p)."""
        out = GUARD_OFF
        for f, c, _ in self.clearances(p, aim, skip):
            r = math.hypot(*f.to_normalized(p[0], p[1]))
            out = min(out, max(r - R_NEAR, c - f.r_enter))
        return out

    def guards(self, target: Target, p: Sequence[float]) -> tuple[float, ...]:
        """The N_GUARDS guard values at position p; a guard fires where it is <= 0."""
        out = [GUARD_OFF] * N_GUARDS
        if not self.frames:
            return tuple(out)
        if not target.detour:
            out[GUARD_BLOCKED] = self.near_and_blocking(p, (0.0, 0.0))
            return tuple(out)
        out[GUARD_VISIBLE] = max(f.r_leave - c for f, c, _ in self.clearances(p, (0.0, 0.0)))
        frame = self.frame(target.obstacle)
        qx, qy = frame.to_normalized(p[0], p[1])
        wx, wy = frame.to_normalized(target.x, target.y)
        out[GUARD_ARRIVED] = math.hypot(qx - wx, qy - wy) - R_ARRIVE
        out[GUARD_WAY_BLOCKED] = self.near_and_blocking(
            p, (target.x, target.y), skip=target.obstacle
        )
        return tuple(out)

    def frame(self, index: int) -> Frame:
        return next(f for f in self.frames if f.index == index)

    def transition(self, target: Target, state: Sequence[float], guard: int) -> Target:
        """The target after ``guard`` fired at ``state`` (x, y, theta, ...)."""
        if guard == GUARD_VISIBLE:
            return replace(GOAL, sides=target.sides)
        return self.plan(target.sides, state)

    def advance(self, target: Target, state: Sequence[float], t: float) -> Target:
        """The target at time t and ``state`` (x, y, theta, ...): the transition of the
        first guard that holds, once DWELL has passed since the last switch, else
        ``target`` (called at each sample, and at the events of the reference)."""
        if t < target.since + DWELL:
            return target
        values = self.guards(target, state)
        fired = next((k for k, g in enumerate(values) if g <= 0.0), None)
        if fired is None:
            return target
        return replace(self.transition(target, state, fired), since=t)

    def plan(self, sides: tuple[int, ...], state: Sequence[float]) -> Target:
        """The target from ``state``: the goal if it is visible, else the waypoint of the
        first blocking ellipse, nested up to MAX_NEST times (module docstring)."""
        p = (float(state[0]), float(state[1]))
        aim, frame, sides = (0.0, 0.0), None, list(sides)
        for _ in range(MAX_NEST):
            blocker = self.first_blocker(p, aim, skip=-1 if frame is None else frame.index)
            if blocker is None:
                break
            frame = blocker
            if sides[frame.index] == 0:
                sides[frame.index] = self.side(frame, p, aim)
            aim = self.waypoint(frame, p, aim, sides[frame.index])
        if frame is None:
            return replace(GOAL, sides=tuple(sides))
        theta = math.atan2(p[1] - aim[1], p[0] - aim[0])  # the target frame faces the robot
        forward = math.cos(float(state[2]) - (theta + math.pi)) > 0.0  # heading to the aim
        return Target(True, aim[0], aim[1], theta, forward, frame.index, tuple(sides))

    @staticmethod
    def side(frame: Frame, p: Sequence[float], aim: Sequence[float]) -> int:
        """+1 (counterclockwise) or -1: the side of the ellipse the segment p -> aim
        passes closer to the boundary (+1 through the center)."""
        ax, ay = frame.to_normalized(*p)
        bx, by = frame.to_normalized(*aim)
        cross = (bx - ax) * -ay - (by - ay) * -ax  # d x (center - a)
        return 1 if cross >= 0.0 else -1

    @staticmethod
    def waypoint(frame: Frame, p: Sequence[float], aim: Sequence[float], side: int):
        """The waypoint on the way from p around the ellipse towards ``aim`` (real
        coordinates): in normalized coordinates the corner of the tangents from p and
        from aim to the circle of radius R_WAYPOINT, turning between TURN_MIN and TURN_MAX."""
        ax, ay = frame.to_normalized(*p)
        bx, by = frame.to_normalized(*aim)
        ra, rb = max(math.hypot(ax, ay), 1e-300), max(math.hypot(bx, by), 1e-300)
        psi_a = math.atan2(ay, ax) + side * math.acos(min(1.0, R_WAYPOINT / ra))
        psi_b = math.atan2(by, bx) - side * math.acos(min(1.0, R_WAYPOINT / rb))
        arc = math.fmod(side * (psi_b - psi_a), 2.0 * math.pi)
        arc = arc + 2.0 * math.pi if arc < 0.0 else arc
        half = min(max(arc / 2.0, TURN_MIN), TURN_MAX)
        psi, r = psi_a + side * half, R_WAYPOINT / math.cos(half)
        return frame.from_normalized(r * math.cos(psi), r * math.sin(psi))


def target_frame_state(state: Sequence[float], target: Target) -> tuple[float, float, float]:
    """The pose (x, y, theta) of ``state`` relative to the target pose."""
    x, y, theta = (float(s) for s in state[:3])
    c, s = math.cos(target.theta), math.sin(target.theta)
    dx, dy = x - target.x, y - target.y
    return c * dx + s * dy, -s * dx + c * dy, theta - target.theta
