"""The stop rules of this project's runs: stop at the first violation, or on divergence.

A run given ``stop_on`` (``RunConfig.stop_on``, ``cosim run --stop-on``) ends as soon as
its answer is known. The masters are generic (:mod:`cosim.engine.stop`); this module
turns the two questions into their data, on the plant's recorded states at every
communication point t_n:

- ``"violation"``: h(x, y) <= 0, i.e. h_i(x, y) <= 0 for some obstacle i (the safe set of
  ``ControllerParams``), each h_i the polynomial c0 + cx x + cy y + cxx x x + cxy x y +
  cyy y y evaluated in the order of ``ControllerParams.h_each``, so the point where the
  run stops is the first point the metrics count as violated (``violated``,
  ``t_violation`` of the stopped run equal those of the whole run);
- ``"divergence"``: the mid-run form of ``cosim.experiments.metrics.diverged``, from its
  constants: x^2 + y^2 > (DIVERGE_FACTOR rho_0)^2 (rho > DIVERGE_FACTOR times the initial
  rho), |v| > DIVERGE_SPEED or |omega| > DIVERGE_SPEED, a non-finite value meeting each.

The reasons recorded (``stopped`` in the row and in summary.json) are ``"violation"`` and
``"diverged"``. A stopped run has ``complete`` False and no ``error``, and is never safe: a
violation is ``violated``, a divergence ``diverged`` (the metrics of the simulated part).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

from cosim.engine.stop import Condition, StopRule
from cosim.experiments.metrics import DIVERGE_FACTOR, DIVERGE_SPEED
from cosim.experiments.scenarios import Scenario
from cosim.experiments.stop_defaults import STOP_ON, STOP_REASONS
from fmu_controller.params import COEFFICIENT_NAMES

#: The plant variables the rules read (recorded by both masters).
X, Y, V, OMEGA = "x", "y", "v", "omega"
#: The monomial of each obstacle coefficient (``COEFFICIENT_NAMES`` order).
_MONOMIALS = {
    "c0": (),
    "cx": (X,),
    "cy": (Y,),
    "cxx": (X, X),
    "cxy": (X, Y),
    "cyy": (Y, Y),
}


def parse_stop_on(values: Iterable[str] | str | None) -> tuple[str, ...]:
    """The rules named (``"violation,divergence"`` or a list), in ``STOP_ON`` order;
    ValueError naming an unknown one."""
    if values is None:
        return ()
    if isinstance(values, str):
        values = values.split(",")
    names = [v.strip() for v in values if v.strip()]
    unknown = [n for n in names if n not in STOP_ON]
    if unknown:
        raise ValueError(
            f"unknown stop rule(s) {', '.join(map(repr, unknown))}; choose from "
            f"{', '.join(STOP_ON)} (comma-separated)"
        )
    return tuple(n for n in STOP_ON if n in names)


def violation_conditions(scenario: Scenario) -> list[Condition]:
    """h_i(x, y) <= 0 for each obstacle of the scenario (module docstring)."""
    assert tuple(_MONOMIALS) == tuple(COEFFICIENT_NAMES)
    reason = STOP_REASONS["violation"]
    return [
        Condition(
            reason,
            "plant",
            tuple(zip(coefficients, _MONOMIALS.values(), strict=True)),
            "<=",
            0.0,
        )
        for coefficients in scenario.params.obstacles
    ]


def divergence_conditions(initial_state: Sequence[float]) -> list[Condition]:
    """The metrics' divergence, mid-run (module docstring), for a run from ``initial_state``
    (x, y, theta, v, omega)."""
    reason = STOP_REASONS["divergence"]
    rho0 = math.hypot(initial_state[0], initial_state[1])
    far = Condition(
        reason, "plant", ((1.0, (X, X)), (1.0, (Y, Y))), ">", (DIVERGE_FACTOR * rho0) ** 2
    )
    fast = [
        Condition(reason, "plant", ((sign, (name,)),), ">", DIVERGE_SPEED)
        for name in (V, OMEGA)
        for sign in (1.0, -1.0)
    ]
    return [far, *fast]


def stop_rule(
    scenario: Scenario, stop_on: Iterable[str], initial_state: Sequence[float] | None = None
) -> StopRule | None:
    """The engine's rule for ``stop_on`` (None for none); ``initial_state`` the plant's
    effective start (default the scenario's)."""
    names = parse_stop_on(list(stop_on))
    conditions: list[Condition] = []
    if "violation" in names:
        conditions += violation_conditions(scenario)
    if "divergence" in names:
        conditions += divergence_conditions(initial_state or scenario.initial_state)
    return StopRule(tuple(conditions)) if conditions else None
