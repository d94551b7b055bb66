"""The plans of the project's studies: which runs each one makes (``cosim.experiments.pipeline``).

- the sample-rate study (``study_configs``): the paper's three controllers over Ts x d, the
  robust QP variants, Example 2 with input limits, the deadlock remedy in ``blocked`` and
  the continuous-time references;
- the study of any scenarios (``sweep_configs``): given controllers and variants over Ts x d;
- the statistical study (``stats_configs``): random initial states per grid point;
- the coupling study (``coupling_configs``): Gauss-Seidel against Jacobi;
- the demo (``demo_configs``): references and co-simulations whose trajectories it draws.

The goal benchmark's plan is ``cosim.experiments.goal_benchmark.benchmark_configs``.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import product

from cosim.engine.timing import COUPLINGS
from cosim.experiments.demo_defaults import (
    DEMO_PERIODS,
    DEMO_STEP,
    REMEDY_SCENARIO,
    REMEDY_VARIANTS,
)
from cosim.experiments.ic_region import sample_initial_states
from cosim.experiments.scenarios import load_scenario
from cosim.experiments.study_defaults import STUDY_DELAYS, STUDY_TS
from cosim.experiments.sweep import RunConfig, SweepGrid
from fmu_controller.settings import (
    DEFAULT_SETTINGS,
    acts_in_continuous_time,
    variant_axes,
    variant_settings,
)
from fmu_controller.vocabulary import EXAMPLES, MODES

#: Defaults of the statistical study: initial states per grid point, its grid, variants.
DEFAULT_N = 200
STATS_TS = (1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2, 1e-1)
STATS_DELAYS = (0, 1, 2)
STATS_VARIANTS = ("qp", "qp+margin")
#: The coupling study's grid: sample periods (s) and communication steps per sample.
SAMPLE_PERIODS = (1e-3, 1e-2, 2e-2)
STEPS_PER_SAMPLE = (1, 10)
#: Example 2 with input limits (docs/theory.md, section 6): the QP over the same grid.
LIMITS_SCENARIO = "example2_limits"
#: One keep-out ellipse across the way (docs/theory.md, section 7): the paper's QP and the
#: deadlock remedy (``qp+detour``) over the same grid.
BLOCKED_SCENARIO = "blocked"


def study_configs() -> list[RunConfig]:
    """The default study: the paper's three controllers over Ts x d, the robust QP
    variants, the QP of Example 2 with input limits, the QP with and without the deadlock
    remedy in the ``blocked`` scenario, and the continuous-time references (Ts = 0); most
    expensive first."""
    timing = {"Ts": STUDY_TS, "delay_samples": STUDY_DELAYS}
    base = SweepGrid(settings=timing)
    margin = SweepGrid(settings=variant_axes("qp+margin") | timing)
    predict = SweepGrid(
        settings=variant_axes("qp+predict", "qp+margin+predict")
        | {"Ts": STUDY_TS, "delay_samples": STUDY_DELAYS[1:]}
    )
    limits = SweepGrid(scenarios=[LIMITS_SCENARIO], settings=variant_axes("qp") | timing)
    blocked = SweepGrid(
        scenarios=[BLOCKED_SCENARIO], settings=variant_axes("qp", "qp+detour") | timing
    )
    # the stuck QP is the slowest reference of all (the integrator creeps): first, and the
    # remedy's reference in the next batch of runs
    ref = {"Ts": 0.0}
    refs = [RunConfig.of(BLOCKED_SCENARIO, **variant_settings("qp"), **ref)]
    refs += [RunConfig.of(sc, controller=ctl, **ref) for sc in base.scenarios for ctl in MODES]
    refs.append(RunConfig.of(LIMITS_SCENARIO, controller="qp", **ref))
    refs.append(RunConfig.of(BLOCKED_SCENARIO, **variant_settings("qp+detour"), **ref))
    grids = (base, margin, predict, limits, blocked)
    configs = [c for g in grids for c in g.configs()]
    return refs + sorted(configs, key=lambda c: c.setting_values["Ts"])


def sweep_configs(
    scenarios: Sequence[str],
    controllers: Sequence[str] = MODES,
    Ts: Sequence[float] = STUDY_TS,
    delays: Sequence[int] = STUDY_DELAYS,
    variants: Sequence[str] = (),
    engine: str = "fmpy",
    stop_time: float | None = None,
) -> list[RunConfig]:
    """The study of any scenarios: the controllers and the extra variants (e.g.
    ``qp+margin``, ``qp+predict``: ``settings.variant_settings``) over Ts x d, and the
    continuous-time reference (Ts = 0) of each controller once, and of each ``+detour``
    variant (the remedy exists in continuous time; the margin and predictor do not).

    Raises
    ------
    ValueError
        On an unknown variant.
    """
    for v in variants:
        variant_settings(v)  # refuses an unknown variant, naming the known suffixes
    common = {"scenarios": list(scenarios), "engine": engine, "stop_time": stop_time}
    timing = {"Ts": [0.0, *Ts], "delay_samples": delays}
    grids = [SweepGrid(settings={"controller": list(controllers)} | timing, **common)]
    for v in variants:
        values = variant_settings(v)
        sampled_only = not acts_in_continuous_time(values)
        axes = variant_axes(v) | timing | ({"Ts": list(Ts)} if sampled_only else {})
        grids.append(SweepGrid(settings=axes, **common))
    return list(dict.fromkeys(c for g in grids for c in g.configs()))


def stats_configs(n: int = DEFAULT_N, seed: int = 0, engine: str = "native") -> list[RunConfig]:
    """Every run of the study: examples x variants x Ts x d x n initial states."""
    out = []
    for sc in EXAMPLES:
        states = sample_initial_states(load_scenario(sc), n, seed)
        for v, ts, d in product(STATS_VARIANTS, STATS_TS, STATS_DELAYS):
            settings = variant_settings(v) | {"Ts": ts, "delay_samples": d}
            if DEFAULT_SETTINGS.replace(**settings).redundant:
                continue
            for i, ic in enumerate(states):
                out.append(
                    RunConfig.of(sc, **settings, initial_state=ic, ic_index=i, engine=engine)
                )
    return out


def coupling_configs() -> list[RunConfig]:
    """The coupling study: the QP of both examples per Ts and communication steps per
    sample K, under each coupling order of the master."""
    return [
        RunConfig.of(name, controller="qp", Ts=Ts, plant_steps=K, coupling=coupling)
        for name, Ts, K in product(EXAMPLES, SAMPLE_PERIODS, STEPS_PER_SAMPLE)
        for coupling in COUPLINGS
    ]


def demo_configs(
    periods: Sequence[float] = DEMO_PERIODS, stop_time: float | None = None
) -> list[RunConfig]:
    """The demo: the continuous-time reference and the co-simulations at ``periods`` (plant
    step DEMO_STEP, no delay, no latency) of both examples with the three controllers, and
    of ``blocked`` with the QP and the deadlock remedy; the slowest reference (the stuck
    QP of ``blocked``) first."""
    remedy = [variant_settings(v) for v in REMEDY_VARIANTS]
    pairs = [(e, {"controller": c}) for e in EXAMPLES for c in MODES]
    pairs += [(REMEDY_SCENARIO, v) for v in remedy]
    common = {} if stop_time is None else {"stop_time": stop_time}
    refs = [RunConfig.of(REMEDY_SCENARIO, **v, Ts=0.0, **common) for v in remedy]
    refs += [RunConfig.of(e, **v, Ts=0.0, **common) for e, v in pairs[: -len(remedy)]]
    sampled = [
        RunConfig.of(
            e, **v, Ts=Ts, delay_samples=0, plant_steps=max(1, round(Ts / DEMO_STEP)), **common
        )
        for e, v in pairs
        for Ts in periods
    ]
    return refs + sampled


#: Every study entry point: (the command, the pipeline plan's name, the function that
#: makes its runs). They all execute through ``cosim.experiments.pipeline.execute``;
#: ``cosim architecture`` prints them.
ENTRY_POINTS = (
    ("cosim sweep, cosim.sweep", "sweep", "cosim.experiments.sweep.SweepGrid.configs"),
    ("cosim study", "study", "cosim.experiments.plans.study_configs"),
    ("cosim study --scenario, cosim.study", "sweep", "cosim.experiments.plans.sweep_configs"),
    ("cosim study --random-ics", "statistics", "cosim.experiments.plans.stats_configs"),
    (
        "cosim benchmark-goal",
        "goal_runs",
        "cosim.experiments.goal_benchmark.benchmark_configs",
    ),
    ("cosim coupling-study", "coupling", "cosim.experiments.plans.coupling_configs"),
    ("cosim demo", "demo", "cosim.experiments.plans.demo_configs"),
)
