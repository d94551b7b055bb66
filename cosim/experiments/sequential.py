"""A sequential test of a violation probability: certify p <= target, or refute it.

Runs come in batches; after each one the test looks at (k violations, n runs) and
decides, with the confidence holding across every look (docs/certify.md):

- **certified** when the upper bound of p is <= ``target``. The upper bound is the
  one-sided Clopper-Pearson bound, looked at only at ``n_0 2^i`` runs (i = 0, 1, ...),
  at level ``alpha / 2^(i+1)``: the levels sum to alpha, so by the union bound the
  probability that any look certifies a p > target is at most alpha. ``n_0`` is the
  fewest runs with which no violation certifies at the first look's level.
- **refuted** when the lower bound of p is > ``target``: the one-sided Clopper-Pearson
  lower bound at every ``j * batch`` runs (j = 1, 2, ...), at level
  ``alpha 6 / (pi^2 j^2)`` (these sum to alpha too): a clearly unsafe point stops after
  a few batches.
- **undecided** at ``max_runs`` runs without either.

Each claim on its own is wrong with probability at most alpha = 1 - confidence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

#: The outcomes of a point.
CERTIFIED, REFUTED, UNDECIDED, RUNNING = "certified", "refuted", "undecided", "running"


@lru_cache(maxsize=65536)
def upper_bound(k: int, n: int, alpha: float) -> float:
    """One-sided Clopper-Pearson upper bound of p at level 1 - alpha (1 for n = 0)."""
    from scipy.stats import beta

    if n <= 0 or k >= n:
        return 1.0
    return float(beta.ppf(1.0 - alpha, k + 1, n - k))


@lru_cache(maxsize=65536)
def lower_bound(k: int, n: int, alpha: float) -> float:
    """One-sided Clopper-Pearson lower bound of p at level 1 - alpha (0 for k = 0)."""
    from scipy.stats import beta

    if k <= 0 or n <= 0:
        return 0.0
    return float(beta.ppf(alpha, k, n - k + 1))


@dataclass(frozen=True)
class Decision:
    """The state of a point after a look: its outcome and the bounds looked at last
    (NaN before the first look of that kind)."""

    status: str
    upper: float
    lower: float


@dataclass(frozen=True)
class SequentialTest:
    """The sequential test of the module docstring.

    Parameters
    ----------
    target : float
        The claim is P(violation) <= target, in (0, 1).
    confidence : float
        1 - alpha, in (0, 1).
    batch : int
        Runs between two refutation looks (>= 1).
    max_runs : int
        Runs after which a point is undecided (>= the first certification look).

    Raises
    ------
    ValueError
        For a value out of its range, naming it.
    """

    target: float = 0.01
    confidence: float = 0.95
    batch: int = 50
    max_runs: int = 3000

    def __post_init__(self) -> None:
        for name in ("target", "confidence"):
            value = getattr(self, name)
            if not 0.0 < value < 1.0:
                raise ValueError(f"{name} must be in (0, 1), got {value!r}")
        if not (isinstance(self.batch, int) and self.batch >= 1):
            raise ValueError(f"batch must be an integer >= 1, got {self.batch!r}")
        if not (isinstance(self.max_runs, int) and self.max_runs >= self.first_look):
            raise ValueError(
                f"max_runs must be an integer >= {self.first_look} (the fewest runs that can "
                f"certify {self.target:g} at confidence {self.confidence:g}), got "
                f"{self.max_runs!r}"
            )

    @property
    def alpha(self) -> float:
        return 1.0 - self.confidence

    @property
    def first_look(self) -> int:
        """n_0: the fewest runs with which no violation certifies at level alpha / 2."""
        return math.ceil(math.log(self.alpha / 2.0) / math.log(1.0 - self.target))

    def certify_looks(self) -> list[int]:
        """The run counts at which the upper bound is looked at: n_0 2^i <= max_runs."""
        looks, n = [], self.first_look
        while n <= self.max_runs:
            looks.append(n)
            n *= 2
        return looks

    def next_look(self, n: int) -> int:
        """The run count of the first look after ``n`` runs (at most max_runs)."""
        refute = (n // self.batch + 1) * self.batch
        certify = next((m for m in self.certify_looks() if m > n), self.max_runs)
        return min(refute, certify, self.max_runs)

    def decide(self, k: int, n: int, last: Decision | None = None) -> Decision:
        """The outcome after ``k`` violations in ``n`` runs, n a look (``next_look``);
        ``last``: the decision of the previous look (its bounds carry over)."""
        upper = last.upper if last is not None else math.nan
        lower = last.lower if last is not None else math.nan
        looks = self.certify_looks()
        if n in looks:
            upper = upper_bound(k, n, self.alpha / 2 ** (looks.index(n) + 1))
            if upper <= self.target:
                return Decision(CERTIFIED, upper, lower)
        if n % self.batch == 0:
            j = n // self.batch
            lower = lower_bound(k, n, self.alpha * 6.0 / (math.pi**2 * j**2))
            if lower > self.target:
                return Decision(REFUTED, upper, lower)
        return Decision(UNDECIDED if n >= self.max_runs else RUNNING, upper, lower)
