"""One co-simulation run of a scenario, its summary and files; the demo's runs.

``run_scenario`` maps a :class:`~cosim.experiments.scenarios.Scenario` onto the master: the
controller FMU's parameters (every controller setting, ``ControllerSettings.fmu_values``),
the plant's parameters (the initial state x0 .. omega0) and the timing
(h = Ts / plant_steps_per_sample, latency_steps). ``write_run`` writes
``result.csv``, ``summary.json`` and the figures of a run into a directory, each file
atomically.

``summary.json`` records what reruns the run (``run_config``): the scenario as resolved
(``Scenario.as_document``: every controller parameter by its public name, the sampling
keys, the obstacles, limits and region), the initial state the plant actually started
from (the scenario's, or a plant start value set with ``--plant-param x0=...``), the
other plant values set, the coupling and clock, and (``run_summary``) the SHA-256 of the
FMU files and the project version and git commit (``provenance``).

Stop rules: ``run_scenario(..., stop_on=("violation", "divergence"))`` ends the run as
soon as its answer is known (``cosim.experiments.stopping``); the summary then has
``stopped`` (``"violation"`` or ``"diverged"``), ``complete`` False, no ``error``, and the
metrics of the simulated part.

Streaming: ``run_scenario(..., out_dir=DIR)`` writes ``DIR/result.csv`` as the run goes
(``cosim.engine.results.CsvStream``) and, until the run ends, a ``DIR/summary.json`` that
says it has not (``complete`` False); the rows stay in memory only up to ``KEEP_ROWS``
(for the figures), and beyond that the metrics are computed as the rows come
(``metrics.SummaryStream``, equal to ``summarize`` on the whole run). So a run of any
length runs in bounded memory, and one that fails, is interrupted (Ctrl-C: the result
says ``"interrupted"``) or is killed late keeps on disk what it computed.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from cosim.engine.master import (
    CLOCKS,
    COUPLINGS,
    FMUCallError,
    FMULoadError,
    RunInterrupted,
    Slave,
    Timing,
    cosimulate,
)
from cosim.engine.results import CosimResult, CsvStream, concatenate, write_json
from cosim.experiments.metrics import SUMMARY_KEYS, SummaryStream, summarize
from cosim.experiments.scenarios import Scenario
from cosim.experiments.stopping import parse_stop_on, stop_rule
from cosim.fmus import default_fmus
from fmu_controller.vocabulary import CONTROL_NAMES, STATE_NAMES
from plants import start_parameter

#: Rows of a streamed run kept in memory (for its figures); a longer run keeps none and
#: its summary is computed as the rows come.
KEEP_ROWS = 200_000
#: The file names of a run's directory.
RESULT_CSV, SUMMARY_JSON = "result.csv", "summary.json"


def controller_values(scenario: Scenario) -> dict[str, float | int | bool]:
    """Parameters of ``SafetyController.fmu`` for a scenario: its controller settings
    (``ControllerSettings.fmu_values``, the sample period Ts among them)."""
    return scenario.settings.fmu_values()


def plant_values(scenario: Scenario) -> dict[str, float]:
    """Parameters of the plant: the initial state as x0, y0, theta0, v0, omega0
    (``plants.start_parameter``; the state outputs are calculated from them)."""
    return {start_parameter(s): v for s, v in zip(STATE_NAMES, scenario.initial_state, strict=True)}


def timing(
    scenario: Scenario,
    step_size: float | None = None,
    coupling: str = COUPLINGS[0],
    clock: str = CLOCKS[0],
) -> Timing:
    """The master's grid: h = Ts / plant_steps_per_sample unless ``step_size`` is given;
    ``coupling`` and ``clock`` as in :class:`~cosim.engine.master.Timing`."""
    order = {"coupling": coupling, "clock": clock}
    if step_size is not None:
        return Timing(scenario.stop_time, step_size, scenario.Ts, scenario.latency_steps, **order)
    return Timing.sampled(
        scenario.stop_time,
        scenario.Ts,
        scenario.plant_steps_per_sample,
        scenario.latency_steps,
        **order,
    )


@dataclass
class RunResult:
    """A co-simulation of a scenario with its summary.

    Attributes
    ----------
    scenario : Scenario
    cosim : CosimResult
        Every recorded variable (possibly incomplete, see ``cosim.complete``).
    summary : dict
        ``summary.json``: the metrics (``cosim.experiments.metrics.SUMMARY_KEYS``) of the plant
        trajectory on the communication grid, steps, wall_time_s, complete, error and
        the run configuration.
    label : str
        Legend label in figures.
    streamed : Path or None
        The ``result.csv`` written as the run went (``run_scenario(out_dir=...)``).
    interrupted : bool
        The run was interrupted (Ctrl-C) and this is what it had computed.
    """

    scenario: Scenario
    cosim: CosimResult
    summary: dict[str, Any]
    label: str
    streamed: Path | None = None
    interrupted: bool = False

    @property
    def complete(self) -> bool:
        return self.cosim.complete

    @property
    def rows(self) -> int:
        """Communication points the run recorded (all in ``cosim`` unless ``whole`` is
        False)."""
        return int(self.cosim.info.get("rows", len(self.cosim)))

    @property
    def whole(self) -> bool:
        """Every recorded row is in memory (``cosim.data``): a streamed run longer than
        ``KEEP_ROWS`` keeps none."""
        return len(self.cosim) == self.rows

    # the Trace protocol of cosim.reports.plots: t, states, u (applied to the plant), h (plant)
    @property
    def t(self) -> np.ndarray:
        return self.cosim.t

    @property
    def states(self) -> np.ndarray:
        return self.cosim.columns("plant", STATE_NAMES)

    @property
    def u(self) -> np.ndarray:
        return self.cosim.columns("plant", CONTROL_NAMES)

    @property
    def h(self) -> np.ndarray:
        s = self.states
        return np.asarray(self.scenario.params.h(s[:, 0], s[:, 1]), dtype=float)


def run_label(scenario: Scenario) -> str:
    """``qp, Ts = 10 ms`` (+ d, L when non-zero)."""
    label = f"{scenario.controller}, Ts = {scenario.Ts * 1e3:g} ms"
    if scenario.delay_samples:
        label += f", d = {scenario.delay_samples}"
    if scenario.latency_steps:
        label += f", L = {scenario.latency_steps}"
    return label


def run_scenario(
    scenario: Scenario,
    *,
    controller_fmu: str | os.PathLike | None = None,
    plant_fmu: str | os.PathLike | None = None,
    fmu_dir: str | os.PathLike | None = None,
    python_controller: bool = False,
    step_size: float | None = None,
    plant_overrides: Mapping[str, float] | None = None,
    coupling: str = COUPLINGS[0],
    clock: str = CLOCKS[0],
    stop_on: Sequence[str] | str = (),
    out_dir: str | os.PathLike | None = None,
) -> RunResult:
    """Co-simulate a scenario (controller FMU or its Python twin against the plant FMU).

    Parameters
    ----------
    scenario : Scenario
    controller_fmu, plant_fmu : path, optional
        FMU files; default: the project's FMUs in ``fmu_dir``, built if missing.
    fmu_dir : path, optional
        Where the project's FMUs are built (default ``build/fmus``).
    python_controller : bool
        Use the Python ``SampledController`` (:class:`~cosim.experiments.drop_in.ComponentSlave`)
        instead of the controller FMU.
    step_size : float, optional
        Communication step h; default Ts / plant_steps_per_sample.
    plant_overrides : mapping, optional
        Further plant values (e.g. ``integratorTolerance``).
    coupling, clock : str
        The master's coupling order and clock (:class:`~cosim.engine.master.Timing`).
    stop_on : sequence of str or str
        Stop rules (``"violation"``, ``"divergence"``; module docstring).
    out_dir : path, optional
        Stream ``result.csv`` into this directory as the run goes (module docstring);
        ``RunResult.streamed`` is the file. A Ctrl-C then returns what was computed
        (``RunResult.interrupted``) instead of raising.

    Returns
    -------
    RunResult
        Also when an FMU fails mid-run: then ``complete`` is False and the summary
        holds the error and the metrics of what was simulated; when a stop rule ends the
        run, ``complete`` is False and ``stopped`` names it.

    Raises
    ------
    FMULoadError, TimingError, ValueError, CosimError
        Before the run (missing or broken FMU, bad timing or values, unknown stop rule).
    KeyboardInterrupt
        Ctrl-C during a run that is not streamed.
    """
    grid = timing(scenario, step_size, coupling, clock)
    stop_on = parse_stop_on(stop_on)
    rule = stop_rule(
        scenario, stop_on, list(effective_initial_state(scenario, plant_overrides).values())
    )
    for given, name in ((controller_fmu, "controller"), (plant_fmu, "plant")):
        if given is not None and not Path(given).is_file():
            raise FMULoadError(f"{name} FMU not found: {given}")
    fmus: dict[str, Path] = {}
    if plant_fmu is None or (controller_fmu is None and not python_controller):
        fmus = default_fmus(fmu_dir)
    if controller_fmu is not None:
        fmus["controller"] = Path(controller_fmu)
    if plant_fmu is not None:
        fmus["plant"] = Path(plant_fmu)
    if python_controller:  # the Python controller (fmu_controller.component) only when asked
        from cosim.experiments.drop_in import ComponentSlave
    controller: Slave | Path = ComponentSlave() if python_controller else fmus["controller"]
    files = {
        "controller": "python" if python_controller else str(fmus["controller"]),
        "plant": str(fmus["plant"]),
    }
    stream = None
    if out_dir is not None:
        placeholder = {
            "scenario": scenario.name,
            "controller": scenario.controller,
            "complete": False,
            "error": "the run has not finished: result.csv holds the rows computed so far",
            "stopped": None,
            "stop_on": list(stop_on),
            "fmus": files,
        }
        stream = RunStream(Path(out_dir), scenario, placeholder)
    interrupted = False
    try:
        cosim = cosimulate(
            controller,
            fmus["plant"],
            grid,
            controller_values=controller_values(scenario),
            plant_values=plant_values(scenario) | dict(plant_overrides or {}),
            stop=rule,
            sink=stream,
        )
    except FMUCallError as exc:
        if exc.result is None:  # refused before the run started: nothing to write
            raise
        cosim = exc.result
    except RunInterrupted as exc:
        if stream is None:
            raise
        cosim, interrupted = exc.result, True
    metrics = None
    if stream is not None:
        cosim.data = stream.close(cosim.data.dtype)
        metrics = None if len(cosim.data) == cosim.info["rows"] else stream.metrics()
    summary = run_summary(
        scenario,
        cosim,
        fmus=files,
        plant_overrides=plant_overrides,
        stop_on=stop_on,
        metrics=metrics,
    )
    return RunResult(
        scenario,
        cosim,
        summary,
        run_label(scenario),
        streamed=None if stream is None else stream.csv.path,
        interrupted=interrupted,
    )


class RunStream:
    """The sink of a streamed run: ``result.csv`` as the rows come (and, with the first
    rows, ``summary.json`` saying the run has not finished: ``placeholder``), the first
    ``keep_rows`` rows in memory (default ``KEEP_ROWS``), the metrics in a
    :class:`SummaryStream`. Nothing is written before the first rows arrive, so a run
    refused at its start leaves the directory as it was."""

    def __init__(
        self,
        out: Path,
        scenario: Scenario,
        placeholder: Mapping[str, Any] | None = None,
        keep_rows: int | None = None,
    ) -> None:
        self.out = out
        self.params = scenario.params
        self.placeholder = placeholder
        self.csv = CsvStream(out / RESULT_CSV)
        self.keep_rows = KEEP_ROWS if keep_rows is None else keep_rows
        self.kept: list[np.ndarray] = []
        self.rows = 0
        self.summary = SummaryStream()

    def __call__(self, block: np.ndarray) -> None:
        if self.placeholder is not None:
            write_json(self.out / SUMMARY_JSON, self.placeholder)
            self.placeholder = None
        self.csv(block)
        self.rows += len(block)
        if self.rows <= self.keep_rows:
            self.kept.append(block)
        else:
            self.kept.clear()
        if len(block):
            s = np.column_stack([block[f"plant.{n}"].astype(float) for n in STATE_NAMES])
            u = np.column_stack([block[f"plant.{n}"].astype(float) for n in CONTROL_NAMES])
            self.summary.update(block["time"], s, u, self.params.h(s[:, 0], s[:, 1]))

    def close(self, dtype: np.dtype) -> np.ndarray:
        """Close result.csv; the rows kept (all of them, or none past ``keep_rows``)."""
        self.csv.close(dtype)
        return concatenate(self.kept) if self.kept else np.empty(0, dtype=dtype)

    def metrics(self) -> dict[str, Any]:
        """The metrics of every row streamed (``SUMMARY_KEYS``)."""
        return self.summary.summary() if self.rows else dict.fromkeys(SUMMARY_KEYS)


def effective_initial_state(
    scenario: Scenario, plant_overrides: Mapping[str, float] | None = None
) -> dict[str, float]:
    """The state the plant starts from: the scenario's, except where a plant start value
    (x0 .. omega0, ``plants.start_parameter``) is overridden."""
    given = dict(plant_overrides or {})
    return {
        s: float(given.get(start_parameter(s), v))
        for s, v in zip(STATE_NAMES, scenario.initial_state, strict=True)
    }


def run_config(
    scenario: Scenario,
    cosim: CosimResult,
    plant_overrides: Mapping[str, float] | None = None,
    stop_on: Sequence[str] = (),
) -> dict[str, Any]:
    """The configuration block of summary.json: everything that reruns the run.

    ``initial_state`` is the effective start (``effective_initial_state``), ``plant_values``
    every value set on the plant (start values included), ``scenario_document`` the
    resolved scenario in the file format (``Scenario.as_document``; its initial state is
    the scenario's, before plant overrides).
    """
    info = cosim.info
    return {
        "scenario": scenario.name,
        "source": scenario.source,
        **scenario.settings.values(),
        "latency_steps": info.get("latency_steps", scenario.latency_steps),
        "plant_steps_per_sample": scenario.plant_steps_per_sample,
        "coupling": info.get("coupling", COUPLINGS[0]),
        "clock": info.get("clock", CLOCKS[0]),
        "step_size": info.get("step_size"),
        "steps_per_sample": info.get("steps_per_sample"),
        "loop_delay_s": scenario.delay_samples * scenario.Ts
        + info.get("latency_steps", 0) * info.get("step_size", 0.0),
        "stop_time": scenario.stop_time,
        "stop_on": list(stop_on),
        "initial_state": effective_initial_state(scenario, plant_overrides),
        "params": scenario.params.as_public_dict(),
        "plant_values": plant_values(scenario) | dict(plant_overrides or {}),
        "scenario_document": scenario.as_document(),
    }


def file_sha256(path: str | os.PathLike) -> str | None:
    """SHA-256 of a file's bytes (None if it cannot be read); cached per path, size, mtime."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return _file_sha256(os.fspath(path), st.st_size, st.st_mtime_ns)


@lru_cache(maxsize=64)
def _file_sha256(path: str, size: int, mtime_ns: int) -> str | None:
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return None
    return h.hexdigest()


@lru_cache(maxsize=1)
def provenance() -> dict[str, str | None]:
    """The project version (``importlib.metadata``) and the git commit of the source tree
    (None outside a git checkout or without git)."""
    try:
        version: str | None = metadata.version("safecosim")
    except metadata.PackageNotFoundError:
        version = None
    try:
        done = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
        commit = done.stdout.strip() if done.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        commit = None
    return {"safecosim": version, "git_commit": commit or None}


def run_summary(
    scenario: Scenario,
    cosim: CosimResult,
    fmus: Mapping[str, str] | None = None,
    plant_overrides: Mapping[str, float] | None = None,
    stop_on: Sequence[str] = (),
    metrics: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """summary.json of a run: metrics of the plant trajectory (``metrics`` if given, e.g.
    streamed, else ``summarize`` on ``cosim``), timing, ``complete``, ``error`` and
    ``stopped`` (the stop rule that ended the run, or None), configuration (``stop_on``
    among it), the FMU files and their SHA-256 (``fmu_sha256``; None for the Python
    controller) and the versions (``provenance``)."""
    if metrics is not None:
        metrics = dict(metrics)
    elif len(cosim) > 0:
        s, u = cosim.columns("plant", STATE_NAMES), cosim.columns("plant", CONTROL_NAMES)
        metrics = summarize(cosim.t, s, u, h=scenario.params.h(s[:, 0], s[:, 1]))
    else:
        metrics = dict.fromkeys(SUMMARY_KEYS)
    fmus = dict(fmus or {})
    return {
        "scenario": scenario.name,
        "controller": scenario.controller,
        **metrics,
        "steps": cosim.info.get("steps", 0),
        "wall_time_s": cosim.info.get("wall_time_s"),
        "loop_time_s": cosim.info.get("loop_time_s"),
        "complete": cosim.complete,
        "error": cosim.error,
        "stopped": cosim.stopped,
        "config": run_config(scenario, cosim, plant_overrides, stop_on),
        "fmus": fmus,
        "fmu_sha256": {k: file_sha256(v) if v != "python" else None for k, v in fmus.items()},
        "versions": provenance(),
        "grid": "metrics over the communication points t_n = n h of the plant trajectory",
    }
