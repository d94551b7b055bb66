"""The files of one run: ``result.csv``, ``summary.json`` and its figures, each atomic."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from cosim.engine.results import write_json
from cosim.experiments.run import RunResult
from cosim.experiments.scenarios import Scenario
from cosim.reports.plots import Trace, save_figures


def write_run(out_dir: str | os.PathLike, run: RunResult, figures: bool = True) -> dict[str, Path]:
    """Write ``result.csv``, ``summary.json`` and (optionally) the figures, atomically.

    A run streamed into ``out_dir`` (``run_scenario(out_dir=...)``) already wrote its
    ``result.csv``; a streamed run too long to keep in memory (``RunResult.whole``) gets
    no figures.

    Returns
    -------
    dict
        ``{"csv": ..., "summary": ..., <figure name>: ...}``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv = out / "result.csv"
    streamed = run.streamed is not None and run.streamed.resolve() == csv.resolve()
    paths: dict[str, Path] = {"csv": csv if streamed else run.cosim.write_csv(csv)}
    if figures and run.whole and len(run.cosim) > 1:
        paths |= save_figures_atomically(
            [run], run.scenario, out, title=f"{run.scenario.name}, {run.label} (co-simulation)"
        )
    summary = run.summary | {"figures": {k: str(v) for k, v in paths.items() if k != "csv"}}
    paths["summary"] = write_json(out / "summary.json", summary)
    return paths


def save_figures_atomically(
    runs: list[Any], scenario: Scenario, out_dir: Path, prefix: str = "", title: str = ""
) -> dict[str, Path]:
    """``save_figures`` into a temporary directory, then renamed into place."""
    traces = [r if isinstance(r, Trace) else Trace.of(r, getattr(r, "label", None)) for r in runs]
    out_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out_dir, prefix=".figures-"))
    try:
        written = save_figures(traces, scenario.params, tmp, prefix=prefix, title=title)
        final = {}
        for name, path in written.items():
            final[name] = out_dir / path.name
            os.replace(path, final[name])
        return final
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
