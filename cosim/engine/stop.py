"""Stop rules: end a run at the first communication point whose recorded values meet a
condition, e.g. "the plant left the safe set" or "the loop blew up".

The engine knows no model: a rule is data, built by the caller (the experiments layer
builds the safety and divergence rules of this project, ``cosim.experiments.stopping``).
A :class:`StopRule` is a tuple of :class:`Condition`, each a polynomial of degree <= 2 in
Real variables recorded at every communication point of one participant, compared with a
threshold::

    value = t_0 + t_1 + ... + t_k      (summed left to right)
    t_j   = (c_j * a_j) * b_j          (c_j a number; a_j, b_j recorded Reals or absent)

    op "<=": the condition holds unless value > threshold
    op ">" : the condition holds unless value <= threshold

so a NaN value meets every condition (as a NaN counts as a crossing and as divergence in
the metrics). The fmpy master (:func:`cosim.engine.master.cosimulate`) and the native
master (``cosim.engine.native``) evaluate these same IEEE double operations in the same
order on the same recorded values, so both stop at the same point with the same rows.

Semantics: the rule is evaluated on the row recorded at t_n (after step (5) of the
coupling order). At the first t_n where some condition holds, that row is the last one
of the result, no doStep follows, and the result's ``stopped`` is the ``reason`` of the
first condition (in rule order) that holds there; ``complete`` is False (the stop time
was not reached) and ``error`` None.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: The comparison operators of a condition.
OPS = ("<=", ">")
#: The participants whose recorded variables a condition reads.
PARTICIPANTS = ("controller", "plant")


@dataclass(frozen=True)
class Condition:
    """``sum of terms OP threshold`` on the values one participant recorded at t_n.

    Attributes
    ----------
    reason : str
        What the run is stopped for when this condition holds (``stopped``).
    participant : {"controller", "plant"}
    terms : tuple of (float, tuple of str)
        ``(c, ())`` is c, ``(c, ("x",))`` is c * x, ``(c, ("x", "y"))`` is (c * x) * y.
    op : {"<=", ">"}
    threshold : float
    """

    reason: str
    participant: str
    terms: tuple[tuple[float, tuple[str, ...]], ...]
    op: str
    threshold: float

    def __post_init__(self) -> None:
        if self.participant not in PARTICIPANTS:
            raise ValueError(
                f"stop condition {self.reason!r}: participant must be one of "
                f"{', '.join(PARTICIPANTS)}, got {self.participant!r}"
            )
        if self.op not in OPS:
            raise ValueError(
                f"stop condition {self.reason!r}: op must be one of {', '.join(OPS)}, "
                f"got {self.op!r}"
            )
        terms = tuple((float(c), tuple(names)) for c, names in self.terms)
        if not terms or any(len(names) > 2 for _, names in terms):
            raise ValueError(
                f"stop condition {self.reason!r}: terms must be 1 or more (coefficient, "
                "up to two variable names)"
            )
        if not all(math.isfinite(c) for c, _ in terms) or math.isnan(float(self.threshold)):
            raise ValueError(f"stop condition {self.reason!r}: coefficients must be finite")
        object.__setattr__(self, "terms", terms)
        object.__setattr__(self, "threshold", float(self.threshold))

    @property
    def variables(self) -> tuple[str, ...]:
        """The variable names the condition reads, first use first."""
        return tuple(dict.fromkeys(n for _, names in self.terms for n in names))

    def value(self, column: Callable[[str], np.ndarray]) -> np.ndarray:
        """The polynomial on the rows of ``column(name)`` (float64 arrays of one length)."""
        acc: Any = None
        for c, names in self.terms:
            term: Any = c
            for name in names:
                term = term * column(name)
            acc = term if acc is None else acc + term
        return np.asarray(acc, dtype=np.float64)

    def holds(self, column: Callable[[str], np.ndarray], rows: int) -> np.ndarray:
        """Boolean array over ``rows`` rows: the condition holds (NaN holds)."""
        value = np.broadcast_to(self.value(column), (rows,))
        if self.op == "<=":
            return ~(value > self.threshold)
        return ~(value <= self.threshold)

    def as_dict(self) -> dict[str, Any]:
        return {
            "reason": self.reason,
            "participant": self.participant,
            "terms": [[c, list(names)] for c, names in self.terms],
            "op": self.op,
            "threshold": self.threshold,
        }


@dataclass(frozen=True)
class StopRule:
    """Conditions, any of which stops the run (module docstring); the first that holds
    names the reason."""

    conditions: tuple[Condition, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "conditions", tuple(self.conditions))

    def __bool__(self) -> bool:
        return bool(self.conditions)

    def variables(self, participant: str) -> tuple[str, ...]:
        """Every variable of ``participant`` the rule reads."""
        return tuple(
            dict.fromkeys(
                n for c in self.conditions if c.participant == participant for n in c.variables
            )
        )

    def first(self, column: Callable[[str, str], np.ndarray], rows: int) -> tuple[int, str] | None:
        """(index of the first row where a condition holds, its reason), or None.

        ``column(participant, name)`` gives the recorded float64 values of the rows.
        """
        if rows <= 0:
            return None
        hits = [
            c.holds(lambda name, c=c: column(c.participant, name), rows) for c in self.conditions
        ]
        any_hit = np.logical_or.reduce(hits)
        where = np.flatnonzero(any_hit)
        if where.size == 0:
            return None
        row = int(where[0])
        reason = next(c.reason for c, h in zip(self.conditions, hits, strict=True) if h[row])
        return row, reason

    def as_dict(self) -> list[dict[str, Any]]:
        return [c.as_dict() for c in self.conditions]


def check_variables(rule: StopRule, participant: str, label: str, real: Sequence[str]) -> None:
    """ValueError unless every variable ``rule`` reads of ``participant`` is in ``real``
    (its recorded Real variables)."""
    missing = [n for n in rule.variables(participant) if n not in real]
    if missing:
        raise ValueError(
            f"stop rule: {label} records no Real variable(s) {', '.join(missing)} "
            f"(a condition reads recorded Reals only)"
        )
