"""Scenario files: one closed-loop experiment (safe set, gains, initial state, sampling).

A scenario is a TOML file::

    name = "example1"                 # optional, defaults to the file stem
    description = "..."               # optional
    stop_time = 8.0                   # s, > 0
    controller = "qp"                 # "nominal" | "pmn" | "qp"
    # ... the other controller settings of the top level (docs/scenarios.md)

    [initial_state]                   # all five required, finite, h(x, y) > 0
    x = 7.0
    y = 0.63
    theta = 2.55
    v = -3.73
    omega = 4.13

    [params]                          # optional overrides, by public name
    eps = 0.1                         # (lambda, k_rho, ...; h1_c0 ... h1_cyy: one obstacle)

    [[obstacles]]                     # optional, 1 to 8 tables: the safe set is the
    ellipse = { center = [2.0, 0.5], semi_axes = [1.0, 0.6], angle_deg = 30.0 }
    [[obstacles]]                     # intersection of every h_i > 0 (docs/scenarios.md)
    c0 = 1.0                          # or the coefficients c0 cx cy cxx cxy cyy
    cx = -1.0
    cyy = 8.0

    [limits]                          # optional input limits, 0 = none
    u1_max = 50.0                     # |u1| <= u1_max (m/s^2)
    u2_max = 50.0                     # |u2| <= u2_max (rad/s^2)

    [sampling]                        # optional
    Ts = 0.001                        # controller sample period (s), > 0
    delay_samples = 0                 # integer >= 0
    latency_steps = 0                 # integer >= 0
    plant_steps_per_sample = 1        # integer >= 1
    # ...                             # and the controller's sampled-data settings

    [region]                          # optional: random initial states (cosim sweep
    x = [5.0, 8.0]                    # --random-ics, cosim study); [lo, hi] per state,
    y = [-0.5, 0.5]                   # a state not given: its start +- half_widths
    half_widths = [0.5, 0.5, 0.25, 0.5, 0.5]   # x y theta v omega (the default)
    h_min = 0.0                       # a state is drawn if h(x, y) > h_min
    max_tries = 1000                  # draws per wanted state before giving up

The controller settings (``fmu_controller.settings``: ``controller`` and the deadlock remedy
at the top level, the sampled-data ones under ``[sampling]``) are read generically from
the record's fields. The goal, the origin, must be inside the safe set too: an obstacle
with h_i(0, 0) <= 0 (e.g. its coefficients' sign flipped) is refused, naming it.
``docs/scenarios.md`` documents every key with its type, unit, default and range.

The paper's two examples ship with the package (``cosim/scenarios/*.toml``); see
``list_scenarios``. Every key is checked: an unknown key or a bad value raises a
ValueError naming the key and the file.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass, field, fields
from dataclasses import replace as _dc_replace
from importlib import resources
from pathlib import Path
from typing import Any

from cosim.experiments.obstacles import parse_obstacles
from fmu_controller.params import (
    ALIASES,
    COEFFICIENT_NAMES,
    EPS_DESCRIPTION,
    PUBLIC_NAMES,
    RANGES,
    RETIRED,
    Bounds,
    ControllerParams,
    field_name,
    obstacle_slot,
)
from fmu_controller.settings import DEFAULT_SETTINGS, SETTING, SETTINGS, ControllerSettings
from fmu_controller.vocabulary import STATE_NAMES

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

#: The scenario's own keys under ``[sampling]`` (the master's timing, not the
#: controller's): (default, range, meaning).
_OWN_SAMPLING: dict[str, tuple[int, Bounds, str]] = {
    "latency_steps": (
        0,
        Bounds("", 0, True, integer=True),
        "transport latency L in communication steps (the plant gets u from L steps ago)",
    ),
    "plant_steps_per_sample": (
        1,
        Bounds("", 1, True, integer=True),
        "communication steps per sample: h = Ts / plant_steps_per_sample",
    ),
}
_SETTING_KEYS = {
    section: [s.name for s in SETTINGS if s.section == section] for section in ("top", "sampling")
}
#: Keys of ``[sampling]``: the sample period and delay, the master's timing, then the
#: controller's sampled-data options.
_SAMPLING_KEYS = (
    *_SETTING_KEYS["sampling"][:2],
    *_OWN_SAMPLING,
    *_SETTING_KEYS["sampling"][2:],
)
_TOP_KEYS = (
    "name",
    "description",
    "stop_time",
    *_SETTING_KEYS["top"],
    "initial_state",
    "params",
    "sampling",
    "obstacles",
    "limits",
    "region",
)
_LIMIT_KEYS = ("u1_max", "u2_max")
_REQUIRED_TOP_KEYS = ("stop_time", "controller", "initial_state")


#: Half-widths (x, y, theta, v, omega) of the default region around a scenario's start.
DEFAULT_HALF_WIDTHS = (0.5, 0.5, 0.25, 0.5, 0.5)
REGION_KEYS = (*STATE_NAMES, "half_widths", "h_min", "max_tries")


@dataclass(frozen=True)
class Region:
    """The box of random initial states of a scenario (``[region]``), safe part only.

    Attributes
    ----------
    half_widths : tuple of 5 floats
        Half-widths in (x, y, theta, v, omega) around the scenario's start, for every
        state without bounds of its own (>= 0).
    h_min : float
        A drawn state is kept if h(x, y) > h_min.
    max_tries : int
        Draws allowed per wanted state before the sampling gives up (>= 1).
    x, y, theta, v, omega : (lo, hi) or None
        Bounds of a state (lo <= hi, finite; m, m, rad, m/s, rad/s); None: around the start.

    Raises
    ------
    ValueError
        If a value is not finite, a bound is reversed, or max_tries < 1.
    """

    half_widths: tuple[float, ...] = DEFAULT_HALF_WIDTHS
    h_min: float = 0.0
    max_tries: int = 1000
    x: tuple[float, float] | None = None
    y: tuple[float, float] | None = None
    theta: tuple[float, float] | None = None
    v: tuple[float, float] | None = None
    omega: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        widths = self.half_widths
        if not isinstance(widths, (list, tuple)) or len(widths) != len(STATE_NAMES):
            raise ValueError(f"region.half_widths must have 5 values {STATE_NAMES}")
        for value in widths:
            if not (math.isfinite(_real("region.half_widths", value)) and value >= 0.0):
                raise ValueError(f"region.half_widths must be finite and >= 0, got {widths}")
        object.__setattr__(self, "half_widths", tuple(float(w) for w in widths))
        h_min = _real("region.h_min", self.h_min)
        if not math.isfinite(h_min):
            raise ValueError(f"region.h_min must be finite, got {h_min!r}")
        object.__setattr__(self, "h_min", h_min)
        object.__setattr__(self, "max_tries", _int_at_least("region.max_tries", self.max_tries, 1))
        for name in STATE_NAMES:
            bounds = getattr(self, name)
            if bounds is None:
                continue
            if not isinstance(bounds, (list, tuple)) or len(bounds) != 2:
                raise ValueError(f"region.{name} must be [lo, hi], got {bounds!r}")
            lo, hi = (_real(f"region.{name}", b) for b in bounds)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(
                    f"region.{name} must be finite [lo, hi] with lo <= hi, got {bounds}"
                )
            object.__setattr__(self, name, (lo, hi))

    def centre_and_half_widths(
        self, start: tuple[float, ...]
    ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(centre, half-widths) of the box per state, for a scenario starting at ``start``."""
        centre, widths = [], []
        for name, c, w in zip(STATE_NAMES, start, self.half_widths, strict=True):
            bounds = getattr(self, name)
            centre.append(c if bounds is None else (bounds[0] + bounds[1]) / 2)
            widths.append(w if bounds is None else (bounds[1] - bounds[0]) / 2)
        return tuple(centre), tuple(widths)

    def describe(self, scenario: Scenario) -> dict[str, object]:
        """JSON-able statement of the region for a scenario (bounds per state)."""
        bounds = {
            name: list(b) if b is not None else [c - w, c + w]
            for name, c, w, b in zip(
                STATE_NAMES,
                scenario.initial_state,
                self.half_widths,
                (getattr(self, n) for n in STATE_NAMES),
                strict=True,
            )
        }
        return {"bounds": bounds, "h_min": self.h_min, "max_tries": self.max_tries}

    def as_table(self) -> dict[str, Any]:
        """The ``[region]`` table of this region (explicit bounds only where given)."""
        table: dict[str, Any] = {
            "half_widths": list(self.half_widths),
            "h_min": self.h_min,
            "max_tries": self.max_tries,
        }
        return table | {n: list(getattr(self, n)) for n in STATE_NAMES if getattr(self, n)}


@dataclass(frozen=True)
class Scenario:
    """One closed-loop experiment, validated on construction.

    Attributes
    ----------
    name, description : str
    stop_time : float
        Simulated time span [0, stop_time] (s).
    initial_state : tuple of 5 floats
        (x, y, theta, v, omega) at t = 0; finite and strictly inside the safe set.
    settings : ControllerSettings
        Everything the controller takes (``fmu_controller.settings``): its fields
        (``controller``, ``Ts``, ``params`` ...) read as attributes of the scenario too.
    latency_steps : int
        Transport latency in plant steps (>= 0).
    plant_steps_per_sample : int
        Plant communication steps per controller sample (>= 1).
    region : Region
        Where random initial states are drawn (``cosim.experiments.ic_region``).
    source : str or None
        File the scenario was read from (for messages), None if built in code.

    Raises
    ------
    ValueError
        If a value is out of range, the initial state is not finite or not safe, or the
        goal (the origin) is not safe: h_i(0, 0) <= 0 for an obstacle i.
    """

    name: str
    stop_time: float
    initial_state: tuple[float, ...]
    settings: ControllerSettings = DEFAULT_SETTINGS
    description: str = ""
    latency_steps: int = 0
    plant_steps_per_sample: int = 1
    region: Region = field(default_factory=Region)
    source: str | None = None

    def __getattr__(self, name: str) -> Any:
        """A controller setting (``Ts``, ``controller``, ``params`` ...) of ``settings``."""
        if name != "settings" and name in _SETTINGS_FIELDS:
            return getattr(self.settings, name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def __post_init__(self) -> None:
        if not isinstance(self.settings, ControllerSettings):
            raise ValueError(f"settings must be a ControllerSettings, got {type(self.settings)}")
        object.__setattr__(self, "stop_time", _positive_float("stop_time", self.stop_time))
        for key, (_, bounds, _) in _OWN_SAMPLING.items():
            object.__setattr__(self, key, _int_at_least(key, getattr(self, key), int(bounds.low)))
        if not isinstance(self.region, Region):
            raise ValueError(f"region must be a Region, got {type(self.region)}")
        object.__setattr__(self, "initial_state", self._checked_initial_state())
        for k, h_goal in enumerate(self.params.h_each(0.0, 0.0), start=1):
            if not h_goal > 0.0:
                raise ValueError(
                    f"the goal (the origin) is outside the safe set: obstacle {k} has "
                    f"h_{k}(0, 0) = {h_goal:g} <= 0 (h_i must be > 0 outside the obstacle: "
                    "is the sign of its coefficients flipped?)"
                )

    def _checked_initial_state(self) -> tuple[float, ...]:
        state = tuple(self.initial_state)
        if len(state) != len(STATE_NAMES):
            raise ValueError(f"initial_state must have the 5 components {STATE_NAMES}")
        for name, value in zip(STATE_NAMES, state, strict=True):
            _real(f"initial_state.{name}", value)
            if not math.isfinite(value):
                raise ValueError(f"initial_state.{name} must be finite, got {value!r}")
        h0 = self.params.h(state[0], state[1])
        if not h0 > 0.0:
            raise ValueError(
                f"initial state (x, y) = ({state[0]:g}, {state[1]:g}) is outside the safe set: "
                f"h = {h0:g} <= 0"
            )
        return tuple(float(s) for s in state)

    def as_document(self) -> dict[str, Any]:
        """The scenario in the file format (module docstring), every value resolved:
        ``scenario_from_dict(sc.as_document())`` equals ``sc`` (but for ``source``).

        Every controller parameter is under ``[params]`` by its public name, except the
        obstacles (``[[obstacles]]``, as coefficients) and the limits (``[limits]``).
        """
        public = self.params.as_public_dict()
        limits = {k: public.pop(k) for k in _LIMIT_KEYS}
        params = {
            k: v for k, v in public.items() if k != "n_obstacles" and obstacle_slot(k)[0] is None
        }
        values = self.settings.values()
        return {
            "name": self.name,
            "description": self.description,
            "stop_time": self.stop_time,
            **{k: values[k] for k in _SETTING_KEYS["top"]},
            "initial_state": dict(zip(STATE_NAMES, self.initial_state, strict=True)),
            "params": params,
            "limits": limits,
            "sampling": {k: values[k] if k in values else getattr(self, k) for k in _SAMPLING_KEYS},
            "region": self.region.as_table(),
            "obstacles": [
                dict(zip(COEFFICIENT_NAMES, o, strict=True)) for o in self.params.obstacles
            ],
        }

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some fields or controller settings changed (validated again).

        ``params`` may be a ControllerParams or a dict of overrides by public name
        (``lambda``, ``k_rho``, ...).
        """
        own = {f.name for f in fields(self)}
        unknown = set(changes) - own - _SETTINGS_FIELDS
        if unknown:
            raise ValueError(f"unknown scenario field(s): {', '.join(sorted(unknown))}")
        settings = {k: changes.pop(k) for k in list(changes) if k in _SETTINGS_FIELDS}
        if settings:
            changes["settings"] = changes.get("settings", self.settings).replace(**settings)
        return _dc_replace(self, **changes)


#: The fields of ControllerSettings, read as attributes of a Scenario.
_SETTINGS_FIELDS = frozenset(f.name for f in fields(ControllerSettings))


def _real(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{key} must be a real number, got {value!r}")
    return float(value)


def _positive_float(key: str, value: Any) -> float:
    value = _real(key, value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{key} must be a finite number > 0, got {value!r}")
    return value


def _int_at_least(key: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{key} must be an integer >= {low}, got {value!r}")
    return value


def _check_keys(table: dict[str, Any], allowed: tuple[str, ...], where: str, src: str) -> None:
    for key in table:
        if key not in allowed:
            raise ValueError(
                f"{src}: unknown key {key!r} in {where}; allowed keys: {', '.join(allowed)}"
            )


def _table(doc: dict[str, Any], key: str, src: str) -> dict[str, Any]:
    value = doc.get(key, {})
    if not isinstance(value, dict):
        raise ValueError(f"{src}: {key!r} must be a table [{key}], got {value!r}")
    return value


def scenario_from_dict(doc: dict[str, Any], source: str = "<dict>") -> Scenario:
    """Build a Scenario from the parsed TOML document, checking every key.

    Parameters
    ----------
    doc : dict
        The parsed file (top-level keys as in the module docstring).
    source : str
        File name used in error messages; its stem is the default ``name``.

    Raises
    ------
    ValueError
        Naming the file and the offending key (unknown, missing or invalid).
    """
    _check_keys(doc, _TOP_KEYS, "the top level", source)
    for key in _REQUIRED_TOP_KEYS:
        if key not in doc:
            raise ValueError(f"{source}: missing required key {key!r}")
    init = _table(doc, "initial_state", source)
    _check_keys(init, STATE_NAMES, "[initial_state]", source)
    missing = [k for k in STATE_NAMES if k not in init]
    if missing:
        raise ValueError(f"{source}: [initial_state] is missing {', '.join(missing)}")
    overrides = _table(doc, "params", source)
    # retired spellings (lam) pass here and are refused, naming the new name, below
    _check_keys(overrides, (*PUBLIC_NAMES, *ALIASES, *RETIRED), "[params]", source)
    sampling = _table(doc, "sampling", source)
    _check_keys(sampling, _SAMPLING_KEYS, "[sampling]", source)
    for key in ("name", "description", "controller"):
        if key in doc and not isinstance(doc[key], str):
            raise ValueError(f"{source}: {key!r} must be a string, got {doc[key]!r}")
    try:
        params = ControllerParams().with_public(overrides)
    except ValueError as exc:
        raise ValueError(f"{source}: [params]: {exc}") from exc
    params = _with_obstacles_and_limits(params, doc, overrides, source)
    region = _table(doc, "region", source)
    _check_keys(region, REGION_KEYS, "[region]", source)
    try:
        given = {k: v for k, v in doc.items() if k in SETTING} | sampling
        settings = ControllerSettings(
            **{k: v for k, v in given.items() if k in SETTING}, params=params
        )
        return Scenario(
            name=doc.get("name", Path(source).stem),
            description=doc.get("description", ""),
            stop_time=doc["stop_time"],
            initial_state=tuple(init[k] for k in STATE_NAMES),
            settings=settings,
            region=Region(**region),
            source=source,
            **{k: sampling.get(k, default) for k, (default, _, _) in _OWN_SAMPLING.items()},
        )
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from exc


def _with_obstacles_and_limits(
    params: ControllerParams, doc: dict[str, Any], overrides: dict[str, Any], source: str
) -> ControllerParams:
    """``params`` with the ``[[obstacles]]`` and ``[limits]`` of a scenario document."""
    limits = _table(doc, "limits", source)
    _check_keys(limits, _LIMIT_KEYS, "[limits]", source)
    twice = sorted(set(limits) & set(overrides))
    if twice:
        raise ValueError(f"{source}: {', '.join(twice)} given in both [params] and [limits]")
    try:
        params = params.with_public(limits)
    except ValueError as exc:
        raise ValueError(f"{source}: [limits]: {exc}") from exc
    if "obstacles" not in doc:
        return params
    in_params = sorted(k for k in overrides if k == "n_obstacles" or obstacle_slot(k)[0])
    if in_params:
        raise ValueError(
            f"{source}: give the safe set either as [[obstacles]] or in [params] "
            f"({', '.join(in_params)}), not both"
        )
    return params.replace(obstacles=tuple(parse_obstacles(doc["obstacles"], source)))


def document_toml(doc: dict[str, Any]) -> str:
    """A scenario document (``Scenario.as_document``) as TOML text that loads back to it."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in doc.items() if not isinstance(v, (dict, list))]
    for key, value in doc.items():
        if isinstance(value, dict):
            lines += ["", f"[{key}]", *(f"{k} = {_toml_value(v)}" for k, v in value.items())]
        elif isinstance(value, list):
            for table in value:
                lines += ["", f"[[{key}]]", *(f"{k} = {_toml_value(v)}" for k, v in table.items())]
    return "\n".join(lines) + "\n"


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    return "[" + ", ".join(_toml_value(v) for v in value) + "]"


def describe_scenario(scenario: Scenario) -> str:
    """What ``cosim scenario check`` prints: the safe set at the start and at the goal,
    the region of random initial states, then the resolved scenario as TOML."""
    x0, y0 = scenario.initial_state[:2]
    at_start = ", ".join(f"{h:.6g}" for h in scenario.params.h_each(x0, y0))
    at_goal = ", ".join(f"{h:.6g}" for h in scenario.params.h_each(0.0, 0.0))
    region = scenario.region.describe(scenario)
    box = ", ".join(f"{k} in [{lo:.6g}, {hi:.6g}]" for k, (lo, hi) in region["bounds"].items())
    limits = [f"|{u[:2]}| <= {getattr(scenario.params, u):g}" for u in _LIMIT_KEYS]
    lines = [
        f"# {scenario.name} ({scenario.source}): valid",
        f"# {scenario.params.n_obstacles} obstacle(s); h_i at the start ({x0:g}, {y0:g}): "
        f"{at_start}; at the goal (0, 0): {at_goal}",
        "# input limits: "
        + (", ".join(limits) + " (0 = none)" if scenario.params.has_limits else "none"),
        f"# random initial states: {box}, h > {region['h_min']:g}, "
        f"at most {region['max_tries']} draws per state",
    ]
    return "\n".join(lines) + "\n\n" + document_toml(scenario.as_document())


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def parameter_table() -> str:
    """The Markdown tables of ``[params]`` and ``[sampling]`` (docs/scenarios.md): every key,
    its meaning, default and range, from ``fmu_controller.params``."""
    defaults = ControllerParams()
    rows = ["| `[params]` key | meaning | default | range |", "|---|---|---|---|"]
    for name in PUBLIC_NAMES:
        if name == "n_obstacles" or obstacle_slot(name)[0] is not None:
            continue
        field_ = field_name(name)
        if field_ == "eps":
            meaning, requirement = EPS_DESCRIPTION, "real in (0, mu)"
        else:
            meaning, requirement = RANGES[field_].description, RANGES[field_].range_text()
        default = getattr(defaults, field_)
        rows.append(f"| `{name}` | {_cell(meaning)} | {default:g} | {requirement} |")
    rows += ["", "| `[sampling]` key | meaning | default | range |", "|---|---|---|---|"]
    for key in _SAMPLING_KEYS:
        if key in _OWN_SAMPLING:
            default, bounds, meaning = _OWN_SAMPLING[key]
            requirement = bounds.range_text()
        else:
            s = SETTING[key]
            default, meaning, requirement = s.default, s.description, s.requirement()
        shown = str(default).lower() if isinstance(default, bool) else f"{default:g}"
        rows.append(f"| `{key}` | {_cell(meaning)} | {shown} | {requirement} |")
    return "\n".join(rows) + "\n"


def list_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package (``cosim/scenarios/*.toml``)."""
    folder = resources.files("cosim") / "scenarios"
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read a scenario: a shipped name (``list_scenarios()``) or a path to a TOML file.

    Raises
    ------
    ValueError
        If the name is unknown, the file cannot be read or parsed, or a key is unknown
        or invalid; the message names the file and the key.
    """
    text = str(name_or_path)
    path = Path(text)
    if not (path.suffix == ".toml" or path.exists()):
        names = list_scenarios()
        if text not in names:
            raise ValueError(
                f"unknown scenario {text!r}: not a file and not one of {', '.join(names)}"
            )
        resource = resources.files("cosim") / "scenarios" / f"{text}.toml"
        return _parse(resource.read_text(encoding="utf-8"), f"{text}.toml")
    try:
        content = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"cannot read scenario file {text}: {exc.strerror or exc}") from exc
    return _parse(content, text)


def _parse(content: str, source: str) -> Scenario:
    try:
        doc = tomllib.loads(content)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{source}: invalid TOML: {exc}") from exc
    return scenario_from_dict(doc, source)
