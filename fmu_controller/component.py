"""The paper's controllers as a fixed-rate sampled-data component with an FMU-style
interface (the Python twin of ``SafetyController.fmu``; docs/controller-fmu.md).

Timing semantics
----------------
Sample instants are t_k = t_start + k Ts. A sample is taken at the first communication
point t with t >= t_k - SAMPLE_TOL Ts: the inputs set at t are the measured state y_k,
the controller computes u_k = K(y_k), and the outputs at t (read after setting the
inputs, before ``do_step``) are the held value u_{k-d}, d = ``delay_samples``
(u = 0 while k < d). With d = 0 the outputs depend on the inputs at sample points
(direct feedthrough), so a master that sets inputs, reads outputs, then steps adds no
delay. The held value stays until the next sample (zero-order hold); ``do_step(t, h)``
commits the sample taken at t and advances the time to t + h. A communication step may
be shorter than Ts, not longer.
"""

from __future__ import annotations

import copy
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from fmu_controller.controllers import Controller, ControlOutput
from fmu_controller.detour import GOAL, Target
from fmu_controller.settings import DEFAULT_SETTINGS, ControllerSettings
from fmu_controller.vocabulary import CONTROL_NAMES, STATE_NAMES

#: A sample is due at a communication point within SAMPLE_TOL Ts before t_k.
SAMPLE_TOL = 1e-6
#: RK4 steps per held input of the delay predictor (predict_state).
PREDICT_SUBSTEPS = 8
LOG = logging.getLogger("fmu_controller")
#: Diagnostics of a sample, after the held command (u1, u2): the FMU's other outputs.
DIAGNOSTIC_NAMES = (
    "h",
    "B",
    "V",
    "delta1",
    "delta2",
    "active_set",
    "safe",
    "margin_nu",
    "margin_ok",
    "feasible",
    "cbf_slack",
    "detour",
    "target_x",
    "target_y",
)
OUTPUT_NAMES = (*CONTROL_NAMES, *DIAGNOSTIC_NAMES)
#: The outputs that are not Reals (the FMU's Integer and Boolean outputs).
INTEGER_OUTPUTS = ("active_set",)
BOOLEAN_OUTPUTS = ("safe", "margin_ok", "feasible", "detour")


@dataclass
class _ComponentState:
    time: float
    next_sample: int  # index k of the next sample instant
    inputs: list[float]
    held: list[tuple[float, float]]  # u_{k-d-1} .. u_{k-1} (at most d + 1), newest last
    last: ControlOutput | None  # evaluation at the last sample
    pending: ControlOutput | None = None  # evaluation at the current point, if a sample
    unsafe: bool = False  # the last sample was outside the safe set
    margin_failed: bool = False  # the last sample could not meet the margin
    relaxed: bool = False  # the last sample relaxed the CBF rows (QP infeasible)
    target: Target = GOAL  # the deadlock remedy's target after the last sample
    pending_target: Target = GOAL  # its value at the current point, if a sample


def predict_state(
    state: Sequence[float], inputs: Sequence[tuple[float, float]], Ts: float
) -> tuple[float, ...]:
    """The plant state after holding each of ``inputs`` for Ts, from ``state``.

    Integrates eqs. (WMR-1), (WMR-2) with PREDICT_SUBSTEPS classical RK4 steps per
    sample; v, omega and theta are polynomials in t under a held input, which RK4
    integrates exactly, so only x, y carry a (fifth-order) error.
    """
    x = [float(s) for s in state]
    h = Ts / PREDICT_SUBSTEPS

    def f(q, u):
        return (q[3] * math.cos(q[2]), q[3] * math.sin(q[2]), q[4], u[0], u[1])

    for u in inputs:
        for _ in range(PREDICT_SUBSTEPS):
            k1 = f(x, u)
            k2 = f([a + h / 2 * b for a, b in zip(x, k1, strict=True)], u)
            k3 = f([a + h / 2 * b for a, b in zip(x, k2, strict=True)], u)
            k4 = f([a + h * b for a, b in zip(x, k3, strict=True)], u)
            x = [
                a + h / 6 * (b + 2 * c + 2 * d + e)
                for a, b, c, d, e in zip(x, k1, k2, k3, k4, strict=True)
            ]
    return tuple(x)


class SampledController:
    """A zero-order-hold, fixed-rate controller with an FMU-style life cycle.

    Parameters
    ----------
    settings : ControllerSettings
        The mode, Ts, delay d, sampled-data margin, delay predictor, deadlock remedy and
        the paper's parameters (``fmu_controller.settings``, validated there). The margin
        covers a hold of Ts (docs/theory.md, section 5; the ``qp`` mode only). The
        predictor evaluates the controller at the state predicted for t_{k+d}
        (``predict_state``). The deadlock remedy's target (``fmu_controller.detour``,
        docs/theory.md section 7) is advanced once per sample, at the state the
        controller is evaluated at.
    solver : {"closed_form", "proxsuite"}
    """

    def __init__(
        self, settings: ControllerSettings = DEFAULT_SETTINGS, solver: str = "closed_form"
    ) -> None:
        if not isinstance(settings, ControllerSettings):
            raise ValueError(f"settings must be a ControllerSettings, got {type(settings)}")
        self.settings = settings
        self.params = settings.params
        self.mode = settings.controller
        self.Ts = settings.Ts
        self.delay_samples = settings.delay_samples
        self.controller = Controller.of(settings, solver)
        self.start_time = 0.0
        self._s: _ComponentState | None = None

    # -- life cycle ---------------------------------------------------------------
    def initialize(self, start_time: float = 0.0, inputs: Sequence[float] | None = None) -> None:
        """Enter and exit initialization: the first sample instant is ``start_time``."""
        self.start_time = float(start_time)
        self._s = _ComponentState(
            time=self.start_time,
            next_sample=0,
            inputs=[math.nan] * len(STATE_NAMES),
            held=[],
            last=None,
        )
        if inputs is not None:
            self.set_inputs(inputs)

    def reset(self) -> None:
        """Back to the instantiated state (fmi2Reset)."""
        self._s = None

    def get_state(self) -> _ComponentState:
        """A copy of the complete internal state (fmi2GetFMUstate)."""
        return copy.deepcopy(self._state())

    def set_state(self, state: _ComponentState) -> None:
        """Restore a state from ``get_state`` (fmi2SetFMUstate)."""
        self._s = copy.deepcopy(state)

    # -- inputs and outputs ---------------------------------------------------------
    def set_inputs(self, values: Sequence[float] | Mapping[str, float]) -> None:
        """Set the measured state (x, y, theta, v, omega); non-finite values are refused."""
        s = self._state()
        if isinstance(values, Mapping):
            unknown = set(values) - set(STATE_NAMES)
            if unknown:
                raise ValueError(f"unknown input(s) {sorted(unknown)}; inputs are {STATE_NAMES}")
            items = list(values.items())
        else:
            if len(values) != len(STATE_NAMES):
                raise ValueError(f"expected {len(STATE_NAMES)} inputs {STATE_NAMES}")
            items = list(zip(STATE_NAMES, values, strict=True))
        for name, value in items:
            if not math.isfinite(float(value)):
                raise ValueError(f"input {name} must be finite, got {value!r}")
        for name, value in items:
            s.inputs[STATE_NAMES.index(name)] = float(value)
        s.pending = None

    def outputs(self) -> dict[str, float]:
        """u1, u2 (held, delayed) and the diagnostics of the last sample, at the current
        communication point; evaluates the controller if this point is a sample."""
        s = self._state()
        if self._sample_due() and s.pending is None:
            s.pending = self._evaluate(s)
        diag = s.pending or s.last
        u1, u2 = self._held_now()
        out = {"u1": u1, "u2": u2}
        if diag is None:
            out.update(
                h=math.nan,
                B=math.nan,
                V=math.nan,
                delta1=0.0,
                delta2=0.0,
                active_set=0,
                safe=True,
                margin_nu=0.0,
                margin_ok=True,
                feasible=True,
                cbf_slack=0.0,
                detour=False,
                target_x=0.0,
                target_y=0.0,
            )
        else:
            out.update({n: getattr(diag, n) for n in DIAGNOSTIC_NAMES})
        return out

    def do_step(self, t: float, h: float) -> None:
        """Advance from communication point t to t + h (commits a sample due at t)."""
        s = self._state()
        if not (math.isfinite(h) and h > 0):
            raise ValueError(f"communication step h must be finite and > 0, got {h!r}")
        if h > self.Ts * (1 + SAMPLE_TOL):
            raise ValueError(
                f"communication step h = {h:g} s exceeds the sample period Ts = {self.Ts:g} s"
            )
        if abs(t - s.time) > 1e-9 * max(1.0, abs(t)):
            raise ValueError(f"do_step at t = {t!r} but the component is at t = {s.time!r}")
        if self._sample_due():
            sample = s.pending or self._evaluate(s)
            s.held.append((sample.u1, sample.u2))
            del s.held[: -(self.delay_samples + 1)]
            s.last = sample
            s.target = s.pending_target
            s.next_sample += 1
            if not sample.safe and not s.unsafe:
                LOG.warning(
                    "t = %g: measured state outside the safe set (h = %g <= 0); B is undefined, %s",
                    s.time,
                    sample.h,
                    "applying the braking fallback" if self.mode == "qp" else "B is ignored",
                )
            s.unsafe = not sample.safe
            if not sample.margin_ok and not s.margin_failed:
                LOG.warning(
                    "t = %g: the sampled-data margin cannot be met (h may reach 0 within "
                    "the hold, or no certified input bound); applying the plain QP",
                    s.time,
                )
            s.margin_failed = not sample.margin_ok
            if not sample.feasible and not s.relaxed:
                LOG.warning(
                    "t = %g: the CBF constraints and the input limits cannot all hold; "
                    "relaxing every CBF row by the slack %g (docs/theory.md, section 6)",
                    s.time,
                    sample.cbf_slack,
                )
            s.relaxed = not sample.feasible
        s.pending = None
        s.time = t + h

    @property
    def time(self) -> float:
        return self._state().time

    # -- internals --------------------------------------------------------------------
    def _state(self) -> _ComponentState:
        if self._s is None:
            raise RuntimeError("SampledController is not initialized: call initialize() first")
        return self._s

    def sample_time(self, k: int) -> float:
        """t_k = t_start + k Ts."""
        return self.start_time + k * self.Ts

    def _sample_due(self) -> bool:
        s = self._state()
        return s.time >= self.sample_time(s.next_sample) - SAMPLE_TOL * self.Ts

    def _evaluate(self, s: _ComponentState) -> ControlOutput:
        if any(math.isnan(v) for v in s.inputs):
            missing = [n for n, v in zip(STATE_NAMES, s.inputs, strict=True) if math.isnan(v)]
            raise ValueError(f"inputs {missing} were never set before the sample at t = {s.time:g}")
        d = self.delay_samples
        state = s.inputs
        if self.settings.predict_delay and d > 0:
            sent = [(0.0, 0.0)] * max(0, d - len(s.held)) + s.held[-d:]
            state = predict_state(s.inputs, sent[-d:], self.Ts)
        supervisor = self.controller.supervisor
        if supervisor is not None:  # the remedy's switch at the sample instant t_k
            t_k = self.sample_time(s.next_sample)
            s.pending_target = supervisor.advance(s.target, state, t_k)
        return self.controller(state, s.pending_target)

    def _held_now(self) -> tuple[float, float]:
        """The held value u_{j-d} of the hold interval [t_j, t_{j+1}) containing now.

        With k the next sample index, held[-i] = u_{k-i}. At a due sample j = k;
        between samples j = k - 1. Before the first delayed value exists, u = 0.
        """
        s = self._state()
        back = self.delay_samples + (0 if self._sample_due() else 1)  # k - (j - d)
        if back == 0:
            return (s.pending.u1, s.pending.u2)
        return s.held[-back] if len(s.held) >= back else (0.0, 0.0)
