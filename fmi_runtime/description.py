"""One declaration of an FMU's variables, rendered as ``modelDescription.xml``,
``config.h`` and ``variables.c``.

The C runtime (``fmi_runtime/c``) needs, per variable, its value reference,
causality, variability, initial and range; the XML needs the same plus start
values, units and the ``ModelStructure``. Both are rendered here from one list of
:class:`Variable`, so the two can never disagree.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Literal
from xml.sax.saxutils import quoteattr

VarType = Literal["Real", "Integer", "Boolean"]

#: Source files of the runtime that every FMU compiles, besides the model's own, by FMI
#: version: the FMI 3 API layer forwards to the FMI 2 core (fmi_runtime/c/fmi3Functions.c).
RUNTIME_SOURCES = {
    2: ("fmi2Functions.c", "variables.c"),
    3: ("fmi2Functions.c", "fmi3Functions.c", "variables.c"),
}
#: FMI 3.0 type names of the variable types (FMI 3.0 section 2.4.7).
FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}

#: Log categories known to ``fmi2SetDebugLogging`` (must match fmi2Functions.c).
LOG_CATEGORIES = {
    "logStatusError": "Errors (always reported)",
    "logStatusWarning": "Warnings (always reported)",
    "logInfo": "Informational messages (when logging is on)",
}

_C_ENUM = {
    "causality": {
        "parameter": "CAUSALITY_PARAMETER",
        "calculatedParameter": "CAUSALITY_CALCULATED_PARAMETER",
        "input": "CAUSALITY_INPUT",
        "output": "CAUSALITY_OUTPUT",
        "local": "CAUSALITY_LOCAL",
        "independent": "CAUSALITY_INDEPENDENT",
    },
    "variability": {
        "constant": "VARIABILITY_CONSTANT",
        "fixed": "VARIABILITY_FIXED",
        "tunable": "VARIABILITY_TUNABLE",
        "discrete": "VARIABILITY_DISCRETE",
        "continuous": "VARIABILITY_CONTINUOUS",
    },
    "initial": {
        None: "INITIAL_NONE",
        "exact": "INITIAL_EXACT",
        "approx": "INITIAL_APPROX",
        "calculated": "INITIAL_CALCULATED",
    },
}

# SI base-unit exponents of the unit symbols the unit parser understands.
_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_UNIT_SYMBOLS: dict[str, dict[str, int]] = {
    "1": {},
    "kg": {"kg": 1},
    "g": {"kg": 1},  # factor ignored below; only used if someone writes g
    "m": {"m": 1},
    "s": {"s": 1},
    "A": {"A": 1},
    "K": {"K": 1},
    "mol": {"mol": 1},
    "cd": {"cd": 1},
    "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "Hz": {"s": -1},
}


@dataclass(frozen=True)
class Variable:
    """One FMI 2.0 scalar variable.

    Parameters
    ----------
    name
        FMI variable name (flat naming convention).
    type
        ``"Real"``, ``"Integer"`` or ``"Boolean"``.
    causality, variability, initial
        FMI 2.0 attributes; ``initial=None`` omits the attribute.
    start
        Start value (required for ``initial`` exact/approx and inputs).
    unit, description
        Unit string (Modelica syntax, e.g. ``"m/s2"``) and description.
    min, max
        Allowed range of a Real; checked by the runtime for parameters (at exit
        of initialization) and inputs (when set).
    derivative_of
        For a state derivative: the name of its state.
    dependencies
        Knowns (inputs and states) this output/derivative depends on; ``None``
        means "all" and omits the attribute.
    initial_dependencies
        Knowns at initialization (inputs, parameters, exact start values) this
        initial unknown depends on; ``None`` omits the attribute.
    """

    name: str
    type: VarType = "Real"
    causality: str = "local"
    variability: str = "continuous"
    initial: str | None = None
    start: float | int | bool | None = None
    unit: str | None = None
    description: str = ""
    min: float | None = None
    max: float | None = None
    derivative_of: str | None = None
    dependencies: tuple[str, ...] | None = None
    initial_dependencies: tuple[str, ...] | None = None

    @property
    def c_name(self) -> str:
        """C identifier used for ``VR_<c_name>``."""
        return re.sub(r"_+$", "", re.sub(r"\W+", "_", self.name))


@dataclass(frozen=True)
class Clock:
    """An FMI 3.0 input clock of fixed period (``intervalVariability="fixed"``, FMI 3.0
    section 2.4.7.4): the importer activates it in Event Mode every ``interval`` seconds,
    the value of the Real parameter ``interval`` after initialization
    (``fmi3GetIntervalDecimal``). Every input and output of the model is clocked by it.
    """

    name: str
    interval: str
    description: str = ""


@dataclass
class ModelSpec:
    """Everything needed to assemble one source FMU.

    Parameters
    ----------
    model_identifier
        FMI model identifier (also the binary's and the ``.fmu`` file's name).
    description
        Model description text.
    variables
        All scalar variables, in the order of ``ModelVariables``.
    sources
        Model specific C files ``{file name: text}`` (e.g. ``model.c``); the
        runtime adds ``fmi2Functions.c``, ``variables.c``, ``config.h``,
        ``model.h`` and the FMI headers.
    generated_sources
        Model specific C files rendered from Python definitions (e.g. a plant's
        ``model.c``); like ``sources``, and also kept in the tree by the client's
        code generator (``generated_files`` of :mod:`fmi_runtime.build`).
    model_exchange
        Offer the Model Exchange interface too (needs continuous states).
    custom_do_step
        The model implements ``doStep()`` (``HAS_DO_STEP``).
    tolerance_variable
        Name of the Real parameter holding the embedded solver's tolerance.
    max_steps_variable
        Name of the Real parameter holding the most internal steps the embedded solver
        takes in one communication step (a whole number; ``VR_INTEGRATOR_MAX_STEPS``).
    extra_config
        Extra C text appended to ``config.h`` (e.g. a ``ModelUserData`` typedef).
    default_experiment
        ``DefaultExperiment`` attributes, e.g. ``{"stopTime": "5", "stepSize": "1e-3"}``.
    generation_tool
        Value of the ``generationTool`` attribute.
    fmi_version
        2 (FMI 2.0: Co-Simulation, and Model Exchange if ``model_exchange``) or 3 (FMI 3.0
        through the API layer ``fmi3Functions.c``: Co-Simulation, and Model Exchange if
        ``model_exchange``).
    clock
        FMI 3 Co-Simulation only: the input :class:`Clock` of a sampled model
        (``hasEventMode="true"``; ``HAS_CLOCK`` in ``config.h``: the model samples when it
        ticks, ``fmi_runtime/c/model.h``).
    """

    model_identifier: str
    description: str
    variables: list[Variable]
    sources: dict[str, str]
    generated_sources: dict[str, str] = field(default_factory=dict)
    model_exchange: bool = True
    custom_do_step: bool = False
    tolerance_variable: str | None = None
    max_steps_variable: str | None = None
    extra_config: str = ""
    default_experiment: dict[str, str] = field(default_factory=dict)
    generation_tool: str = "safecosim fmi_runtime"
    fmi_version: int = 2
    clock: Clock | None = None

    @property
    def all_sources(self) -> dict[str, str]:
        """``sources`` and ``generated_sources``, by file name."""
        return self.sources | self.generated_sources

    def value_references(self) -> dict[str, int]:
        """Map each variable name to its value reference (index within its type)."""
        counters: dict[str, int] = {}
        refs = {}
        for v in self.variables:
            refs[v.name] = counters.get(v.type, 0)
            counters[v.type] = refs[v.name] + 1
        return refs

    def states(self) -> list[tuple[Variable, Variable]]:
        """(state, derivative) pairs in continuous-state order."""
        by_name = {v.name: v for v in self.variables}
        return [(by_name[v.derivative_of], v) for v in self.variables if v.derivative_of]

    def check(self) -> None:
        """Raise ``ValueError`` on an inconsistent variable list."""
        names = [v.name for v in self.variables]
        if len(set(names)) != len(names):
            raise ValueError("duplicate variable names")
        c_names = [v.c_name for v in self.variables]
        if len(set(c_names)) != len(c_names):
            raise ValueError("variable names collide as C identifiers")
        by_name = {v.name: v for v in self.variables}
        for v in self.variables:
            if v.derivative_of and v.derivative_of not in by_name:
                raise ValueError(f"{v.name}: unknown state {v.derivative_of}")
            for dep in (v.dependencies or ()) + (v.initial_dependencies or ()):
                if dep not in by_name:
                    raise ValueError(f"{v.name}: unknown dependency {dep}")
        if self.tolerance_variable and self.tolerance_variable not in by_name:
            raise ValueError(f"unknown tolerance variable {self.tolerance_variable}")
        if self.max_steps_variable and self.max_steps_variable not in by_name:
            raise ValueError(f"unknown step limit variable {self.max_steps_variable}")
        if self.model_exchange and self.custom_do_step:
            raise ValueError("a model with a custom doStep cannot offer Model Exchange")
        if self.fmi_version not in RUNTIME_SOURCES:
            raise ValueError(f"fmi_version must be 2 or 3, got {self.fmi_version!r}")
        if self.fmi_version == 3 and "time" in by_name:
            raise ValueError("FMI 3: the name time is the independent variable's")
        if self.clock is not None:
            interval = by_name.get(self.clock.interval)
            if self.fmi_version != 3 or self.model_exchange:
                raise ValueError("a clock needs FMI 3 Co-Simulation only")
            if interval is None or interval.type != "Real" or interval.causality != "parameter":
                raise ValueError(f"clock interval {self.clock.interval}: no Real parameter")
            if self.clock.name in by_name or self.clock.name == "time":
                raise ValueError(f"clock name {self.clock.name} is a variable's")

    def source_names(self) -> list[str]:
        """The C files the FMU compiles: the runtime's, then the model's."""
        runtime = RUNTIME_SOURCES[self.fmi_version]
        return [*runtime, *sorted(n for n in self.all_sources if n.endswith(".c"))]

    def fmi3_value_references(self) -> dict[str, int]:
        """FMI 3.0 value references (unique over all variables, section 2.4.7.1): 0 is
        the independent variable ``time``, then the Reals, Integers and Booleans in
        order, i.e. 1 + the number of variables of the types before + the FMI 2 one;
        ``fmi3Functions.c`` maps them back the same way."""
        refs = self.value_references()
        count = {t: sum(v.type == t for v in self.variables) for t in FMI3_TYPES}
        base = {"Real": 1, "Integer": 1 + count["Real"]}
        base["Boolean"] = base["Integer"] + count["Integer"]
        return {v.name: base[v.type] + refs[v.name] for v in self.variables}

    def fmi3_clock_reference(self) -> int:
        """The FMI 3.0 value reference of the clock: after every other variable."""
        return 1 + len(self.variables)


def parse_unit(unit: str) -> dict[str, int] | None:
    """SI base-unit exponents of a Modelica unit string, or ``None`` if unknown.

    Examples: ``"m/s2"`` -> ``{"m": 1, "s": -2}``, ``"N.m"`` -> ``{"kg": 1, "m": 2, "s": -2}``.
    """
    exponents: dict[str, int] = {}
    numerator, _, denominator = unit.partition("/")
    if "/" in denominator:
        return None
    for part, sign in ((numerator, 1), (denominator, -1)):
        if not part:
            continue
        for factor in part.split("."):
            match = re.fullmatch(r"([A-Za-z]+|1)(-?\d+)?", factor)
            if not match or match.group(1) not in _UNIT_SYMBOLS or match.group(1) == "g":
                return None
            power = sign * int(match.group(2) or 1)
            for base, exp in _UNIT_SYMBOLS[match.group(1)].items():
                exponents[base] = exponents.get(base, 0) + power * exp
    return {k: e for k, e in exponents.items() if e}


def _format_real(value: float) -> str:
    return repr(float(value))


def _format_start(v: Variable) -> str:
    if v.type == "Boolean":
        return "true" if v.start else "false"
    if v.type == "Integer":
        return str(int(v.start))
    return _format_real(v.start)


def _unknown(index: dict[str, int], v: Variable, deps: tuple[str, ...] | None) -> str:
    text = f'    <Unknown index="{index[v.name]}"'
    if deps is not None:
        text += f' dependencies="{" ".join(str(index[d]) for d in deps)}"'
    return text + "/>"


def initial_unknowns(spec: ModelSpec) -> list[Variable]:
    """Variables that FMI 2.0 requires in ``ModelStructure/InitialUnknowns``."""
    result = []
    states = {s.name for s, _ in spec.states()} | {d.name for _, d in spec.states()}
    for v in spec.variables:
        calculated = v.initial in ("approx", "calculated")
        if (v.causality == "output" and calculated) or v.causality == "calculatedParameter":
            result.append(v)
        elif v.name in states and calculated:
            result.append(v)
    return result


def render_model_description(spec: ModelSpec, guid: str) -> str:
    """The ``modelDescription.xml`` text of ``spec``."""
    spec.check()
    refs = spec.value_references()
    index = {v.name: i + 1 for i, v in enumerate(spec.variables)}
    files = "\n".join(f'      <File name="{name}"/>' for name in spec.source_names())
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<!-- Generated by fmi_runtime.description: do not edit. -->",
        "<fmiModelDescription",
        '  fmiVersion="2.0"',
        f"  modelName={quoteattr(spec.model_identifier)}",
        f"  guid={quoteattr(guid)}",
        f"  description={quoteattr(spec.description)}",
        f"  generationTool={quoteattr(spec.generation_tool)}",
        '  variableNamingConvention="flat"',
        '  numberOfEventIndicators="0">',
    ]
    common = (
        f'modelIdentifier="{spec.model_identifier}" canNotUseMemoryManagementFunctions="true" '
        'canGetAndSetFMUstate="true" canSerializeFMUstate="true"'
    )
    if spec.model_exchange:
        lines += [
            f"  <ModelExchange {common}>",
            "    <SourceFiles>",
            files,
            "    </SourceFiles>",
            "  </ModelExchange>",
        ]
    lines += [
        f'  <CoSimulation {common} canHandleVariableCommunicationStepSize="true">',
        "    <SourceFiles>",
        files,
        "    </SourceFiles>",
        "  </CoSimulation>",
    ]
    lines += _units_categories_experiment(spec)
    lines.append("  <ModelVariables>")
    for v in spec.variables:
        attrs = [
            f"name={quoteattr(v.name)}",
            f'valueReference="{refs[v.name]}"',
            f'causality="{v.causality}"',
            f'variability="{v.variability}"',
        ]
        if v.initial:
            attrs.append(f'initial="{v.initial}"')
        if v.description:
            attrs.append(f"description={quoteattr(v.description)}")
        type_attrs = []
        if v.start is not None:
            type_attrs.append(f'start="{_format_start(v)}"')
        if v.unit:
            type_attrs.append(f"unit={quoteattr(v.unit)}")
        if v.min is not None and math.isfinite(v.min):
            type_attrs.append(f'min="{_format_real(v.min)}"')
        if v.max is not None and math.isfinite(v.max):
            type_attrs.append(f'max="{_format_real(v.max)}"')
        if v.derivative_of:
            type_attrs.append(f'derivative="{index[v.derivative_of]}"')
        lines.append(f"    <ScalarVariable {' '.join(attrs)}>")
        lines.append(f"      <{v.type} {' '.join(type_attrs)}/>".replace(" />", "/>"))
        lines.append("    </ScalarVariable>")
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    outputs = [v for v in spec.variables if v.causality == "output"]
    if outputs:
        lines.append("    <Outputs>")
        lines += ["  " + _unknown(index, v, v.dependencies) for v in outputs]
        lines.append("    </Outputs>")
    if spec.states():
        lines.append("    <Derivatives>")
        lines += ["  " + _unknown(index, d, d.dependencies) for _, d in spec.states()]
        lines.append("    </Derivatives>")
    unknowns = initial_unknowns(spec)
    if unknowns:
        lines.append("    <InitialUnknowns>")
        lines += ["  " + _unknown(index, v, v.initial_dependencies) for v in unknowns]
        lines.append("    </InitialUnknowns>")
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def _units_categories_experiment(spec: ModelSpec) -> list[str]:
    """``UnitDefinitions``, ``LogCategories`` and ``DefaultExperiment`` (FMI 2.0 and 3.0)."""
    lines = []
    units = sorted({v.unit for v in spec.variables if v.unit})
    if units:
        lines.append("  <UnitDefinitions>")
        for unit in units:
            base = parse_unit(unit)
            if base is None:
                lines.append(f"    <Unit name={quoteattr(unit)}/>")
            else:
                attrs = "".join(f' {k}="{base[k]}"' for k in _BASE_UNITS if k in base)
                lines.append(f"    <Unit name={quoteattr(unit)}><BaseUnit{attrs}/></Unit>")
        lines.append("  </UnitDefinitions>")
    lines.append("  <LogCategories>")
    for name, text in LOG_CATEGORIES.items():
        lines.append(f'    <Category name="{name}" description={quoteattr(text)}/>')
    lines.append("  </LogCategories>")
    if spec.default_experiment:
        attrs = " ".join(f'{k}="{val}"' for k, val in spec.default_experiment.items())
        lines.append(f"  <DefaultExperiment {attrs}/>")
    return lines


def _fmi3_unknown(element: str, refs: dict[str, int], v: Variable, deps) -> str:
    text = f'    <{element} valueReference="{refs[v.name]}"'
    if deps is not None:
        text += f' dependencies="{" ".join(str(refs[d]) for d in deps)}"'
    return text + "/>"


def render_model_description_fmi3(spec: ModelSpec, token: str) -> str:
    """The FMI 3.0 ``modelDescription.xml`` of ``spec`` (Co-Simulation, and Model Exchange if
    ``spec.model_exchange``; FMI 3.0 section 2.4).

    The same variables as FMI 2.0, typed ``Float64``, ``Int32`` and ``Boolean``, with the
    value references of :meth:`ModelSpec.fmi3_value_references` and the independent
    variable ``time`` (section 2.4.7.4: exactly one); ``ModelStructure`` lists every
    output (``Output``), state derivative (``ContinuousStateDerivative``) and
    ``InitialUnknown`` (section 2.4.8) by value reference. ``token`` is the
    ``instantiationToken``.
    """
    spec.check()
    refs = spec.fmi3_value_references()
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<!-- Generated by fmi_runtime.description: do not edit. -->",
        "<fmiModelDescription",
        '  fmiVersion="3.0"',
        f"  modelName={quoteattr(spec.model_identifier)}",
        f"  instantiationToken={quoteattr(token)}",
        f"  description={quoteattr(spec.description)}",
        f"  generationTool={quoteattr(spec.generation_tool)}",
        '  variableNamingConvention="flat">',
        *(
            [
                f'  <ModelExchange modelIdentifier="{spec.model_identifier}" '
                'canGetAndSetFMUState="true" canSerializeFMUState="true"/>'
            ]
            if spec.model_exchange
            else []
        ),
        f'  <CoSimulation modelIdentifier="{spec.model_identifier}" '
        'canHandleVariableCommunicationStepSize="true" canGetAndSetFMUState="true" '
        f'canSerializeFMUState="true" hasEventMode="{str(spec.clock is not None).lower()}" '
        'providesIntermediateUpdate="false"/>',
        *_units_categories_experiment(spec),
        "  <ModelVariables>",
        '    <Float64 name="time" valueReference="0" causality="independent" '
        'variability="continuous" description="simulation time"/>',
    ]
    for v in spec.variables:
        attrs = [
            f"name={quoteattr(v.name)}",
            f'valueReference="{refs[v.name]}"',
            f'causality="{v.causality}"',
            f'variability="{v.variability}"',
        ]
        if v.initial:
            attrs.append(f'initial="{v.initial}"')
        if v.description:
            attrs.append(f"description={quoteattr(v.description)}")
        if v.start is not None:
            attrs.append(f'start="{_format_start(v)}"')
        if v.unit:
            attrs.append(f"unit={quoteattr(v.unit)}")
        if v.min is not None and math.isfinite(v.min):
            attrs.append(f'min="{_format_real(v.min)}"')
        if v.max is not None and math.isfinite(v.max):
            attrs.append(f'max="{_format_real(v.max)}"')
        if v.derivative_of:
            attrs.append(f'derivative="{refs[v.derivative_of]}"')
        if spec.clock is not None and v.causality in ("input", "output"):
            attrs.append(f'clocks="{spec.fmi3_clock_reference()}"')
        lines.append(f"    <{FMI3_TYPES[v.type]} {' '.join(attrs)}/>")
    if spec.clock is not None:
        lines.append(
            f"    <Clock name={quoteattr(spec.clock.name)} "
            f'valueReference="{spec.fmi3_clock_reference()}" causality="input" '
            f'variability="discrete" description={quoteattr(spec.clock.description)} '
            'intervalVariability="fixed"/>'
        )
    lines += ["  </ModelVariables>", "  <ModelStructure>"]
    lines += [
        _fmi3_unknown("Output", refs, v, v.dependencies)
        for v in spec.variables
        if v.causality == "output"
    ]
    lines += [
        _fmi3_unknown("ContinuousStateDerivative", refs, d, d.dependencies)
        for _, d in spec.states()
    ]
    clocked = spec.clock is not None  # clocked variables are no initial unknowns
    lines += [
        _fmi3_unknown("InitialUnknown", refs, v, v.initial_dependencies)
        for v in initial_unknowns(spec)
        if not (clocked and v.causality in ("input", "output"))
    ]
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def render_build_description(spec: ModelSpec) -> str:
    """``sources/buildDescription.xml`` of an FMI 3.0 source FMU (FMI 3.0 section 2.5.1)."""
    files = [f'      <SourceFile name="{name}"/>' for name in spec.source_names()]
    return "\n".join(
        [
            '<?xml version="1.0" encoding="UTF-8"?>',
            "<!-- Generated by fmi_runtime.description: do not edit. -->",
            '<fmiBuildDescription fmiVersion="3.0">',
            f'  <BuildConfiguration modelIdentifier="{spec.model_identifier}">',
            "    <SourceFileSet>",
            *files,
            "    </SourceFileSet>",
            "  </BuildConfiguration>",
            "</fmiBuildDescription>",
            "",
        ]
    )


def render_config_header(spec: ModelSpec, guid: str) -> str:
    """The ``config.h`` of ``spec`` (sizes, flags and ``VR_<name>`` macros)."""
    spec.check()
    refs = spec.value_references()
    count = {t: sum(v.type == t for v in spec.variables) for t in ("Real", "Integer", "Boolean")}
    lines = [
        "/* Generated by fmi_runtime.description -- do not edit. */",
        "#ifndef FMI_RUNTIME_CONFIG_H",
        "#define FMI_RUNTIME_CONFIG_H",
        "",
        f'#define MODEL_IDENTIFIER "{spec.model_identifier}"',
        f'#define MODEL_GUID "{guid}"',
        f"#define N_REALS {count['Real']}",
        f"#define N_INTEGERS {count['Integer']}",
        f"#define N_BOOLEANS {count['Boolean']}",
        f"#define NX {len(spec.states())}",
        f"#define HAS_MODEL_EXCHANGE {int(spec.model_exchange)}",
        f"#define HAS_DO_STEP {int(spec.custom_do_step)}",
        *([f"#define FMI_VERSION {spec.fmi_version}"] if spec.fmi_version != 2 else []),
        *(
            [
                "#define HAS_CLOCK 1",
                f"#define VR3_CLOCK {spec.fmi3_clock_reference()} /* Clock {spec.clock.name} */",
                "#define CLOCK_INTERVAL_VR VR_"
                + next(v.c_name for v in spec.variables if v.name == spec.clock.interval),
            ]
            if spec.clock is not None
            else []
        ),
        "",
    ]
    for v in spec.variables:
        lines.append(f"#define VR_{v.c_name} {refs[v.name]} /* {v.type} {v.name} */")
    if spec.tolerance_variable:
        c_name = next(v.c_name for v in spec.variables if v.name == spec.tolerance_variable)
        lines.append(f"#define VR_INTEGRATOR_TOLERANCE VR_{c_name}")
    if spec.max_steps_variable:
        c_name = next(v.c_name for v in spec.variables if v.name == spec.max_steps_variable)
        lines.append(f"#define VR_INTEGRATOR_MAX_STEPS VR_{c_name}")
    if spec.extra_config:
        lines += ["", spec.extra_config]
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def _c_bound(value: float | None, default: str) -> str:
    if value is None or math.isinf(value):
        return default if value is None else ("HUGE_VAL" if value > 0 else "-HUGE_VAL")
    return _format_real(value)


def render_variables_c(spec: ModelSpec) -> str:
    """The ``variables.c`` of ``spec``: the runtime's variable tables."""
    spec.check()
    refs = spec.value_references()
    # states computed at initialization: the runtime names their sources when refusing a set
    calculated_states = {s.name for s, _ in spec.states() if s.initial == "calculated"}
    lines = [
        "/* Generated by fmi_runtime.description -- do not edit. */",
        "#include <math.h>",
        '#include "model.h"',
        "",
    ]
    for vtype, table in (
        ("Real", "modelRealVariables"),
        ("Integer", "modelIntegerVariables"),
        ("Boolean", "modelBooleanVariables"),
    ):
        rows = []
        for v in spec.variables:
            if v.type != vtype:
                continue
            source = "NULL"
            if v.name in calculated_states and v.initial_dependencies:
                source = f'"{", ".join(v.initial_dependencies)}"'
            rows.append(
                f'    {{"{v.name}", {_C_ENUM["causality"][v.causality]}, '
                f"{_C_ENUM['variability'][v.variability]}, {_C_ENUM['initial'][v.initial]}, "
                f"{_c_bound(v.min, '-HUGE_VAL')}, {_c_bound(v.max, 'HUGE_VAL')}, {source}}}, "
                f"/* {refs[v.name]} */"
            )
        if not rows:
            rows = ['    {"", CAUSALITY_LOCAL, VARIABILITY_CONSTANT, INITIAL_NONE, 0, 0, NULL}']
        lines += [f"const VariableInfo {table}[] = {{", *rows, "};", ""]
    states = spec.states()
    state_refs = ", ".join(f"VR_{s.c_name}" for s, _ in states) or "0"
    der_refs = ", ".join(f"VR_{d.c_name}" for _, d in states) or "0"
    lines += [
        f"const fmi2ValueReference modelStateVRs[] = {{{state_refs}}};",
        f"const fmi2ValueReference modelDerivativeVRs[] = {{{der_refs}}};",
        "",
    ]
    return "\n".join(lines)
