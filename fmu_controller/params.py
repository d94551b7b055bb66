"""Validated controller parameters (gains, CLF/CBF weights, safe set).

Defaults are the paper's Example 1 (Section IV): lambda=3, k_rho=2, k_alpha=4, k_z=6,
k_omega=6, nu=10, mu=1, m=2, gamma=1.5, H = 0.1 I, h = 1 + x - 8 y^2, alpha_B(s) = s.
The paper gives no value of eps; the default and its evidence are in docs/theory.md.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

# (name, lower bound, lower bound inclusive?, upper bound or None, description)
_RANGES: dict[str, tuple[float, bool, float | None, str]] = {
    "lam": (0.0, False, None, "gain lambda of eq. (virtual)"),
    "k_rho": (0.0, False, None, "gain k_rho of eq. (virtual)"),
    "k_alpha": (0.0, False, None, "gain k_alpha of eq. (virtual)"),
    "k_z": (0.0, False, None, "gain k_z of eq. (u)"),
    "k_omega": (0.0, False, None, "gain k_omega of eq. (u)"),
    "nu": (0.0, False, None, "weight nu of V = nu V1 + V2, eq. (Lyap2)"),
    "mu": (0.0, False, None, "weight mu of calV = mu ln(V+1) + U"),
    "m": (1.0, True, None, "weight m of the relaxation delta in the gamma-m QP"),
    "gamma": (1.0, True, None, "gain gamma of gamma_f in the gamma-m QP"),
    "H_v": (0.0, False, None, "H[0,0] of B = 1/h + eta^T H eta"),
    "H_omega": (0.0, False, None, "H[1,1] of B = 1/h + eta^T H eta"),
    "alpha_B": (0.0, False, None, "gain of the linear class-K function alpha_B(s) = alpha_B s"),
    "rho_min": (0.0, False, None, "floor on rho in the divisions by rho (m)"),
}
_SAFE_SET = ("h_c0", "h_cx", "h_cy", "h_cxx", "h_cxy", "h_cyy")


@dataclass(frozen=True)
class ControllerParams:
    """All parameters of the paper's controllers, validated on construction.

    The safe set is the quadratic h(x, y) = h_c0 + h_cx x + h_cy y + h_cxx x^2
    + h_cxy x y + h_cyy y^2 (Proposition 4); H = diag(H_v, H_omega).

    Raises
    ------
    ValueError
        If a value is NaN, infinite or out of its range; the message names the
        parameter and the allowed range.
    """

    lam: float = 3.0
    k_rho: float = 2.0
    k_alpha: float = 4.0
    k_z: float = 6.0
    k_omega: float = 6.0
    nu: float = 10.0
    mu: float = 1.0
    m: float = 2.0
    gamma: float = 1.5
    eps: float = 0.5
    H_v: float = 0.1
    H_omega: float = 0.1
    h_c0: float = 1.0
    h_cx: float = 1.0
    h_cy: float = 0.0
    h_cxx: float = 0.0
    h_cxy: float = 0.0
    h_cyy: float = -8.0
    alpha_B: float = 1.0
    rho_min: float = 1e-6

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                raise ValueError(f"parameter {f.name} must be a real number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"parameter {f.name} must be finite, got {value!r}")
            object.__setattr__(self, f.name, float(value))
        for name, (low, inclusive, high, what) in _RANGES.items():
            value = getattr(self, name)
            ok = value >= low if inclusive else value > low
            if high is not None:
                ok = ok and value <= high
            if not ok:
                bound = f"{'>=' if inclusive else '>'} {low:g}"
                raise ValueError(f"parameter {name} ({what}) must be {bound}, got {value!r}")
        if not 0.0 < self.eps < self.mu:
            raise ValueError(
                f"parameter eps (decay weight of alpha) must be in (0, mu) = (0, {self.mu:g}), "
                f"got {self.eps!r}; eps >= mu makes the CLF constraint infeasible where "
                "z = omega_tilde = 0 (docs/theory.md)"
            )

    def replace(self, **changes: Any) -> ControllerParams:
        """A copy with some values changed (validated again)."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"unknown controller parameter(s): {', '.join(sorted(unknown))}")
        return replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    @property
    def safe_set(self) -> tuple[float, ...]:
        """(h_c0, h_cx, h_cy, h_cxx, h_cxy, h_cyy)."""
        return tuple(getattr(self, n) for n in _SAFE_SET)

    def h(self, x: Any, y: Any) -> Any:
        """The safe-set function h(x, y) (works on arrays)."""
        c0, cx, cy, cxx, cxy, cyy = self.safe_set
        return c0 + cx * x + cy * y + cxx * x * x + cxy * x * y + cyy * y * y


EXAMPLE1 = ControllerParams()
EXAMPLE2 = ControllerParams(H_v=1.0, H_omega=1.0, h_c0=1.0, h_cx=-1.0, h_cyy=8.0)
