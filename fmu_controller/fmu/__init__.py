"""``SafetyController.fmu``: the sampled-data controller as a native FMI 2.0 CS FMU.

The variable list below is the FMU's interface (docs/controller-fmu.md). The parameter
start values and ranges come from ``ControllerParams`` (one definition, also used by
the Python component); ``params.c`` is generated from them at build time, ``kernel.c``
by ``fmu_controller.kernel_codegen`` from ``symbolic.py``; the hand-written C files
(``SOURCES``, one per part of the Python twin, listed in ``controller.h``) hold the FMI
hooks and the timing (``model.c``), the modes, the QPs, the margin, the predictor and the
deadlock remedy, and the state type (``controller_state.h``).
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

from fmi_runtime.build import build_fmu
from fmi_runtime.description import ModelSpec, Variable
from fmu_controller.component import DIAGNOSTIC_NAMES
from fmu_controller.fmu.params_c import params_header, params_source, state_config
from fmu_controller.params import (
    EPS_DESCRIPTION,
    EXAMPLE1,
    N_OBSTACLES_BOUNDS,
    RANGES,
    ControllerParams,
    field_name,
    obstacle_slot,
)
from fmu_controller.settings import (
    COMPONENT_BOUNDS,
    COMPONENT_DEFAULTS,
    SETTINGS,
    variant_assignment,
)
from fmu_controller.vocabulary import CONTROL_NAMES, STATE_NAMES

HERE = Path(__file__).resolve().parent
#: Where the generated C sources of the controller live (``cosim codegen``).
GENERATED_DIR = HERE / "generated"
MODEL_IDENTIFIER = "SafetyController"
#: The hand-written C sources and headers of the controller (in this folder), shipped in the
#: FMU's ``sources/``: ``controller.h`` says which file is the twin of which Python module.
SOURCES = (
    "model.c",
    "controllers.c",
    "qp.c",
    "multi_qp.c",
    "margin.c",
    "predictor.c",
    "detour.c",
    "special.c",
    "qp_solver.c",
    "controller.h",
    "controller_state.h",
    "qp_solver.h",
)
_UNITS = {
    "k_rho": "1/s",
    "k_alpha": "1/s",
    "k_z": "1/s",
    "k_omega": "1/s",
    "rho_min": "m",
    "u1_max": "m/s2",
    "u2_max": "rad/s2",
}
#: The settings of the margin and of the deadlock remedy, as the descriptions name them.
MARGIN, REMEDY = variant_assignment("qp+margin"), variant_assignment("qp+detour")
#: Unit and description of each input (the measured state, vocabulary.STATE_NAMES).
_STATE = {
    "x": ("m", "measured position x"),
    "y": ("m", "measured position y"),
    "theta": ("rad", "measured heading theta"),
    "v": ("m/s", "measured forward velocity v"),
    "omega": ("rad/s", "measured angular velocity omega"),
}
#: Type, unit and description of each output (vocabulary.CONTROL_NAMES, then
#: component.DIAGNOSTIC_NAMES).
_OUTPUTS = {
    "u1": ("Real", "m/s2", "translational acceleration command (held, delayed)"),
    "u2": ("Real", "rad/s2", "angular acceleration command (held, delayed)"),
    "h": ("Real", None, "safe-set function h = min_i h_i(x, y) at the last sample"),
    "B": ("Real", None, "largest reciprocal CBF B_i at the last sample (0 where h <= 0)"),
    "V": ("Real", None, "CLF calV = mu ln(V+1) + U at the last sample"),
    "delta1": ("Real", None, "QP relaxation delta_1 at the last sample"),
    "delta2": ("Real", None, "QP relaxation delta_2 at the last sample"),
    "margin_nu": (
        "Real",
        None,
        "sampled-data margin nu_B of the CBF constraint at the last sample "
        f"(0 unless {MARGIN} and certified)",
    ),
    "active_set": (
        "Integer",
        None,
        "active QP constraints at the last sample, bits: 1 CLF, 2^k the CBF of obstacle k, "
        "512 the limit u1_max, 1024 the limit u2_max (one obstacle: 0 none, 1 CLF, 2 CBF, "
        "3 both)",
    ),
    "safe": ("Boolean", None, "h > 0 at the last sample"),
    "feasible": (
        "Boolean",
        None,
        "false if the CBF rows and the input limits could not all hold at the last sample "
        "(then every CBF row was relaxed by cbf_slack)",
    ),
    "cbf_slack": ("Real", None, "slack sigma >= 0 of the relaxed CBF rows at the last sample"),
    "detour": (
        "Boolean",
        None,
        f"true if the deadlock remedy ({REMEDY}) aimed the CLF at a detour waypoint "
        "at the last sample, false if at the goal",
    ),
    "target_x": ("Real", "m", "x of the CLF's target at the last sample (0: the goal)"),
    "target_y": ("Real", "m", "y of the CLF's target at the last sample (0: the goal)"),
    "margin_ok": (
        "Boolean",
        None,
        f"false if {MARGIN} and the margin could not be met at the last sample "
        "(then the plain QP was applied)",
    ),
}
#: Order of the outputs in the variable list (value references), Reals first.
_OUTPUT_ORDER = sorted(
    (*CONTROL_NAMES, *DIAGNOSTIC_NAMES),
    key=lambda n: ("Real", "Integer", "Boolean").index(_OUTPUTS[n][0]),
)
#: Types of the component parameters (COMPONENT_DEFAULTS), by their default's type.
_KINDS = {bool: "Boolean", int: "Integer", float: "Real"}


def _param_description(field: str) -> str:
    return EPS_DESCRIPTION if field == "eps" else RANGES[field].description


def _component_parameter(name: str, start: float | int | bool) -> Variable:
    setting = next(s for s in SETTINGS if s.fmu_name == name)
    bounds = setting.fmu_bounds()
    description = setting.description if bounds is None else bounds.description
    if bounds is not None:
        description += f" ({bounds.requirement()})"
    return Variable(
        name,
        _KINDS[type(start)],
        causality="parameter",
        variability="fixed",
        initial="exact",
        start=start,
        unit=setting.unit,
        description=description,
    )


def variables(
    defaults: ControllerParams = EXAMPLE1,
    component_starts: Mapping[str, float | int | bool] = COMPONENT_DEFAULTS,
) -> list[Variable]:
    """The FMU's variables, in value-reference order within each type; the parameters
    start at ``component_starts`` (``mode``, ``Ts``, ...) and ``defaults``."""
    inputs = [
        Variable(
            n,
            causality="input",
            variability="continuous",
            start=0.0,
            unit=_STATE[n][0],
            description=_STATE[n][1],
        )
        for n in STATE_NAMES
    ]
    outputs = [
        Variable(
            n,
            _OUTPUTS[n][0],
            causality="output",
            variability="discrete",
            initial="calculated",
            unit=_OUTPUTS[n][1],
            description=_OUTPUTS[n][2],
            dependencies=STATE_NAMES,
            initial_dependencies=STATE_NAMES,
        )
        for n in _OUTPUT_ORDER
    ]
    params = [_component_parameter(n, v) for n, v in component_starts.items()]
    starts = defaults.as_public_dict(all_slots=True)
    params += [_controller_parameter(n, start) for n, start in starts.items()]
    return inputs + outputs + params


def _controller_parameter(name: str, start: float | int) -> Variable:
    if name == "n_obstacles":
        return Variable(
            name,
            "Integer",
            causality="parameter",
            variability="fixed",
            initial="exact",
            start=start,
            description=f"{N_OBSTACLES_BOUNDS.description} ({N_OBSTACLES_BOUNDS.requirement()})",
        )
    k, coefficient = obstacle_slot(name)
    if k is not None:
        description = (
            f"coefficient {coefficient} of obstacle {k}: h{k} = c0 + cx x + cy y + cxx x^2 "
            f"+ cxy x y + cyy y^2 > 0 is safe (used if n_obstacles >= {k})"
        )
    else:
        description = _param_description(field_name(name))
    return Variable(
        name,
        causality="parameter",
        variability="fixed",
        initial="exact",
        start=float(start),
        unit=_UNITS.get(name),
        description=description,
    )


def controller_spec(
    defaults: ControllerParams = EXAMPLE1,
    component_starts: Mapping[str, float | int | bool] = COMPONENT_DEFAULTS,
) -> ModelSpec:
    """The controller FMU: the hand-written ``SOURCES``; the sympy kernel and
    ``params.c``/``params.h`` generated (``GENERATED_DIR``). The parameters start at
    ``defaults`` and ``component_starts`` (as in :func:`variables`)."""
    return ModelSpec(
        model_identifier=MODEL_IDENTIFIER,
        description="Han & Wang safety-critical stabilization controller (nominal, PMN, "
        "CLF-CBF gamma-m QP) as a fixed-rate sampled-data controller with zero-order hold",
        variables=variables(defaults, component_starts),
        sources={
            **{name: (HERE / name).read_text() for name in SOURCES},
            "kernel.c": (GENERATED_DIR / "kernel.c").read_text(),
            "kernel.h": (GENERATED_DIR / "kernel.h").read_text(),
        },
        generated_sources={
            "params.c": params_source(defaults, component_starts),
            "params.h": params_header(),
        },
        model_exchange=False,
        custom_do_step=True,
        extra_config=state_config(),
        default_experiment={
            "startTime": "0",
            "stopTime": "20",
            "stepSize": repr(component_starts["Ts"]),
        },
    )


def controller_spec_fmi3() -> ModelSpec:
    """The controller as an FMI 3.0 Co-Simulation FMU: the same model and variables as
    :func:`controller_spec`, through the runtime's FMI 3 API layer (docs/controller-fmu.md)."""
    return replace(controller_spec(), fmi_version=3)


#: Model identifier of the clocked FMI 3.0 variant and the name of its input clock.
CLOCKED_IDENTIFIER = "SafetyControllerClocked"
SAMPLE_CLOCK = "sample"


def controller_spec_clocked() -> ModelSpec:
    """The clocked FMI 3.0 variant (docs/controller-fmu.md, "A clocked FMI 3.0 controller"):
    the FMI 3 controller with an input clock ``sample`` of period ``Ts`` (Co-Simulation with
    event mode; it samples when the clock ticks), its inputs (discrete) and outputs clocked by
    it; the same C files (``HAS_CLOCK`` in ``model.c``)."""
    from fmi_runtime.description import Clock

    spec = controller_spec_fmi3()
    inputs = [
        replace(v, variability="discrete") if v.causality == "input" else v for v in spec.variables
    ]
    return replace(
        spec,
        model_identifier=CLOCKED_IDENTIFIER,
        description=spec.description + "; samples when its input clock ticks (FMI 3 clock)",
        variables=inputs,
        clock=Clock(
            SAMPLE_CLOCK,
            interval="Ts",
            description="the sample instants t_k = t_start + k Ts: the controller samples "
            "its inputs and updates its outputs when this clock ticks",
        ),
    )


def controller_spec_with_starts(
    starts: Mapping[str, float | int | bool], suffix: str, stop_time: float | None = None
) -> ModelSpec:
    """A copy of :func:`controller_spec` whose parameters start at ``starts``.

    The copy is a model of its own (FMI 2.0 section 2.2.1: the GUID identifies the
    ``modelDescription.xml``, which holds the start values): model identifier
    ``SafetyController_<suffix>``, its own GUID (from the build digest), the start
    attributes of the XML and the C start values of ``params.c`` both from ``starts``.

    Parameters
    ----------
    starts
        ``{parameter name: start value}`` by FMU variable name (a component parameter such
        as ``mode`` or ``Ts``, or a ControllerParams one by its public name, e.g. ``lambda``,
        ``n_obstacles``, ``h2_c0``); parameters not named keep their start.
    suffix
        Appended to the model identifier; characters outside ``[A-Za-z0-9_]`` become ``_``.
    stop_time
        ``stopTime`` of the default experiment (default: the original's).

    Raises
    ------
    ValueError
        For a name that is no parameter of the FMU, or a value out of its range.
    """
    component = dict(COMPONENT_DEFAULTS)
    public = {}
    for name, value in starts.items():
        if name in COMPONENT_DEFAULTS:
            kind = type(COMPONENT_DEFAULTS[name])
            bounds = COMPONENT_BOUNDS.get(name)
            component[name] = kind(value if bounds is None else bounds.check(name, value))
        else:
            public[name] = value
    spec = controller_spec(EXAMPLE1.with_public(public), component)
    identifier = f"{MODEL_IDENTIFIER}_{re.sub(r'[^A-Za-z0-9_]', '_', suffix)}"
    experiment = dict(spec.default_experiment)
    if stop_time is not None:
        experiment["stopTime"] = repr(float(stop_time))
    return replace(
        spec,
        model_identifier=identifier,
        description=f"{spec.description}; start values of {suffix}",
        default_experiment=experiment,
    )


def build_controller_fmu(out_dir: str | os.PathLike | None = None, force: bool = False) -> Path:
    """Build (or reuse an up-to-date) ``SafetyController.fmu``."""
    return build_fmu(controller_spec(), out_dir, force)
