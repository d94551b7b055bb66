"""The public Python API: the few entry points a co-simulation script or a user's own
test suite needs (``import cosim``).

- :func:`load_scenario` reads a scenario (a shipped name or a TOML file);
- :func:`run` co-simulates one scenario (the controller FMU against the plant FMU);
- :func:`reference` integrates its continuous-time closed loop;
- :func:`sweep` runs a grid of co-simulations through the study pipeline;
- :func:`study` runs the sample-rate study of some scenarios and writes its page;
- :func:`read_results` reads what a sweep or study wrote.

Every function takes the controller settings by name (``fmu_controller.settings``:
``controller``, ``Ts``, ``delay_samples`` and the options of the study variants).
docs/usage.md shows them at work; ``examples/test_my_scenario.py`` is a test file to
copy into a project of one's own.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.experiments.scenarios import Scenario
from cosim.experiments.scenarios import load_scenario as _load_scenario

Row = dict[str, Any]


def load_scenario(name_or_path: str | os.PathLike, **changes: Any) -> Scenario:
    """A scenario, with settings or fields changed by name.

    Parameters
    ----------
    name_or_path : str or path
        A shipped scenario (``example1``, ``example2``, ``blocked``, ...) or a TOML file
        (docs/scenarios.md).
    **changes
        Controller settings (``controller="qp"``, ``Ts=0.01``, ``delay_samples=1``),
        scenario fields (``stop_time``, ``initial_state``) or ``params={"eps": 0.2}``.

    Raises
    ------
    ValueError
        Naming the file and the key, for an unknown or invalid value.
    """
    scenario = _load_scenario(name_or_path)
    return scenario.replace(**changes) if changes else scenario


def run(
    scenario: Scenario | str | os.PathLike,
    *,
    out: str | os.PathLike | None = None,
    fmu_dir: str | os.PathLike | None = None,
    engine: str = "fmpy",
    **changes: Any,
):
    """Co-simulate a scenario: the controller FMU against the plant FMU.

    Parameters
    ----------
    scenario : Scenario, str or path
        A scenario, or what :func:`load_scenario` reads.
    out : path, optional
        Also write ``result.csv`` and ``summary.json`` there.
    fmu_dir : path, optional
        Where the FMUs are built if needed (default ``build/fmus``).
    engine : {"fmpy", "native"}
        The fmpy master (every variable recorded) or the C batch master (the plant's).
    **changes
        As :func:`load_scenario`.

    Returns
    -------
    cosim.experiments.run.RunResult
        ``summary`` (the metrics: ``min_h``, ``violated``, ``converged`` ...), ``t``,
        ``states``, ``u``, ``h`` and every recorded column in ``cosim``.
    """
    from cosim.experiments.native_run import run_scenario_native
    from cosim.experiments.records import record_cosim
    from cosim.experiments.run import run_scenario

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    sc = sc.replace(**changes) if changes else sc
    if engine not in ("fmpy", "native"):
        raise ValueError(f"engine must be fmpy or native, got {engine!r}")
    if engine == "native":
        from cosim.fmus import default_fmus

        fmus = default_fmus(fmu_dir)
        result = run_scenario_native(sc, controller_fmu=fmus["controller"], plant_fmu=fmus["plant"])
    else:
        result = run_scenario(sc, fmu_dir=fmu_dir)
    if out is not None:
        record_cosim(out, result)
    return result


def reference(scenario: Scenario | str | os.PathLike, **changes: Any):
    """The continuous-time closed loop of a scenario (the paper's controller acting
    continuously; solve_ivp DOP853).

    Returns
    -------
    cosim.experiments.reference.ReferenceResult
        ``summary()`` (the metrics), ``t``, ``states``, ``u``, ``h``, ``complete``.
    """
    from cosim.experiments.reference import simulate_reference

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    return simulate_reference(sc.replace(**changes) if changes else sc)


@dataclass
class Results:
    """What a sweep or study computed: one row per run (its settings and metrics).

    Attributes
    ----------
    rows : list of dict
        The finished runs: the scenario, every controller setting, ``latency_steps``,
        the initial state and the metrics (``min_h``, ``violated``, ``converged``,
        ``t_rho_001``, ``complete``, ...; docs/usage.md).
    failed : list of dict
        The runs that could not finish, with their ``error``.
    info : dict
        The run counts, wall time, FMU versions and provenance.
    """

    rows: list[Row]
    failed: list[Row] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)

    def where(self, **values: Any) -> list[Row]:
        """The rows whose columns equal ``values`` (``where(Ts=0.01, delay_samples=1)``)."""
        return [r for r in self.rows if all(r.get(k) == v for k, v in values.items())]

    def unsafe(self) -> list[Row]:
        """The rows that left the safe set (h <= 0 at some point) or did not complete:
        safety not shown. Failed runs are in ``failed``."""
        return [r for r in self.rows if r["violated"] or not r["complete"]]

    def largest_safe_Ts(self, **values: Any) -> float | None:
        """The largest sample period such that it and every smaller one of the rows
        matching ``values`` are safe (no row unsafe, none failed); None if the smallest
        is not."""
        chosen = self.where(**values)
        failed = [r for r in self.failed if all(r.get(k) == v for k, v in values.items())]
        periods = sorted({r["Ts"] for r in chosen + failed if r["Ts"] > 0})
        unsafe = [r for r in chosen if r["violated"] or not r["complete"]]
        bad = {r["Ts"] for r in failed + unsafe}
        best = None
        for ts in periods:
            if ts in bad:
                break
            best = ts
        return best


def sweep(
    scenarios: Sequence[str | os.PathLike] | str | os.PathLike,
    *,
    out: str | os.PathLike,
    settings: Mapping[str, Sequence[Any]] | None = None,
    random_ics: int = 0,
    seed: int = 0,
    stop_time: float | None = None,
    engine: str = "fmpy",
    jobs: int | None = None,
    executor: Any = None,
    scheduler: str | None = None,
    fmu_dir: str | os.PathLike | None = None,
    progress: bool = False,
) -> Results:
    """Run a grid of co-simulations (parallel, cached in ``out/cache``, resumable).

    Parameters
    ----------
    scenarios : name, path or a sequence of them
    out : path
        Everything the sweep writes: ``sweep.json`` (its data), ``sweep-rows.jsonl``,
        the cache.
    settings : mapping, optional
        Axes by controller setting: ``{"controller": ["qp"], "Ts": [1e-3, 1e-2],
        "delay_samples": [0, 1]}``; a setting not given takes its default (the
        controller: all three modes), ``Ts = 0`` is the continuous-time reference.
    random_ics, seed : int
        Also N random initial states per scenario (its ``[region]``), seeded.
    stop_time : float, optional
        Instead of the scenarios' own.
    engine : {"fmpy", "native"}
    jobs : int, optional
        Worker processes (default: the machine's cores).
    executor : concurrent.futures.Executor, optional
        Where the runs execute instead (e.g. a dask client's ``get_executor()``; its
        workers must see the FMU files at this machine's paths).
    scheduler : str, optional
        Run on dask.distributed, the FMUs and scenario files sent to the workers:
        ``"local:N"`` (N local worker processes) or a scheduler's ``"tls://HOST:PORT"``
        (the TLS files from dask's configuration, ``distributed.comm.tls``); docs/cluster.md.
    fmu_dir : path, optional
    progress : bool

    Returns
    -------
    Results

    Raises
    ------
    ValueError
        For an unknown setting or a bad value, before any run.
    """
    from cosim.experiments.pipeline import Execution, Plan, execute
    from cosim.experiments.sweep import SweepGrid

    if isinstance(scenarios, (str, os.PathLike)):
        scenarios = [scenarios]
    grid = SweepGrid(
        scenarios=[str(s) for s in scenarios],
        settings=dict(settings or {}),
        random_ics=random_ics,
        seed=seed,
        stop_time=stop_time,
        engine=engine,
    )
    how = Execution(
        fmu_dir=fmu_dir, jobs=jobs, executor=executor, progress=progress, scheduler=scheduler
    )
    try:
        data = execute(Plan("sweep", grid.configs()), out, how)
    finally:
        how.close()
    return Results(data["rows"], data["failed"], data["info"])


def study(
    scenarios: Sequence[str | os.PathLike] | str | os.PathLike,
    *,
    out: str | os.PathLike,
    controllers: Sequence[str] = ("qp",),
    Ts: Sequence[float] | None = None,
    delays: Sequence[int] | None = None,
    variants: Sequence[str] = (),
    engine: str = "fmpy",
    jobs: int | None = None,
    scheduler: str | None = None,
    fmu_dir: str | os.PathLike | None = None,
    progress: bool = False,
) -> Results:
    """The sample-rate study of some scenarios: the controllers and variants
    (``qp+margin``, ``qp+detour`` ...) over Ts x d with the continuous-time references,
    and its page ``out/study.md`` with figures (as ``cosim study --scenario``);
    ``scheduler`` as in :func:`sweep`.

    Returns
    -------
    Results
    """
    from cosim.experiments.pipeline import Execution, Plan, execute
    from cosim.experiments.plans import STUDY_DELAYS, STUDY_TS, sweep_configs
    from cosim.reports.study import write_report, write_sweep

    if isinstance(scenarios, (str, os.PathLike)):
        scenarios = [scenarios]
    configs = sweep_configs(
        [str(s) for s in scenarios],
        controllers,
        Ts or STUDY_TS,
        delays if delays is not None else STUDY_DELAYS,
        variants,
        engine,
    )
    how = Execution(fmu_dir=fmu_dir, jobs=jobs, progress=progress, scheduler=scheduler)
    try:
        data = execute(Plan("sweep", configs), out, how)
    finally:
        how.close()
    write_sweep(out, data["rows"])
    write_report(out, data["rows"])
    return Results(data["rows"], data["failed"], data["info"])


def read_results(out: str | os.PathLike, name: str = "sweep") -> Results:
    """What a sweep or study wrote into ``out`` (its data file ``out/<name>.json``:
    ``sweep`` for :func:`sweep`, :func:`study`, ``cosim sweep`` and ``cosim study
    --scenario``; ``study``, ``statistics``, ``demo``, ``coupling`` for the others)."""
    from cosim.experiments.pipeline import read_data

    data = read_data(Path(out), name)
    return Results(data["rows"], data["failed"], data["info"])
