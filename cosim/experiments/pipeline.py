"""The one study pipeline: a plan (the runs), an executor (where they run), a data file.

Every study command (sweep, study, the user and statistical studies, the goal benchmark,
the coupling study, the demo) builds a :class:`Plan` and hands it to :func:`execute`:

1. every run's scenario is resolved and validated, before any FMU is built;
2. the FMUs are built or reused (``cosim.fmus``) and the runs execute on the executor
   (:class:`Execution`: the default local process pool, any ``concurrent.futures``
   executor such as a dask client's, or a dask cluster by its address, ``scheduler``, to
   which the FMUs and scenario files travel as bytes, ``cosim.experiments.cluster``; cached
   per run and resumable, ``cosim.experiments.sweep.run_sweep``);
3. every row streams to ``OUT/<name>-rows.jsonl`` as it comes (cached ones too), so a
   study of any size keeps what it computed on disk;
4. the data file ``OUT/<name>.json`` is written: ``{"study", "info", "rows", "failed"}``,
   the info holding the plan's own description, the counts, the wall time, the FMU
   versions and the project's provenance.

Reports (``cosim.reports``) render pages and figures from such data alone; they never
build an FMU or run anything.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.engine.results import atomic_writer, write_json
from cosim.experiments.records import run_name
from cosim.experiments.sweep import BATCH_SIZE, RunConfig, flat_config, run_sweep
from fmu_controller.settings import variant_of

if TYPE_CHECKING:
    from cosim.experiments.cluster import TLS

Row = dict[str, Any]
#: Where a recording plan's runs write their trajectories: ``OUT/runs``.
RECORDS = "runs"


@dataclass
class Plan:
    """The runs of a study.

    Attributes
    ----------
    name : str
        Names the data files: ``OUT/<name>.json`` and ``OUT/<name>-rows.jsonl``.
    configs : sequence of RunConfig
    info : dict
        What the study is (its grid, seed, command), stored with the rows.
    batch_scale : int
        Runs per worker task, as a multiple of the engine's ``BATCH_SIZE``.
    keep : sequence of str or None
        Row columns kept in memory and in the data file (None: every column; the
        rows file always has all of them).
    record : bool
        Each run also records its trajectory into ``OUT/runs`` (``records.run_name``),
        for pages that draw trajectories; a run whose record is missing is run again.
    """

    name: str
    configs: Sequence[RunConfig]
    info: dict[str, Any] = field(default_factory=dict)
    batch_scale: int = 1
    keep: Sequence[str] | None = None
    record: bool = False


@dataclass
class Execution:
    """Where and how the runs of a plan execute.

    Attributes
    ----------
    fmu_dir : path, optional
        Where the project's FMUs are built if needed (default ``build/fmus``).
    cache : path, optional
        The run cache (default ``OUT/cache``).
    jobs : int, optional
        Workers of the default process pool (default: the machine's cores).
    executor : concurrent.futures.Executor, optional
        Instead of the default pool, e.g. ``dask.distributed.Client().get_executor()``.
    batch_size : int, optional
        Runs per worker task (default: the plan's engine's, times ``Plan.batch_scale``).
    run_timeout : float, optional
        Wall-clock budget of each run (s): a run over it fails, not cached.
    progress : bool
        A progress bar or progress lines on stderr.
    run : callable, optional
        The function executing one RunConfig (default ``run_one`` bound to the FMUs).
    scheduler : str, optional
        Run on a dask.distributed cluster instead (``cosim.experiments.cluster``):
        ``local:N`` starts N local worker processes, ``tls://HOST:PORT`` is a running
        scheduler (``tcp://`` only on this machine); the workers get the FMUs and the
        scenario files as bytes (``ShippedRunner``). Excludes ``jobs`` and ``executor``.
    tls : cluster.TLS, optional
        The client's TLS files for a remote scheduler (default: dask's configuration).

    The cluster of ``scheduler`` starts (or is connected to) at the first run to compute
    and serves every later ``execute`` with this Execution (a study of several rounds
    starts it once); :meth:`close` shuts it down, else the end of the process does.
    """

    fmu_dir: str | os.PathLike | None = None
    cache: str | os.PathLike | None = None
    jobs: int | None = None
    executor: Executor | None = None
    batch_size: int | None = None
    run_timeout: float | None = None
    progress: bool = True
    run: Callable[[RunConfig], Row] | None = None
    scheduler: str | None = None
    tls: TLS | None = None
    _cluster: Any = field(default=None, init=False, repr=False, compare=False)

    def close(self) -> None:
        """Shut the cluster of ``scheduler`` down, if one was started or connected to."""
        if self._cluster is not None:
            self._cluster.shutdown(cancel_futures=True)
            self._cluster = None


def validate(configs: Iterable[RunConfig]) -> None:
    """Resolve every run's scenario (ValueError naming the run and the problem)."""
    for cfg in configs:
        try:
            cfg.scenario_object()
        except ValueError as exc:
            raise ValueError(f"run of {cfg.scenario} {dict(cfg.settings)}: {exc}") from exc


def fmu_versions(fmus: dict[str, Path]) -> str:
    """The build digests of the FMUs (part of every cache key)."""
    parts = []
    for name in sorted(fmus):
        stamp = Path(f"{fmus[name]}.sha256")
        parts.append(f"{name}={stamp.read_text().strip() if stamp.exists() else 'unknown'}")
    return ";".join(parts)


def bound_runner(
    fmus: dict[str, Path], record_dir: str | os.PathLike | None = None
) -> Callable[[RunConfig], Row]:
    """``run_one`` bound to the FMU files (picklable, for worker processes);
    ``record_dir``: the runs record their trajectories there."""
    from functools import partial

    from cosim.experiments.sweep import run_one

    record = {} if record_dir is None else {"record_dir": str(record_dir)}
    return partial(run_one, fmus={k: str(v) for k, v in fmus.items()}, **record)


def prepare_runner(fmu_dir: str | os.PathLike | None = None) -> tuple[Callable, str]:
    """(``run_one`` bound to the built FMUs, their versions) for ``run_sweep``."""
    from cosim.fmus import default_fmus

    fmus = default_fmus(fmu_dir)
    return bound_runner(fmus), fmu_versions(fmus)


def data_path(out_dir: str | os.PathLike, name: str) -> Path:
    """The data file of a plan called ``name``: ``OUT/<name>.json``."""
    return Path(out_dir) / f"{name}.json"


def rows_path(out_dir: str | os.PathLike, name: str) -> Path:
    """The streamed rows of a plan called ``name``: ``OUT/<name>-rows.jsonl``."""
    return Path(out_dir) / f"{name}-rows.jsonl"


def execute(plan: Plan, out_dir: str | os.PathLike, how: Execution | None = None) -> dict:
    """Run a plan (cached, resumable) and write its data file; return the data.

    Raises
    ------
    ValueError
        If a run's scenario is invalid: before any FMU is built or run.
    """
    from cosim.experiments.run import provenance

    how = how or Execution()
    started = time.perf_counter()
    configs = list(dict.fromkeys(plan.configs))
    validate(configs)
    cluster = _cluster(how, plan)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    records = out / RECORDS if plan.record else None
    versions, fmus = "", {}
    run = how.run
    if run is None:
        from cosim.fmus import default_fmus

        fmus = default_fmus(how.fmu_dir)
        run, versions = bound_runner(fmus, records), fmu_versions(fmus)
        if cluster is not None:
            from cosim.experiments.cluster import ShippedRunner

            run = ShippedRunner.of(fmus, configs, records)
    engines = {c.engine for c in configs} or {"fmpy"}
    batch = how.batch_size or plan.batch_scale * max(BATCH_SIZE[e] for e in engines)
    cache = Path(how.cache if how.cache is not None else out / "cache")
    if records is not None:  # one cache file per run, dropped where its record is missing
        batch = 1
        for cfg in configs:
            if not (records / run_name(flat_config(cfg))).is_dir():
                (cache / f"{cfg.key(versions)}.json").unlink(missing_ok=True)
    kept: dict[int, Row] = {}
    stream = rows_path(out, plan.name)
    with atomic_writer(stream) as f:

        def sink(i: int, row: Row) -> None:
            f.write(json.dumps(row) + "\n")
            kept[i] = row if plan.keep is None else {k: row.get(k) for k in plan.keep}

        try:
            result = run_sweep(
                configs,
                cache,
                executor=cluster or how.executor,
                jobs=how.jobs,
                progress=how.progress,
                versions=versions,
                run=run,
                batch_size=batch,
                sink=sink,
                run_timeout=how.run_timeout,
            )
        except BaseException:  # Ctrl-C above all: the cluster's runs in flight are dropped
            how.close()
            raise
    workers = cluster.workers_used if cluster is not None else None
    rows = [kept[i] for i in sorted(kept)]
    computed = len(rows) - result.cached
    info = dict(plan.info) | {
        "runs": len(configs),
        "cached": result.cached,
        "computed": computed,
        "failed": len(result.failed),
        "jobs": (workers or how.jobs or os.cpu_count()) if computed else None,
        "engine": "+".join(sorted(engines)),
        "total_time_s": time.perf_counter() - started,
        "sweep_wall_time_s": result.wall_time_s,
        "fmus": {k: str(v) for k, v in fmus.items()},
        "fmu_versions": versions,
        "versions": provenance(),
    }
    if how.scheduler is not None:
        info["scheduler"] = how.scheduler
    data = {"study": plan.name, "info": info, "rows": rows, "failed": result.failed}
    write_json(data_path(out, plan.name), data)
    return data


def _cluster(how: Execution, plan: Plan):
    """The ``ClusterExecutor`` of ``how.scheduler`` (None without one), checked before any
    FMU is built; it starts or connects at the first run to compute, once per ``how``."""
    if how.scheduler is None:
        return None
    from cosim.experiments.cluster import ClusterExecutor, parse_scheduler

    if how.jobs is not None:
        raise ValueError("--jobs and --scheduler exclude each other (local:N: N workers)")
    if how.executor is not None:
        raise ValueError("an executor and a scheduler exclude each other")
    scheduler = parse_scheduler(how.scheduler)
    if plan.record and not scheduler.local:
        raise ValueError(
            f"{plan.name}: its runs record trajectories on this machine's disk: run it "
            "locally or on --scheduler local:N"
        )
    if how._cluster is None:
        how._cluster = ClusterExecutor(scheduler, how.tls)
    return how._cluster


def read_data(out_dir: str | os.PathLike, name: str) -> dict:
    """The data file a plan called ``name`` wrote into ``out_dir``."""
    return json.loads(data_path(out_dir, name).read_text(encoding="utf-8"))


def failure_lines(failed: Sequence[Row]) -> list[str]:
    """One line per failed run naming it and its reason (every command prints them)."""
    lines = []
    for r in failed:
        where = (
            f"{r.get('scenario')} {variant_of(r)} Ts = {r.get('Ts')} d = {r.get('delay_samples')}"
        )
        if r.get("ic_index") is not None:
            where += f" initial state {r['ic_index']}"
        lines.append(f"failed: {where}: {r.get('error')}")
    return lines
