"""Sweeps: grids of co-simulations over scenario, controller, Ts, delay, latency, eps and
random initial conditions, run in parallel, cached per run, resumable.

Every run is described by a :class:`RunConfig` (plain, hashable, JSON-able). Its
result is a flat dict of the configuration and the metrics (``cosim.experiments.metrics.summarize``
on the fine plant grid, plus ``min_h_samples``, h at the sample instants only). The
plant is observed on a grid finer than Ts (h = Ts / N with N >= 4 and h <= 1 ms), so a
crossing of h = 0 between two samples is not missed.

Caching and resuming: each finished run is written atomically to
``<cache>/<hash>.json``, the hash being SHA-256 of the full configuration, of the
versions of the FMUs (their build digests) and of the metrics code version
``CACHE_VERSION``. A sweep started again skips every run whose file exists; failed runs
are not cached and are tried again.

Parallelism: ``run_sweep(configs, executor=...)`` takes any
``concurrent.futures.Executor`` (default: a process pool over the machine's cores), so
the same sweep runs on a cluster through e.g. ``dask.distributed.Client().get_executor()``.

Bounds and interruption: ``run_timeout`` bounds each run's wall-clock time with SIGALRM in
a worker whose main thread runs the batch (the default process pool's), with a timer raising
in the worker's thread otherwise (a dask worker's; the native engine's C loop is checked
when it returns either way); a run over it is a failed
row, not cached, and is tried again by the next sweep. The continuous-time reference also
stops at its own budgets (``cosim.experiments.reference``), which fails its row as well.
On an interruption (Ctrl-C) the workers of the default pool are terminated at once; the
runs finished so far are cached. Progress: a tqdm bar on a terminal, else a log line on
stderr every ``LOG_INTERVAL`` seconds (runs done of total, failed, elapsed, ETA).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from itertools import product
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.engine import ENGINES
from cosim.engine.results import write_json
from cosim.engine.timing import COUPLINGS  # not from .master: that imports fmpy
from cosim.experiments.metrics import SUMMARY_KEYS
from cosim.experiments.scenarios import Scenario, load_scenario
from cosim.experiments.stopping import parse_stop_on
from fmu_controller.settings import DEFAULT_SETTINGS, OPTIONS, SETTING, SETTINGS
from fmu_controller.vocabulary import EXAMPLES, MODES

if TYPE_CHECKING:
    from concurrent.futures import ProcessPoolExecutor

#: Bump when the metrics of a run change meaning (invalidates cached runs).
CACHE_VERSION = 5
#: Default runs per worker task: the native engine loads the FMUs once per task's process.
BATCH_SIZE = {"fmpy": 1, "native": 8}
#: Largest plant communication step (s), and the fewest plant steps per sample.
MAX_PLANT_STEP = 1e-3
MIN_PLANT_STEPS = 4
#: Seconds between the progress log lines of a sweep whose stderr is not a terminal.
LOG_INTERVAL = 10.0


class RunTimeout(Exception):
    """A run of a sweep exceeded its wall-clock budget."""


#: A run's controller settings over its scenario's: (name, value) pairs, in SETTINGS order.
SettingChanges = tuple[tuple[str, Any], ...]


def setting_changes(values: Mapping[str, Any]) -> SettingChanges:
    """``values`` as a run's setting changes; ValueError for a name that is no setting."""
    unknown = [k for k in values if k not in SETTING]
    if unknown:
        raise ValueError(
            f"unknown controller setting(s) {', '.join(unknown)}; settings are {', '.join(SETTING)}"
        )
    return tuple((s.name, values[s.name]) for s in SETTINGS if s.name in values)


@dataclass(frozen=True)
class RunConfig:
    """One co-simulation of a sweep: a scenario, the controller settings it changes
    (``settings``, by name, ``fmu_controller.settings``) and the run's own options; None
    means "as in the scenario". ``RunConfig.of`` builds one from keywords."""

    scenario: str
    settings: SettingChanges = ()
    continuous: bool = False  # the continuous-time reference (cosim.experiments.reference)
    latency_steps: int = 0
    eps: float | None = None
    initial_state: tuple[float, ...] | None = None
    ic_index: int | None = None  # which random initial condition (None: the scenario's)
    stop_time: float | None = None
    engine: str = ENGINES[0]
    coupling: str = COUPLINGS[0]  # the master's coupling order (cosim.engine.master)
    rest: bool = False  # continuous: the closed-form braking tail at rest (reference)
    plant_steps: int | None = None  # plant steps per sample (None: plant_steps_per_sample)
    # stop rules (cosim.experiments.stopping: "violation", "divergence"); sampled runs only
    stop_on: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {self.engine!r}")
        if self.coupling not in COUPLINGS:
            raise ValueError(
                f"coupling must be one of {', '.join(COUPLINGS)}, got {self.coupling!r}"
            )
        object.__setattr__(self, "settings", setting_changes(dict(self.settings)))
        object.__setattr__(self, "stop_on", parse_stop_on(self.stop_on))

    @classmethod
    def of(cls, scenario: str, **values: Any) -> RunConfig:
        """A run from keywords: controller settings by name (``controller``, ``Ts`` ...;
        ``Ts = 0`` is the continuous-time reference) and the fields of RunConfig."""
        changes = {k: values.pop(k) for k in list(values) if k in SETTING}
        if changes.get("Ts") == 0:
            del changes["Ts"]
            values["continuous"] = True
        return cls(scenario, setting_changes(changes), **values)

    @property
    def setting_values(self) -> dict[str, Any]:
        """The settings this run changes, by name; ``Ts`` 0 for the continuous reference."""
        return dict(self.settings) | ({"Ts": 0.0} if self.continuous else {})

    def key(self, versions: str = "") -> str:
        """SHA-256 of the configuration, the scenario it resolves to (so an edited
        scenario file is a new run), the FMU versions and CACHE_VERSION. ``stop_on``
        counts when set (a run without stop rules keeps the key it always had).

        A continuous-time reference is cached by content: the resolved scenario, its
        rest option and the version of the Python code it runs (``reference_version``),
        whatever study, engine or coupling asked for it."""
        sc = asdict(self.scenario_object())
        sc.pop("source", None)
        if self.continuous:
            text = json.dumps(["reference", sc, self.rest, reference_version()], sort_keys=True)
        else:
            fields = asdict(self)
            if not fields["stop_on"]:
                del fields["stop_on"]
            text = json.dumps([fields, sc, versions, CACHE_VERSION], sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()

    def plant_steps_per_sample(self, Ts: float) -> int:
        """N with h = Ts / N <= MAX_PLANT_STEP and N >= MIN_PLANT_STEPS (Ts > 0)."""
        return max(MIN_PLANT_STEPS, math.ceil(Ts / MAX_PLANT_STEP - 1e-9))

    def scenario_object(self) -> Scenario:
        """The scenario with the run's changes; a continuous run takes the sampled
        settings' defaults (``ControllerSettings.continuous``)."""
        sc = load_scenario(self.scenario)
        changes: dict[str, Any] = {}
        if self.eps is not None:
            changes["params"] = {"eps": self.eps}
        settings = sc.settings.replace(**dict(self.settings), **changes)
        if self.continuous:
            out: dict[str, Any] = {"settings": settings.continuous()}
        else:
            out = {
                "settings": settings,
                "latency_steps": self.latency_steps,
                "plant_steps_per_sample": self.plant_steps
                or self.plant_steps_per_sample(settings.Ts),
            }
        if self.initial_state is not None:
            out["initial_state"] = self.initial_state
        if self.stop_time is not None:
            out["stop_time"] = self.stop_time
        return sc.replace(**out)


def _grid_axes(given: Mapping[str, Sequence[Any]]) -> dict[str, Sequence[Any]]:
    """Every setting's axis: the given ones, else the default (all modes for the
    controller, DEFAULT_TS)."""
    axes = {s.name: (s.default,) for s in SETTINGS} | {"controller": MODES}
    return axes | dict(given)


@lru_cache(maxsize=1)
def reference_version() -> str:
    """SHA-256 of the Python sources a continuous-time reference runs (the controller's
    math, the reference, the metrics) and CACHE_VERSION: part of its cache key."""
    root = Path(__file__).resolve().parents[2]
    files = sorted((root / "fmu_controller").glob("*.py"))
    files += sorted((root / "fmu_controller" / "generated").glob("*.py"))
    files += [
        root / "cosim" / "experiments" / n for n in ("reference.py", "metrics.py", "sweep.py")
    ]
    h = hashlib.sha256(str(CACHE_VERSION).encode())
    for f in files:
        h.update(f.read_bytes())
    return h.hexdigest()


@dataclass
class SweepGrid:
    """The axes of a sweep; ``configs()`` is their Cartesian product.

    ``settings`` maps a controller setting (``fmu_controller.settings``: ``controller``,
    ``Ts``, ``delay_samples`` ...) to its values; a setting not given
    takes its default (the controller: all three modes), ``Ts = 0`` the continuous-time
    reference.
    """

    scenarios: Sequence[str] = EXAMPLES
    settings: Mapping[str, Sequence[Any]] = field(default_factory=dict)
    latency_steps: Sequence[int] = (0,)
    eps: Sequence[float | None] = (None,)
    random_ics: int = 0
    seed: int = 0
    stop_time: float | None = None
    engine: str = ENGINES[0]
    coupling: str = COUPLINGS[0]
    extra: list[RunConfig] = field(default_factory=list)
    stop_on: tuple[str, ...] = ()

    def configs(self) -> list[RunConfig]:
        """The Cartesian product of the axes (the mode and timing, the latency and eps,
        then the variant options), without the meaningless points: Ts = 0 once per
        scenario, mode, eps, deadlock remedy and initial state, not once per sampled
        setting or latency; no setting that cannot act (the predictor at d = 0). Then
        ``extra``."""
        setting_changes(dict.fromkeys(self.settings))  # every axis names a setting
        axes = _grid_axes(self.settings)
        first = [s.name for s in SETTINGS if not s.variant]
        options = [s.name for s in OPTIONS]
        out = []
        for sc in self.scenarios:
            ics: list[tuple[int | None, tuple[float, ...] | None]] = [(None, None)]
            ics += list(enumerate(random_initial_states(sc, self.random_ics, self.seed)))
            for *lead, lat, eps, values, (i, ic) in product(
                *(axes[n] for n in first),
                self.latency_steps,
                self.eps,
                product(*(axes[n] for n in options)),
                ics,
            ):
                combo = dict(zip(first, lead, strict=True)) | dict(
                    zip(options, values, strict=True)
                )
                combo = {k: SETTING[k].kind(v) for k, v in combo.items()}
                continuous = combo["Ts"] == 0
                if continuous:  # the continuous reference has no sampled settings
                    combo = {k: v for k, v in combo.items() if not SETTING[k].sampled}
                    lat = 0
                elif DEFAULT_SETTINGS.replace(**combo).redundant:
                    continue
                out.append(
                    RunConfig(
                        sc,
                        setting_changes(combo),
                        continuous,
                        int(lat),
                        eps,
                        ic,
                        i,
                        self.stop_time,
                        self.engine,
                        self.coupling,
                        stop_on=() if continuous else tuple(self.stop_on),
                    )
                )
        return list(dict.fromkeys(out)) + list(self.extra)


def random_initial_states(scenario: str, n: int, seed: int) -> list[tuple[float, ...]]:
    """n safe initial states (x, y, theta, v, omega) from the scenario's ``[region]``
    (``cosim.experiments.ic_region.sample_initial_states``: seeded by the scenario's
    content and ``seed``, bounded tries, RegionError if the region holds too few)."""
    from cosim.experiments.ic_region import sample_initial_states

    return sample_initial_states(load_scenario(scenario), n, seed)


# -- one run ------------------------------------------------------------------------------
def run_one(
    config: RunConfig, fmus: dict[str, str] | None = None, record_dir: str | None = None
) -> dict[str, Any]:
    """Co-simulate one configuration with the FMUs; its row (configuration + metrics).

    ``fmus``: ``{"controller": path, "plant": path}`` (default: the project's, built
    if needed). ``record_dir``: also write the run's trajectory into
    ``record_dir/<records.run_name(row)>`` (``cosim.experiments.records``). Raises on a
    run that could not start; an FMU error mid-run gives a row with ``complete`` False
    and the error.
    """
    from cosim.experiments.native_run import run_scenario_native
    from cosim.experiments.run import run_scenario

    sc = config.scenario_object()
    row = flat_config(config)
    if config.continuous:
        from cosim.experiments.reference import simulate_reference

        ref = simulate_reference(sc, rest=config.rest)
        if not ref.complete:
            raise RunTimeout(ref.stopped)
        summary = ref.summary()
        row.update({k: summary[k] for k in SUMMARY_KEYS})
        row.update(
            min_h_samples=summary["min_h"],
            plant_step=None,
            stop_time=sc.stop_time,
            steps=summary["nfev"],
            wall_time_s=ref.solver["wall_time"],
            complete=True,
            error=None,
        )
        if config.stop_on:  # a continuous-time reference runs to its end
            row["stopped"] = None
        if record_dir is not None:
            from cosim.experiments.records import record_reference, run_name

            config_doc = {"config": {"scenario_document": sc.as_document()}}
            summary |= {"complete": True, "wall_time_s": ref.solver.get("wall_time")}
            record_reference(Path(record_dir) / run_name(row), ref, summary | config_doc)
        return row
    fmus = fmus or {}
    simulate = run_scenario_native if config.engine == "native" else run_scenario
    run = simulate(
        sc,
        controller_fmu=fmus.get("controller"),
        plant_fmu=fmus.get("plant"),
        coupling=config.coupling,
        stop_on=config.stop_on,
    )
    s = run.summary
    row.update({k: s[k] for k in SUMMARY_KEYS})
    per = sc.plant_steps_per_sample
    h = run.h
    row["min_h_samples"] = float(np.min(h[::per])) if len(h) else None
    row["plant_step"] = sc.Ts / per
    row["stop_time"] = sc.stop_time
    row.update(
        steps=s["steps"], wall_time_s=s["wall_time_s"], complete=s["complete"], error=s["error"]
    )
    if config.stop_on:
        row["stopped"] = s["stopped"]
    if record_dir is not None:
        from cosim.experiments.records import record_cosim, run_name

        record_cosim(Path(record_dir) / run_name(row), run)
    return row


def flat_config(config: RunConfig) -> dict[str, Any]:
    """The configuration columns of a run's row: the scenario, every controller setting
    as resolved (Ts = 0 for the continuous-time reference), then the run's own fields."""
    values = config.scenario_object().settings.values()
    if config.continuous:
        values["Ts"] = 0.0
    row = {"scenario": config.scenario, **values} | asdict(config)
    del row["settings"], row["continuous"]
    if config.stop_on:  # a column only when set: rows without stop rules are as they were
        row["stop_on"] = ",".join(config.stop_on)
    else:
        del row["stop_on"]
    ic = row.pop("initial_state")
    for name, value in zip(("x0", "y0", "theta0", "v0", "omega0"), ic or (None,) * 5, strict=True):
        row[name] = value
    return row


# -- many runs ----------------------------------------------------------------------------
@dataclass
class SweepResult:
    rows: list[dict[str, Any]]
    failed: list[dict[str, Any]]
    cached: int
    wall_time_s: float


#: Called with (index of the configuration, its row) when rows are streamed.
RowSink = Callable[[int, dict[str, Any]], None]


def run_batch(
    run: Callable[[RunConfig], dict[str, Any]],
    configs: Sequence[RunConfig],
    timeout: float | None = None,
) -> list[tuple[dict[str, Any] | None, str | None]]:
    """Run configurations one after the other in this process: (row, None) or (None,
    the error). One task of a sweep: the native engine loads the FMUs once per process.

    ``timeout``: seconds per run (:class:`_Alarm`: SIGALRM in a process's main thread, as
    in the default pool; in another thread, as in a dask worker, ``RunTimeout`` raised in
    that thread by a timer); a run over it gives ``RunTimeout``.
    """
    out: list[tuple[dict[str, Any] | None, str | None]] = []
    alarm = _Alarm(timeout) if timeout is not None else None
    for cfg in configs:
        try:
            if alarm is not None:
                alarm.arm()
            out.append((run(cfg), None))
        except RunTimeout as exc:
            out.append((None, f"RunTimeout: {str(exc) or f'run exceeded {timeout:g} s'}"))
        except Exception as exc:  # noqa: BLE001 - a failed run is reported, not fatal
            out.append((None, f"{type(exc).__name__}: {exc}"))
        finally:
            if alarm is not None:
                alarm.disarm()
    return out


def _alarm(signum: int, frame: Any) -> None:
    raise RunTimeout


class _Alarm:
    """``RunTimeout`` in the calling thread ``seconds`` after ``arm`` unless ``disarm``ed
    first. Python code is interrupted between two of its bytecodes either way (a call into
    C, like one FMU step, finishes first)."""

    def __init__(self, seconds: float):
        import threading

        self.seconds = seconds
        self.main = threading.current_thread() is threading.main_thread()
        self.thread = threading.get_ident()
        self.lock = threading.Lock()
        self.timer: Any = None
        if self.main:
            signal.signal(signal.SIGALRM, _alarm)

    def arm(self) -> None:
        if self.main:
            signal.setitimer(signal.ITIMER_REAL, self.seconds)
            return
        import threading

        self.timer = threading.Timer(self.seconds, self._fire)
        self.timer.daemon = True
        self.timer.start()

    def _fire(self) -> None:
        import ctypes

        with self.lock:
            if self.timer is not None:
                ctypes.pythonapi.PyThreadState_SetAsyncExc(
                    ctypes.c_ulong(self.thread), ctypes.py_object(RunTimeout)
                )

    def disarm(self) -> None:
        if self.main:
            signal.setitimer(signal.ITIMER_REAL, 0)
            return
        import ctypes

        with self.lock:
            if self.timer is not None:
                self.timer.cancel()
                self.timer = None
                # a RunTimeout set but not yet raised is dropped
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(self.thread), None)


def ignore_interrupt() -> None:
    """Worker initializer: Ctrl-C is the main process's to handle (it ends the workers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def close_pool(pool: ProcessPoolExecutor, interrupted: bool) -> None:
    """Shut a process pool down; after an interruption terminate its workers at once."""
    if interrupted:
        for process in list(pool._processes.values()):  # no public API before 3.14
            process.terminate()
    pool.shutdown(wait=not interrupted, cancel_futures=True)


def run_sweep(
    configs: Iterable[RunConfig],
    cache_dir: str | os.PathLike,
    *,
    executor: Executor | None = None,
    jobs: int | None = None,
    progress: bool = True,
    versions: str = "",
    run: Callable[[RunConfig], dict[str, Any]] = run_one,
    batch_size: int = 1,
    sink: RowSink | None = None,
    run_timeout: float | None = None,
) -> SweepResult:
    """Run every configuration not already in the cache; return all rows.

    Parameters
    ----------
    configs : iterable of RunConfig
    cache_dir : path
        With ``batch_size`` 1 one ``<hash>.json`` per finished run, else one
        ``batch-<hash>.json`` per finished batch (a list of ``{"key", "row"}``);
        written atomically. Both are read back, whatever the batch size.
    executor : concurrent.futures.Executor, optional
        Where the batches execute; default a ``ProcessPoolExecutor(jobs)``.
    jobs : int, optional
        Workers of the default pool (default: the machine's cores).
    progress : bool
        Show runs done, failed and the estimated time left: a tqdm bar on a terminal,
        else a line on stderr every LOG_INTERVAL seconds.
    versions : str
        Versions of the FMUs (part of the cache key).
    run : callable
        The function executing one configuration (default ``run_one``).
    batch_size : int
        Configurations per task (:func:`run_batch`); at most a few tasks per worker
        are pending at a time, so the configurations of a large sweep are not all
        shipped at once.
    sink : callable, optional
        Receives ``(index, row)`` for every row, cached or computed, as it comes; the
        rows are then not kept (``SweepResult.rows`` is empty), so a sweep of any size
        runs in bounded memory when the sink writes them to disk.
    run_timeout : float, optional
        Wall-clock seconds per run (:func:`run_batch`); a run over it fails (not cached).
    """
    cache = Path(cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    configs = list(dict.fromkeys(configs))  # drop duplicates, keep order
    started = time.perf_counter()
    rows: dict[int, dict[str, Any]] = {}
    done = 0

    def deliver(i: int, row: dict[str, Any]) -> None:
        nonlocal done
        done += 1
        if sink is None:
            rows[i] = row
        else:
            sink(i, row)

    # configurations with one key (references asked for by several studies or engines)
    # run once; each gets the row with its own configuration columns
    same: dict[str, list[int]] = {}
    for i, cfg in enumerate(configs):
        same.setdefault(cfg.key(versions), []).append(i)
    wanted = {key: indices[0] for key, indices in same.items()}

    def deliver_all(key: str, row: dict[str, Any]) -> None:
        for i in same[key]:
            deliver(i, _with_config(row, configs[i]))

    for key, row in _cached_rows(cache, wanted):
        wanted.pop(key)
        deliver_all(key, row)
    n_cached = done
    todo = sorted(wanted.items(), key=lambda item: item[1])
    batches = [todo[k : k + batch_size] for k in range(0, len(todo), max(1, batch_size))]
    failed: list[dict[str, Any]] = []
    bar = _Progress(len(configs), n_cached, progress)
    workers = jobs or (_capacity(executor) if batches else None) or os.cpu_count() or 1
    own = executor is None and batches
    if own:  # multiprocessing (~20 ms to import) only when there are runs to compute
        from concurrent.futures import ProcessPoolExecutor
    pool = ProcessPoolExecutor(workers, initializer=ignore_interrupt) if own else executor

    def submit(batch: list[tuple[str, int]]) -> Future:
        return pool.submit(run_batch, run, [configs[i] for _, i in batch], run_timeout)

    interrupted = False
    try:
        pending: dict[Future, list[tuple[str, int]]] = {}
        queue = iter(batches)
        for batch in queue:
            pending[submit(batch)] = batch
            if len(pending) >= 4 * workers:
                break
        while pending:
            finished, _ = wait(pending, timeout=bar.interval, return_when=FIRST_COMPLETED)
            if not finished:
                bar.update(0, len(failed))
                continue
            fut = finished.pop()
            batch = pending.pop(fut)
            try:
                outcomes = fut.result()
            except Exception as exc:  # noqa: BLE001 - a lost task fails its runs
                outcomes = [(None, f"{type(exc).__name__}: {exc}")] * len(batch)
            good = []
            for (key, _), (row, error) in zip(batch, outcomes, strict=True):
                if row is None:
                    failed += [flat_config(configs[j]) | {"error": error} for j in same[key]]
                else:
                    good.append((key, row))
                    deliver_all(key, row)
            _write_cached(cache, good, batch_size)
            bar.update(len(batch), len(failed))
            nxt = next(queue, None)
            if nxt is not None:
                pending[submit(nxt)] = nxt
    except BaseException:  # Ctrl-C above all: do not wait for the running batches
        interrupted = True
        raise
    finally:
        if own:
            close_pool(pool, interrupted)
        bar.close()
    ordered = [rows[i] for i in sorted(rows)]
    return SweepResult(ordered, failed, n_cached, time.perf_counter() - started)


def _with_config(row: dict[str, Any], config: RunConfig) -> dict[str, Any]:
    """A reference's row with the configuration columns of ``config`` (a row cached by
    content may come from a run another configuration asked for)."""
    if not config.continuous:
        return row
    return row | {k: v for k, v in flat_config(config).items() if k != "stop_time"}


def _capacity(executor: Executor | None) -> int | None:
    """The workers of a given executor, if it tells (``max_workers``, e.g. a
    ``cosim.experiments.cluster.ClusterExecutor``'s threads; a process pool's)."""
    if executor is None:
        return None
    return getattr(executor, "max_workers", None) or getattr(executor, "_max_workers", None)


def _cached_rows(cache: Path, wanted: dict[str, int]) -> Iterator[tuple[str, dict[str, Any]]]:
    """(key, row) of every wanted run in the cache: per-run files, then batch files
    (one at a time). Files are written atomically, never partial."""
    for key in list(wanted):
        path = cache / f"{key}.json"
        if path.is_file():
            yield key, json.loads(path.read_text())
    seen: set[str] = set()
    for path in sorted(cache.glob("batch-*.json")):
        for entry in json.loads(path.read_text()):
            key = entry["key"]
            if key in wanted and key not in seen:
                seen.add(key)
                yield key, entry["row"]


def _write_cached(cache: Path, rows: Sequence[tuple[str, dict[str, Any]]], batch_size: int) -> None:
    """Cache finished runs: one file per run (batch size 1) or one per batch."""
    if batch_size <= 1:
        for key, row in rows:
            write_json(cache / f"{key}.json", row)
        return
    if not rows:
        return
    name = hashlib.sha256("".join(k for k, _ in rows).encode()).hexdigest()
    write_json(cache / f"batch-{name}.json", [{"key": k, "row": row} for k, row in rows])


class _Progress:
    """A tqdm bar on a terminal; else a line on stderr every ``interval`` seconds."""

    def __init__(self, total: int, initial: int, enabled: bool, interval: float = LOG_INTERVAL):
        self.total, self.initial, self.done = total, initial, initial
        self.start = self.last = time.perf_counter()
        self.bar = None
        self.log = enabled and not sys.stderr.isatty()
        self.interval = interval if self.log else None
        if enabled and not self.log:
            from tqdm import tqdm

            self.bar = tqdm(
                total=total, initial=initial, unit="run", desc="sweep", dynamic_ncols=True
            )

    def update(self, n: int, failed: int) -> None:
        """``n`` more runs done (0: only time passed), ``failed`` of them all so far."""
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
            self.bar.set_postfix(failed=failed)
            return
        now = time.perf_counter()
        if not self.log or now - self.last < self.interval:
            return
        self.last, elapsed = now, now - self.start
        rate = (self.done - self.initial) / elapsed
        eta = f"{(self.total - self.done) / rate:.0f} s" if rate > 0 else "unknown"
        print(
            f"sweep: {self.done}/{self.total} runs, {failed} failed, {elapsed:.0f} s "
            f"elapsed, ETA {eta}",
            file=sys.stderr,
            flush=True,
        )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
