"""Translate a checked Modelica model (:class:`plants.modelica.FlatModel`) into the
FMU's ``model.c`` and variable list (:class:`fmi_runtime.ModelSpec`).

Variables, in value-reference order: the declared variables (declaration order),
then one ``der(x)`` per state, then the embedded solver's ``integratorTolerance`` and
``integratorMaxSteps`` (the most internal steps it takes in one communication step; past
that, ``fmi2DoStep`` returns fmi2Error with a message naming the limit and the time).

A state with a literal start is ``initial="exact"`` (settable before initialization); a
state whose start is an expression of parameters (``Real x(start = x0, fixed = true)``)
is ``initial="calculated"`` with no start attribute, an InitialUnknown depending on those
parameters, as Modelica tools export it (FMI 2.0.4, section 2.2.7, table of causality,
variability and initial: output/local continuous may be calculated; section 2.2.8:
InitialUnknowns depend on knowns only, so a derivative's initial dependencies reach
through such a state to its parameters). The runtime computes it at initialization
(``calculateStartValues``, ``HAS_CALCULATED_START``).
"""

from __future__ import annotations

import re
from pathlib import Path

from fmi_runtime.description import ModelSpec, Variable
from plants.modelica import FUNCTIONS, Binary, Call, Declaration, Expr, FlatModel, Name, Num, Unary

#: Default error tolerance of the Co-Simulation solver (see docs/plants.md).
DEFAULT_TOLERANCE = 1e-10
TOLERANCE_NAME = "integratorTolerance"
#: Default of the most internal solver steps in one communication step (docs/plants.md).
DEFAULT_MAX_STEPS = 1000
MAX_STEPS_NAME = "integratorMaxSteps"
#: The range of ``integratorMaxSteps`` (a whole number, checked by the runtime).
MAX_STEPS_RANGE = (1.0, 1e9)


def der_name(state: str) -> str:
    """FMI name of the derivative of ``state``."""
    return f"der({state})"


def c_literal(value: float) -> str:
    """A C ``double`` literal."""
    text = repr(float(value))
    return text if any(c in text for c in ".en") else text + ".0"


def derivative_unit(unit: str | None) -> str | None:
    """Unit of the time derivative: ``"m"`` -> ``"m/s"``, ``"m/s"`` -> ``"m/s2"``."""
    if not unit:
        return None
    match = re.fullmatch(r"(.*)/s(\d*)", unit)
    if match:
        return f"{match.group(1)}/s{int(match.group(2) or 1) + 1}"
    return None if "/" in unit else f"{unit}/s"


def to_c(expr: Expr, c_name: dict[str, str]) -> str:
    """C expression text of ``expr``; names map through ``c_name``."""
    if isinstance(expr, Num):
        return c_literal(expr.value)
    if isinstance(expr, Name):
        return "comp->d.time" if expr.name == "time" else f"R(VR_{c_name[expr.name]})"
    if isinstance(expr, Call):
        args = ", ".join(to_c(a, c_name) for a in expr.args)
        return f"{FUNCTIONS[expr.func][0]}({args})"
    if isinstance(expr, Unary):
        operand = to_c(expr.operand, c_name)
        return f"(-{operand})" if expr.op == "-" else operand
    if isinstance(expr, Binary):
        left, right = to_c(expr.left, c_name), to_c(expr.right, c_name)
        if expr.op == "^":
            return f"pow({left}, {right})"
        return f"({left} {expr.op} {right})"
    raise TypeError(f"not an expression: {expr!r}")


def _uses_time(flat: FlatModel, expr: Expr) -> bool:
    return "time" in flat.dependencies(expr, {"time"})


def _deps(
    flat: FlatModel, expr: Expr, knowns: set[str], order: list[str]
) -> tuple[str, ...] | None:
    """Sorted dependencies, or ``None`` (all) when the expression uses ``time``."""
    if _uses_time(flat, expr):
        return None
    found = flat.dependencies(expr, knowns)
    return tuple(n for n in order if n in found)


def _initial_deps(
    flat: FlatModel, expr: Expr, knowns: set[str], order: list[str]
) -> tuple[str, ...] | None:
    """Initial dependencies of ``expr``: calculated states replaced by their start's."""
    deps = _deps(flat, expr, knowns, order)
    if deps is None:
        return None
    starts = {d.name: d.start_expr for d in flat.states if d.start_expr is not None}
    found = set(deps) - set(starts)
    for name in set(deps) & set(starts):
        found |= flat.dependencies(starts[name], knowns)
    return tuple(n for n in order if n in found)


def variables(
    flat: FlatModel, tolerance: float = DEFAULT_TOLERANCE, max_steps: int = DEFAULT_MAX_STEPS
) -> list[Variable]:
    """The FMU variable list of ``flat``."""
    order = [d.name for d in flat.parameters + flat.inputs + flat.states]
    runtime_knowns = {d.name for d in flat.inputs + flat.states}  # Outputs, Derivatives
    init_knowns = runtime_knowns | {d.name for d in flat.parameters}  # InitialUnknowns
    state_names = {d.name for d in flat.states}
    result = []
    decl_order = sorted(flat.declarations.values(), key=lambda d: (d.line, d.col))
    for d in decl_order:
        common = dict(name=d.name, unit=d.unit, description=d.description)
        if d.prefix == "parameter":
            result.append(
                Variable(
                    causality="parameter",
                    variability="fixed",
                    initial="exact",
                    start=d.start,
                    min=d.min,
                    max=d.max,
                    **common,
                )
            )
        elif d.prefix == "input":
            result.append(
                Variable(
                    causality="input",
                    variability="continuous",
                    start=d.start if d.start is not None else 0.0,
                    min=d.min,
                    max=d.max,
                    **common,
                )
            )
        else:
            causality = "output" if d.prefix == "output" else "local"
            if d.name in state_names:
                deps = (d.name,)
                calculated = d.start_expr is not None
                result.append(
                    Variable(
                        causality=causality,
                        variability="continuous",
                        initial="calculated" if calculated else "exact",
                        start=None if calculated else (d.start if d.start is not None else 0.0),
                        dependencies=deps if causality == "output" else None,
                        initial_dependencies=(
                            _initial_deps(flat, Name(d.name, d.line, d.col), init_knowns, order)
                            if calculated
                            else None
                        ),
                        **common,
                    )
                )
            else:
                expr = flat.algebraic[d.name]
                result.append(
                    Variable(
                        causality=causality,
                        variability="continuous",
                        initial="calculated",
                        dependencies=(
                            _deps(flat, expr, runtime_knowns, order)
                            if causality == "output"
                            else None
                        ),
                        initial_dependencies=(
                            _initial_deps(flat, expr, init_knowns, order)
                            if causality == "output"
                            else None
                        ),
                        **common,
                    )
                )
    for s in flat.states:
        expr = flat.derivative[s.name]
        unit = derivative_unit(s.unit)
        result.append(
            Variable(
                name=der_name(s.name),
                causality="local",
                variability="continuous",
                initial="calculated",
                unit=unit,
                description=f"time derivative of {s.name}",
                derivative_of=s.name,
                dependencies=_deps(flat, expr, runtime_knowns, order),
                initial_dependencies=_initial_deps(flat, expr, init_knowns, order),
            )
        )
    result.append(
        Variable(
            name=TOLERANCE_NAME,
            causality="parameter",
            variability="fixed",
            initial="exact",
            start=tolerance,
            min=1e-15,
            max=1e-3,
            description="error tolerance (relative and absolute) of the embedded "
            "Dormand-Prince 5(4) Co-Simulation solver",
        )
    )
    result.append(
        Variable(
            name=MAX_STEPS_NAME,
            causality="parameter",
            variability="fixed",
            initial="exact",
            start=float(max_steps),
            min=MAX_STEPS_RANGE[0],
            max=MAX_STEPS_RANGE[1],
            description="most internal steps of the Co-Simulation solver in one "
            "communication step (a whole number); past it fmi2DoStep returns fmi2Error",
        )
    )
    return result


def model_c(flat: FlatModel, spec_vars: list[Variable]) -> str:
    """The ``model.c`` implementing the model hooks of ``fmi_runtime/c/model.h``."""
    c_name = {v.name: v.c_name for v in spec_vars}
    for s in flat.states:
        c_name[der_name(s.name)] = next(v.c_name for v in spec_vars if v.name == der_name(s.name))

    def assign(target: str, expr: Expr, decl: Declaration) -> str:
        return (
            f"    R(VR_{c_name[target]}) = {to_c(expr, c_name)};"
            f"  /* {Path(flat.file).name}:{flat.equation_line[decl.name]} */"
        )

    starts = [
        f"    R(VR_{v.c_name}) = {c_literal(v.start)};" for v in spec_vars if v.start is not None
    ]
    calculated = [
        f"    R(VR_{c_name[s.name]}) = {to_c(s.start_expr, c_name)};"
        f"  /* {Path(flat.file).name}:{s.line} */"
        for s in flat.states
        if s.start_expr is not None
    ]
    evaluate = [assign(d.name, flat.algebraic[d.name], d) for d in flat.algebraics]
    evaluate += [assign(der_name(s.name), flat.derivative[s.name], s) for s in flat.states]
    copy = [f"    dx[{k}] = R(VR_{c_name[der_name(s.name)]});" for k, s in enumerate(flat.states)]
    return "\n".join(
        [
            f"/* Generated from {Path(flat.file).name} by plants.c_model -- do not edit. */",
            "#include <math.h>",
            '#include "model.h"',
            "",
            "void setStartValues(ModelInstance *comp) {",
            *starts,
            "}",
            "",
            *(
                [
                    "/* the states whose start is an expression of parameters */",
                    "void calculateStartValues(ModelInstance *comp) {",
                    *calculated,
                    "}",
                    "",
                ]
                if calculated
                else []
            ),
            "fmi2Status validateParameters(ModelInstance *comp) {",
            "    (void)comp; /* ranges (min/max) are checked by the runtime */",
            "    return fmi2OK;",
            "}",
            "",
            "/* algebraic equations in dependency order, then the state derivatives */",
            "static void evaluate(ModelInstance *comp) {",
            *(evaluate or ["    (void)comp;"]),
            "}",
            "",
            "void calculateValues(ModelInstance *comp) { evaluate(comp); }",
            "",
            *(
                [
                    "void getDerivatives(ModelInstance *comp, fmi2Real dx[]) {",
                    "    evaluate(comp);",
                    *copy,
                    "}",
                    "",
                ]
                if flat.states
                else []
            ),
        ]
    )


def model_spec(
    flat: FlatModel, tolerance: float = DEFAULT_TOLERANCE, max_steps: int = DEFAULT_MAX_STEPS
) -> ModelSpec:
    """The :class:`~fmi_runtime.ModelSpec` of a checked model."""
    spec_vars = variables(flat, tolerance, max_steps)
    calculated_start = any(s.start_expr is not None for s in flat.states)
    return ModelSpec(
        model_identifier=flat.name,
        description=flat.description,
        variables=spec_vars,
        sources={},
        generated_sources={"model.c": model_c(flat, spec_vars)},
        model_exchange=bool(flat.states),
        tolerance_variable=TOLERANCE_NAME,
        max_steps_variable=MAX_STEPS_NAME,
        extra_config="#define HAS_CALCULATED_START 1" if calculated_start else "",
        default_experiment={"startTime": "0", "stopTime": "5", "stepSize": "1e-3"},
        generation_tool="safecosim plants.c_model",
    )
