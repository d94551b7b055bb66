"""The controller's settings: one frozen, typed record, defined once.

``ControllerSettings`` is everything the sampled-data controller takes: the mode, the
sample period, the delay, the sampled-data margin, the delay predictor, the deadlock
remedy and the paper's parameters (gains, limits, obstacles: ``ControllerParams``). Each
setting is a field declared with :func:`setting`, which carries its range, its default,
its description, where a scenario file puts it and whether it is one of the options named
by a study variant (``qp+margin+predict+detour``). Everything else is derived from the
fields: the FMU parameters and their C range checks (``COMPONENT_BOUNDS``,
``COMPONENT_DEFAULTS``), the scenario keys, the command-line options, the sweep rows, the
``summary.json`` fields and the docs tables. Adding a setting is a field here, its use in
the math (``controllers.py``, ``component.py``) and in the C kernel, and their tests
(docs/architecture.md, "Add a controller setting").
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from itertools import product
from typing import Any

from fmu_controller.params import EXAMPLE1, MAX_DELAY_SAMPLES, Bounds, ControllerParams
from fmu_controller.vocabulary import DEFAULT_TS, MODE_INDEX, MODES

#: Where a scenario file puts a setting: at the top level or under ``[sampling]``.
SECTIONS = ("top", "sampling")
#: The suffixes of the study variants' options, in the order a variant name lists them.
VARIANT_SUFFIXES = ("+margin", "+predict", "+detour", "+fade")


@dataclass(frozen=True)
class Setting:
    """What is known of one controller setting besides its value.

    Attributes
    ----------
    name : str
        The field of ``ControllerSettings``; also its scenario key, ``summary.json`` and
        sweep-row field and, with ``_`` as ``-`` and lower case, its command-line option.
    default : float, int, bool or str
    description : str
        One line for messages, FMU variables, ``--help`` and docs tables.
    bounds : Bounds or None
        The range of a number; None for a Boolean or a choice.
    choices : tuple of str or None
        The allowed names of a choice (``controller``); its FMU value is the index.
    fmu_name : str
        The FMU parameter (``mode`` for ``controller``).
    section : {"top", "sampling"}
        Where a scenario file puts it.
    sampled : bool
        It only acts on a sampled controller (Ts > 0): the continuous-time reference
        takes its default instead.
    variant : str or None
        The suffix of a study variant naming a non-default value (``+margin``).
    unit : str or None
    """

    name: str
    default: float | int | bool | str
    description: str
    bounds: Bounds | None = None
    choices: tuple[str, ...] | None = None
    fmu_name: str = ""
    section: str = "sampling"
    sampled: bool = True
    variant: str | None = None
    unit: str | None = None

    @property
    def option(self) -> str:
        """The command-line option (``--delay-samples``, ``--ts``)."""
        return "--" + self.name.lower().replace("_", "-")

    @property
    def kind(self) -> type:
        """The Python type of a value: bool, int, float or str."""
        return type(self.default)

    def check(self, value: Any) -> float | int | bool | str:
        """``value`` checked against the range, or ValueError naming the setting."""
        if self.choices is not None:
            if value not in self.choices:
                raise ValueError(
                    f"parameter {self.name} must be one of {self.choices}, got {value!r}"
                )
            return value
        if self.bounds is None:
            if not isinstance(value, bool):
                raise ValueError(f"{self.name} must be true or false, got {value!r}")
            return value
        return self.bounds.check(self.name, value)

    def to_fmu(self, value: Any) -> float | int | bool:
        """The FMU parameter's value (a choice as its index)."""
        return self.choices.index(value) if self.choices is not None else value

    def from_fmu(self, value: Any) -> Any:
        """The setting's value from its FMU parameter's value (checked)."""
        if self.choices is not None:
            index = self.fmu_bounds().check(self.fmu_name, value)
            return self.choices[index]
        return self.check(self.kind(value) if self.kind is not bool else bool(value))

    def fmu_bounds(self) -> Bounds | None:
        """The FMU parameter's range (a choice: the index range)."""
        if self.choices is None:
            return self.bounds
        names = ", ".join(f"{i} {name}" for i, name in enumerate(self.choices))
        return Bounds(f"{self.name}: {names}", 0, True, len(self.choices) - 1, integer=True)

    def requirement(self) -> str:
        """The allowed values as text (docs tables, ``--help``)."""
        if self.choices is not None:
            return "one of " + ", ".join(f"`{c}`" for c in self.choices)
        return "true or false" if self.bounds is None else self.bounds.range_text()


def setting(**what: Any) -> Any:
    """A ``ControllerSettings`` field with its :class:`Setting` (the name is filled in; the
    description is the range's if none is given)."""
    if "description" not in what:
        what["description"] = what["bounds"].description
    return field(default=what["default"], metadata={"setting": what})


def _flag(description: str, variant: str, **more: Any) -> Any:
    """An integer setting 0 (off) or 1 (on) named by the study variant suffix ``variant``."""
    return setting(
        default=0,
        bounds=Bounds(description, 0, True, 1, integer=True),
        variant=variant,
        **more,
    )


@dataclass(frozen=True)
class ControllerSettings:
    """Everything the sampled-data controller takes, validated on construction.

    Attributes
    ----------
    controller : {"nominal", "pmn", "qp"}
        The paper's controller (FMU parameter ``mode``, its index).
    Ts : float
        Sample period (s), > 0.
    delay_samples : int
        Computation delay d: u computed at t_k is applied from t_(k+d).
    margin_mode : int
        1: the QP with the sampled-data CBF margin over a hold of Ts (docs/theory.md §5).
    predict_delay : bool
        With d > 0, evaluate the controller at the state predicted d Ts ahead.
    deadlock_mode : int
        1: the deadlock remedy, detour waypoints around keep-out ellipses
        (docs/theory.md §7), sampled and in continuous time.
    barrier : int
        0: the paper's reciprocal CBF; 1: its kinetic term faded away from the obstacles
        (docs/theory.md §8), sampled and in continuous time.
    params : ControllerParams
        Gains, CLF/CBF weights, obstacles and input limits.

    Raises
    ------
    ValueError
        For a value out of its range, naming the setting and the range.
    """

    controller: str = setting(
        default="qp",
        description="the paper's controller: the nominal polar law, the pointwise min-norm "
        "controller or the CLF-CBF gamma-m QP",
        choices=MODES,
        fmu_name="mode",
        section="top",
        sampled=False,
    )
    Ts: float = setting(
        default=DEFAULT_TS,
        bounds=Bounds("sample period Ts in s"),
        unit="s",
    )
    delay_samples: int = setting(
        default=0,
        bounds=Bounds(
            "computation delay d in samples: u computed at t_k is applied from t_(k+d)",
            0,
            True,
            MAX_DELAY_SAMPLES,
            integer=True,
        ),
    )
    margin_mode: int = _flag(
        "0: the paper's QP; 1: QP with the sampled-data CBF margin over a hold of Ts "
        "(docs/theory.md, section 5)",
        "+margin",
    )
    deadlock_mode: int = _flag(
        "0: the paper's CLF about the goal; 1: the deadlock remedy, detour waypoints around "
        "keep-out ellipses with hysteresis (docs/theory.md, section 7)",
        "+detour",
        section="top",
        sampled=False,
    )
    predict_delay: bool = setting(
        default=False,
        description="with delay_samples > 0: evaluate the controller at the state predicted "
        "for the time its output will act",
        variant="+predict",
    )
    barrier: int = _flag(
        "0: the paper's barrier B = 1/h + eta^T H eta; 1: its kinetic term faded away from "
        "the obstacles, B = 1/h + s(h) eta^T H eta, s = h_fade / (h_fade + h) "
        "(docs/theory.md, section 8)",
        "+fade",
        section="top",
        sampled=False,
    )
    params: ControllerParams = EXAMPLE1

    def __post_init__(self) -> None:
        if not isinstance(self.params, ControllerParams):
            raise ValueError(f"params must be a ControllerParams, got {type(self.params)}")
        for s in SETTINGS:
            object.__setattr__(self, s.name, s.check(getattr(self, s.name)))

    def replace(self, **changes: Any) -> ControllerSettings:
        """A copy with settings changed by name (validated again); ``params`` may be a
        ControllerParams or a dict of overrides by public name (``lambda``, ``eps``)."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"unknown controller setting(s): {', '.join(sorted(unknown))}")
        if isinstance(changes.get("params"), Mapping):
            changes["params"] = self.params.with_public(changes["params"])
        return replace(self, **changes)

    def values(self) -> dict[str, Any]:
        """``{setting: value}`` of every setting but ``params`` (rows, summary.json)."""
        return {s.name: getattr(self, s.name) for s in SETTINGS}

    def fmu_values(self) -> dict[str, float | int | bool]:
        """Every parameter of ``SafetyController.fmu`` (and its Python drop-in)."""
        own = {s.fmu_name: s.to_fmu(getattr(self, s.name)) for s in SETTINGS}
        return own | self.params.as_public_dict()

    @classmethod
    def from_fmu_values(cls, values: Mapping[str, Any]) -> ControllerSettings:
        """The settings of FMU parameter values (defaults where not given).

        Raises
        ------
        ValueError
            For a name that is no parameter, or a value out of its range.
        """
        by_fmu = {s.fmu_name: s for s in SETTINGS}
        own = {by_fmu[k].name: by_fmu[k].from_fmu(v) for k, v in values.items() if k in by_fmu}
        params = EXAMPLE1.with_public({k: v for k, v in values.items() if k not in by_fmu})
        return cls(**own, params=params)

    def continuous(self) -> ControllerSettings:
        """The settings of the continuous-time reference: every ``sampled`` setting at its
        default (they have no meaning without a sample period)."""
        return replace(self, **{s.name: s.default for s in SETTINGS if s.sampled})

    @property
    def redundant(self) -> bool:
        """True if a setting cannot act: the predictor without a delay."""
        return cannot_act(self.values())

    @property
    def variant(self) -> str:
        """The study variant (``qp+margin+predict``, ``qp+detour``)."""
        return variant_of(self.values())

    @property
    def margin_hold(self) -> float:
        """The hold the QP's sampled-data margin covers: Ts, or 0 without the margin."""
        return self.Ts if self.margin_mode else 0.0


#: Every setting but ``params``, in the order of the fields.
SETTINGS: tuple[Setting, ...] = tuple(
    Setting(name=f.name, **{"fmu_name": f.name} | f.metadata["setting"])
    for f in fields(ControllerSettings)
    if "setting" in f.metadata
)
SETTING = {s.name: s for s in SETTINGS}
#: The settings a study variant's suffixes name, in the order of the suffixes.
OPTIONS = tuple(
    sorted((s for s in SETTINGS if s.variant), key=lambda s: VARIANT_SUFFIXES.index(s.variant))
)
#: The FMU parameters of the settings: their ranges and start values.
COMPONENT_BOUNDS: dict[str, Bounds] = {
    s.fmu_name: s.fmu_bounds() for s in SETTINGS if s.fmu_bounds() is not None
}
COMPONENT_DEFAULTS: dict[str, float | int | bool] = {
    s.fmu_name: s.to_fmu(s.default) for s in SETTINGS
}
DEFAULT_SETTINGS = ControllerSettings()


def cannot_act(values: Mapping[str, Any]) -> bool:
    """True if a settings row (missing = default) sets what cannot act: the predictor
    without a delay (undefined there)."""
    return bool(values.get("predict_delay")) and values.get("delay_samples", 0) == 0


def variant_of(values: Mapping[str, Any]) -> str:
    """The study variant of a settings row (``qp+margin+predict``); missing = default."""
    suffix = "".join(s.variant for s in OPTIONS if values.get(s.name, s.default) != s.default)
    return values.get("controller", DEFAULT_SETTINGS.controller) + suffix


def variant_settings(variant: str) -> dict[str, Any]:
    """The settings a study variant names: ``{"controller": "qp", "margin_mode": 1, ...}``,
    every option setting given (off where the name lacks its suffix).

    Raises
    ------
    ValueError
        For a name that is no mode followed by known suffixes in their order.
    """
    mode, *rest = variant.split("+")
    suffixes = ["+" + r for r in rest]
    known = list(VARIANT_SUFFIXES)
    if (
        mode not in MODE_INDEX
        or any(x not in known for x in suffixes)
        or suffixes != sorted(set(suffixes), key=known.index)
    ):
        raise ValueError(
            f"unknown variant {variant!r}: a mode ({', '.join(MODES)}) followed by any of "
            f"{', '.join(known)} in that order"
        )
    on = {s.name: _on(s) for s in OPTIONS if s.variant in suffixes}
    return {"controller": mode} | {s.name: on.get(s.name, s.default) for s in OPTIONS}


def acts_in_continuous_time(values: Mapping[str, Any]) -> bool:
    """True if every setting of ``values`` off its default acts without sampling (the
    deadlock remedy does; the margin and the predictor do not)."""
    return all(not SETTING[k].sampled for k, v in values.items() if v != SETTING[k].default)


def variant_axes(*variants: str) -> dict[str, list[Any]]:
    """Sweep axes spanning study variants: per setting, the values the variants take, in
    the order they first appear (``variant_axes("qp", "qp+detour")``)."""
    axes: dict[str, list[Any]] = {}
    for values in map(variant_settings, variants):
        for k, v in values.items():
            if v not in axes.setdefault(k, []):
                axes[k].append(v)
    return axes


def _on(s: Setting) -> Any:
    return True if s.kind is bool else 1


#: Every study variant: each mode with each combination of the options.
ALL_VARIANTS = tuple(
    variant_of({"controller": mode} | dict(zip((s.name for s in OPTIONS), values, strict=True)))
    for mode in MODES
    for values in product(*((s.default, _on(s)) for s in OPTIONS))
)


def variant_assignment(variant: str) -> str:
    """What a variant's options set, as the docs write it: ``deadlock_mode = 1``."""
    values = variant_settings(variant)
    return ", ".join(
        f"{s.name} = {str(values[s.name]).lower() if s.kind is bool else values[s.name]}"
        for s in OPTIONS
        if values[s.name] != s.default
    )


def variant_options(variant: str) -> str:
    """What a variant's options set, as ``cosim run`` options: ``--margin-mode 1
    --predict-delay``."""
    values = variant_settings(variant)
    return " ".join(
        s.option if s.kind is bool else f"{s.option} {values[s.name]}"
        for s in OPTIONS
        if values[s.name] != s.default
    )
