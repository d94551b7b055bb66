"""The recorded trajectory of a run: written by the run itself, read back by the reports.

A study whose pages draw trajectories (the demo) records every run into
``<record dir>/<run_name(config)>/``: a co-simulation as ``result.csv`` (every recorded
variable, ``cosim.engine.results``) and ``summary.json`` (``cosim.experiments.run``), a
continuous-time reference as ``reference.npz`` (t, states, u, h and the diagnostics) and
``summary.json``. :func:`load_record` gives back an object with the ``t``, ``states``,
``u``, ``h`` of the ``cosim.reports.plots.Trace`` protocol, the ``summary``, the resolved
``scenario`` and, for a co-simulation, the ``cosim`` columns: the reports draw from these
files alone.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosim.engine.results import CosimResult, atomic_writer, read_csv, write_json
from cosim.experiments.scenarios import Scenario, scenario_from_dict
from fmu_controller.settings import variant_of
from fmu_controller.vocabulary import CONTROL_NAMES, STATE_NAMES

SUMMARY = "summary.json"
RESULT = "result.csv"
REFERENCE = "reference.npz"


def run_name(row: dict[str, Any]) -> str:
    """The record folder of a run, from its row's configuration columns:
    ``example1/qp/Ts_10ms`` or ``blocked/qp+detour/continuous`` (delay, latency and the
    random initial state appended where set)."""
    name = Path(str(row["scenario"])).stem
    timing = "continuous" if row["Ts"] == 0.0 else f"Ts_{row['Ts'] * 1e3:g}ms"
    for key, tag in (("delay_samples", "d"), ("latency_steps", "L"), ("ic_index", "ic")):
        if row.get(key):
            timing += f"_{tag}{row[key]}"
    return f"{name}/{variant_of(row)}/{timing}"


def record_cosim(folder: str | os.PathLike, run: Any) -> None:
    """Write a co-simulation (``cosim.experiments.run.RunResult``) into ``folder``."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    run.cosim.write_csv(out / RESULT)
    write_json(out / SUMMARY, run.summary)


def record_reference(folder: str | os.PathLike, result: Any, summary: dict[str, Any]) -> None:
    """Write a continuous-time reference (``ReferenceResult``) and its summary into
    ``folder`` (the summary with the resolved scenario, ``config.scenario_document``)."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_writer(out / REFERENCE, "wb") as f:
        np.savez_compressed(
            f, t=result.t, states=result.states, u=result.u, h=result.h, **result.diagnostics
        )
    write_json(out / SUMMARY, summary)


@dataclass
class Record:
    """A recorded run: the Trace protocol (t, states, u, h), its summary and scenario;
    ``cosim`` for a co-simulation, ``diagnostics`` for a reference."""

    summary: dict[str, Any]
    scenario: Scenario
    t: np.ndarray
    states: np.ndarray
    u: np.ndarray
    h: np.ndarray
    cosim: CosimResult | None = None
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """``qp, Ts = 10 ms`` of a co-simulation, ``continuous`` of a reference."""
        if self.cosim is None:
            return "continuous"
        return f"{self.scenario.controller}, Ts = {self.scenario.Ts * 1e3:g} ms"


def load_record(folder: str | os.PathLike) -> Record:
    """Read a recorded run back (FileNotFoundError if it was never recorded)."""
    folder = Path(folder)
    summary = json.loads((folder / SUMMARY).read_text(encoding="utf-8"))
    scenario = scenario_from_dict(summary["config"]["scenario_document"], str(folder / SUMMARY))
    if (folder / RESULT).is_file():
        data = read_csv(folder / RESULT)
        cosim = CosimResult(data, complete=summary["complete"], error=summary["error"])
        states = cosim.columns("plant", STATE_NAMES)
        h = np.asarray(scenario.params.h(states[:, 0], states[:, 1]), dtype=float)
        u = cosim.columns("plant", CONTROL_NAMES)
        return Record(summary, scenario, cosim.t, states, u, h, cosim=cosim)
    with np.load(folder / REFERENCE) as z:
        arrays = {k: z[k] for k in z.files}
    own = ("t", "states", "u", "h")
    diagnostics = {k: v for k, v in arrays.items() if k not in own}
    return Record(summary, scenario, *(arrays[k] for k in own), diagnostics=diagnostics)
