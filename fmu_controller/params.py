"""Validated controller parameters (gains, CLF/CBF weights, safe set) and their ranges.

Defaults are the paper's Example 1 (Section IV): lambda=3, k_rho=2, k_alpha=4, k_z=6,
k_omega=6, nu=10, mu=1, m=2, gamma=1.5, H = 0.1 I, h = 1 + x - 8 y^2, alpha_B(s) = s.
The paper gives no value of eps; the default and its evidence are in docs/theory.md.

Every range is defined here once: ``ControllerParams`` checks them in Python, and the
FMU's range checks are generated from them and from the ranges of the other controller
settings (``fmu_controller.settings``; ``fmu_controller/fmu/params_c.py``).

Names: every parameter has one public name, used by the FMU variables, scenario keys,
``--param`` and ``summary.json``. It is the field name, except ``lambda`` (a Python
keyword: the field is ``lam``); the old public spelling ``lam`` is refused with a message
naming ``lambda``.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

#: Largest computation delay d (samples) of the component and the FMU.
MAX_DELAY_SAMPLES = 1000
#: Largest number of obstacles (quadratic safe sets h_i > 0, docs/theory.md section 6).
MAX_OBSTACLES = 8
#: Coefficient names of one quadratic h = c0 + cx x + cy y + cxx x^2 + cxy x y + cyy y^2.
COEFFICIENT_NAMES = ("c0", "cx", "cy", "cxx", "cxy", "cyy")


def _numpy(kind: str) -> tuple[type, ...]:
    """numpy's scalar type ``kind`` (``"integer"``, ``"floating"``) if numpy is loaded, else
    none: no numpy scalar exists before numpy is imported, and the parameters are checked
    without it (the command line's parser reads them; numpy takes ~0.1 s to import)."""
    np = sys.modules.get("numpy")
    return (getattr(np, kind),) if np is not None else ()


@dataclass(frozen=True)
class Bounds:
    """Allowed values of a parameter: ``low`` (inclusive or not), optional ``high``
    (inclusive), integers only if ``integer``; ``description`` names it in messages."""

    description: str
    low: float = 0.0
    low_inclusive: bool = False
    high: float | None = None
    integer: bool = False

    def requirement(self) -> str:
        """``> 0``, ``>= 1``, ``in 0..1000``."""
        if self.integer and self.high is not None:
            return f"in {self.low:g}..{self.high:g}"
        return f"{'>=' if self.low_inclusive else '>'} {self.low:g}"

    def range_text(self) -> str:
        """The range for a docs table: ``integer 0 .. 1000``, ``real > 0``."""
        if self.integer and self.high is not None:
            return f"integer {self.low:g} .. {self.high:g}"
        text = self.requirement() + (f", <= {self.high:g}" if self.high is not None else "")
        return ("integer " if self.integer else "real ") + text

    def contains(self, value: float) -> bool:
        ok = value >= self.low if self.low_inclusive else value > self.low
        return ok and (self.high is None or value <= self.high)

    def check(self, name: str, value: Any) -> float | int:
        """``value`` as a float (int if ``integer``), or ValueError naming ``name``."""
        if self.integer:
            if isinstance(value, bool) or not isinstance(value, (int, *_numpy("integer"))):
                raise ValueError(
                    f"parameter {name} ({self.description}) must be an integer "
                    f"{self.requirement()}, got {value!r}"
                )
            value = int(value)
        else:
            if isinstance(value, bool) or not isinstance(value, (int, float, *_numpy("floating"))):
                raise ValueError(f"parameter {name} must be a real number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"parameter {name} must be finite, got {value!r}")
            value = float(value)
        if not self.contains(value):
            raise ValueError(
                f"parameter {name} ({self.description}) must be {self.requirement()}, got {value!r}"
            )
        return value


#: Ranges of the ControllerParams fields (eps is in (0, mu), checked on its own).
RANGES: dict[str, Bounds] = {
    "lam": Bounds("gain lambda of eq. (virtual)"),
    "k_rho": Bounds("gain k_rho of eq. (virtual)"),
    "k_alpha": Bounds("gain k_alpha of eq. (virtual)"),
    "k_z": Bounds("gain k_z of eq. (u)"),
    "k_omega": Bounds("gain k_omega of eq. (u)"),
    "nu": Bounds("weight nu of V = nu V1 + V2, eq. (Lyap2)"),
    "mu": Bounds("weight mu of calV = mu ln(V+1) + U"),
    "m": Bounds("weight m of the relaxation delta in the gamma-m QP", 1.0, True),
    "gamma": Bounds("gain gamma of gamma_f in the gamma-m QP", 1.0, True),
    "H_v": Bounds("H[0,0] of B = 1/h + eta^T H eta"),
    "H_omega": Bounds("H[1,1] of B = 1/h + eta^T H eta"),
    "alpha_B": Bounds("gain of the linear class-K function alpha_B(s) = alpha_B s"),
    "rho_min": Bounds("floor on rho in the divisions by rho (m)"),
    "u1_max": Bounds("limit |u1| <= u1_max in m/s2, 0 = no limit", 0.0, True),
    "u2_max": Bounds("limit |u2| <= u2_max in rad/s2, 0 = no limit", 0.0, True),
    "h_fade": Bounds(
        "fade scale of the faded CBF, B = 1/h + s(h) eta^T H eta with s = h_fade / (h_fade + h), "
        "in the units of h"
    ),
}
EPS_DESCRIPTION = "weight eps of the CLF decay alpha, in (0, mu)"
#: The paper's one-obstacle names of obstacle 1's coefficients (the kernel's symbols).
SAFE_SET = tuple(f"h_{c}" for c in COEFFICIENT_NAMES)
N_OBSTACLES_BOUNDS = Bounds("number of obstacles h_i > 0", 1, True, MAX_OBSTACLES, integer=True)

#: Public name of each field spelled differently (FMU, scenario, --param, summary.json).
PUBLIC_NAME = {"lam": "lambda"}
#: Spellings accepted besides the public names: the paper's one-obstacle form h_c0 ...
ALIASES = {f"h_{c}": f"h1_{c}" for c in COEFFICIENT_NAMES}
RETIRED = {"lam": "lambda"}


def obstacle_names(k: int) -> tuple[str, ...]:
    """Public names ``hk_c0 ... hk_cyy`` of obstacle k (1-based)."""
    return tuple(f"h{k}_{c}" for c in COEFFICIENT_NAMES)


def public_name(field: str) -> str:
    """The public name of a ControllerParams field (``lam`` -> ``lambda``)."""
    return PUBLIC_NAME.get(field, field)


def field_name(name: str) -> str:
    """The ControllerParams field of a public name; refuses retired spellings.

    Raises
    ------
    ValueError
        For an unknown name, or ``lam`` (the public name is ``lambda``).
    """
    if name in RETIRED:
        raise ValueError(f"parameter {name!r} is called {RETIRED[name]!r}: use that name")
    name = ALIASES.get(name, name)
    names = {public_name(f.name): f.name for f in fields(ControllerParams) if f.name != "obstacles"}
    field = names.get(name)
    if field is None:
        raise ValueError(
            f"unknown controller parameter {name!r}; parameters are {', '.join(PUBLIC_NAMES)} "
            f"(obstacles 2 .. {MAX_OBSTACLES}: h2_c0 ... h{MAX_OBSTACLES}_cyy)"
        )
    return field


@dataclass(frozen=True)
class ControllerParams:
    """All parameters of the paper's controllers, validated on construction.

    The safe set is where every quadratic h_i(x, y) = c0 + cx x + cy y + cxx x^2
    + cxy x y + cyy y^2 of ``obstacles`` is > 0; obstacle 1 alone is the paper's h
    (Proposition 4; the kernel's h_c0 ... h_cyy). H = diag(H_v, H_omega). The field ``lam``
    is the parameter ``lambda`` (its public name, see the module docstring).

    Raises
    ------
    ValueError
        If a value is NaN, infinite or out of its range; the message names the
        parameter (by its public name) and the allowed range.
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
    alpha_B: float = 1.0
    rho_min: float = 1e-6
    u1_max: float = 0.0
    u2_max: float = 0.0
    h_fade: float = 1.0
    #: Obstacles 1 .. N (N <= MAX_OBSTACLES): the coefficients (c0, cx, cy, cxx, cxy, cyy)
    #: of each; obstacle 1 alone is the paper's h (Example 1: 1 + x - 8 y^2).
    obstacles: tuple[tuple[float, ...], ...] = ((1.0, 1.0, 0.0, 0.0, 0.0, -8.0),)

    def __post_init__(self) -> None:
        unbounded = Bounds("", -math.inf, True)
        for f in fields(self):
            if f.name == "obstacles":
                continue
            bounds = RANGES.get(f.name, unbounded)
            value = bounds.check(public_name(f.name), getattr(self, f.name))
            object.__setattr__(self, f.name, value)
        object.__setattr__(self, "obstacles", self._checked_obstacles())
        if not 0.0 < self.eps < self.mu:
            raise ValueError(
                f"parameter eps (decay weight of alpha) must be in (0, mu) = (0, {self.mu:g}), "
                f"got {self.eps!r}; eps >= mu makes the CLF constraint infeasible where "
                "z = omega_tilde = 0 (docs/theory.md)"
            )

    def _checked_obstacles(self) -> tuple[tuple[float, ...], ...]:
        obstacles = tuple(tuple(obstacle) for obstacle in self.obstacles)
        if not N_OBSTACLES_BOUNDS.contains(len(obstacles)):
            raise ValueError(
                f"parameter n_obstacles ({N_OBSTACLES_BOUNDS.description}) must be "
                f"{N_OBSTACLES_BOUNDS.requirement()}, got {len(obstacles)}"
            )
        unbounded = Bounds("", -math.inf, True)
        checked = []
        for k, obstacle in enumerate(obstacles, start=1):
            names = obstacle_names(k)
            if len(obstacle) != len(names):
                raise ValueError(f"obstacle {k} needs the 6 coefficients {', '.join(names)}")
            checked.append(
                tuple(unbounded.check(n, c) for n, c in zip(names, obstacle, strict=True))
            )
        return tuple(checked)

    @property
    def n_obstacles(self) -> int:
        return len(self.obstacles)

    @property
    def has_limits(self) -> bool:
        """True if an input limit u1_max or u2_max is set (> 0)."""
        return self.u1_max > 0.0 or self.u2_max > 0.0

    def replace(self, **changes: Any) -> ControllerParams:
        """A copy with some fields changed (validated again)."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"unknown controller parameter(s): {', '.join(sorted(unknown))}")
        return replace(self, **changes)

    def with_public(self, values: Mapping[str, Any]) -> ControllerParams:
        """A copy with parameters changed by their public names (``lambda``, ``k_rho``,
        ``n_obstacles``, ``h2_c0`` ...; ``h_c0`` ... is accepted for ``h1_c0`` ...).

        Raises
        ------
        ValueError
            For an unknown or retired name, or coefficients of an obstacle beyond
            ``n_obstacles``.
        """
        changes: dict[str, Any] = {}
        obstacles = [list(o) for o in self.obstacles]
        n = values.get("n_obstacles", self.n_obstacles)
        n = int(N_OBSTACLES_BOUNDS.check("n_obstacles", n))
        unset = [[math.nan] * len(COEFFICIENT_NAMES) for _ in range(MAX_OBSTACLES)]
        obstacles = (obstacles + unset)[:n]
        for name, value in values.items():
            if name == "n_obstacles":
                continue
            k, coefficient = obstacle_slot(name)
            if k is None:
                changes[field_name(name)] = value
            elif k > n:
                raise ValueError(f"parameter {name} belongs to obstacle {k} but n_obstacles = {n}")
            else:
                obstacles[k - 1][COEFFICIENT_NAMES.index(coefficient)] = value
        for k, obstacle in enumerate(obstacles, start=1):
            missing = [
                nm for nm, c in zip(obstacle_names(k), obstacle, strict=True) if math.isnan(c)
            ]
            if missing:
                raise ValueError(f"obstacle {k} of n_obstacles = {n} has no {', '.join(missing)}")
        return replace(self, **changes, obstacles=tuple(map(tuple, obstacles)))

    def as_dict(self) -> dict[str, Any]:
        """``{field: value}`` (Python names)."""
        return asdict(self)

    def as_public_dict(self, all_slots: bool = False) -> dict[str, float | int]:
        """``{public name: value}``: FMU variables, scenario keys, summary.json; the
        obstacles as ``n_obstacles`` and ``h1_c0 ... hN_cyy``. ``all_slots``: every name
        of PUBLIC_NAMES, the obstacle slots beyond ``n_obstacles`` 0 (the FMU's starts)."""
        out: dict[str, float | int] = {
            public_name(f.name): getattr(self, f.name)
            for f in fields(self)
            if f.name != "obstacles"
        }
        out["n_obstacles"] = self.n_obstacles
        for k, obstacle in enumerate(self.obstacles, start=1):
            out |= dict(zip(obstacle_names(k), obstacle, strict=True))
        return {name: out.get(name, 0.0) for name in PUBLIC_NAMES} if all_slots else out

    def h_each(self, x: Any, y: Any) -> list[Any]:
        """Every h_i(x, y), the first first (works on arrays)."""
        return [
            c0 + cx * x + cy * y + cxx * x * x + cxy * x * y + cyy * y * y
            for c0, cx, cy, cxx, cxy, cyy in self.obstacles
        ]

    def h(self, x: Any, y: Any) -> Any:
        """The safe-set function h(x, y) = min_i h_i(x, y) (works on arrays); with one
        obstacle the paper's h."""
        import numpy as np

        each = self.h_each(x, y)
        return each[0] if len(each) == 1 else np.minimum.reduce(each)


def obstacle_slot(name: str) -> tuple[int | None, str | None]:
    """(k, coefficient) of a public name ``hk_<coefficient>`` (h_c0 ... is obstacle 1)."""
    name = ALIASES.get(name, name)
    head, _, coefficient = name.partition("_")
    if head[:1] == "h" and head[1:].isdigit() and coefficient in COEFFICIENT_NAMES:
        k = int(head[1:])
        if 1 <= k <= MAX_OBSTACLES:
            return k, coefficient
    return None, None


#: Public names of all controller parameters, in the FMU's order (obstacles last).
PUBLIC_NAMES = (
    *(public_name(f.name) for f in fields(ControllerParams) if f.name != "obstacles"),
    "n_obstacles",
    *(n for k in range(1, MAX_OBSTACLES + 1) for n in obstacle_names(k)),
)
EXAMPLE1 = ControllerParams()
EXAMPLE2 = ControllerParams(H_v=1.0, H_omega=1.0, obstacles=((1.0, -1.0, 0.0, 0.0, 0.0, 8.0),))
