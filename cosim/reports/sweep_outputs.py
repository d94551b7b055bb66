"""The outputs of ``cosim sweep`` (``sweep.csv``, ``sweep.json``, figures), the figures drawn
again only when what they show has changed.

A sweep whose runs are all cached computes nothing, yet drawing its figures costs
matplotlib's import (~0.6 s) and some 0.2 s per figure: most of the command's time.
:func:`write_sweep_outputs` writes the tables (``cosim.reports.study.write_sweep``), then
looks in the run cache for the record ``figures-<key>.json``. The key is the SHA-256 of
``sweep.json`` (the rows as stored), the output directory, the names and descriptions of
the rows' scenarios, the Python sources of ``cosim`` and ``fmu_controller`` and
matplotlib's version: everything the figures are drawn from. The record lists the figures
drawn from that, each with its SHA-256; when every one of them is still in the output
directory unchanged, they are kept as they are (matplotlib is not imported). Else
``cosim.reports.study.write_figures`` draws them and the record is written.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import fmu_controller
from cosim.engine.results import write_json
from cosim.reports.study import scenario_info, write_figures, write_sweep

#: The folders whose Python sources draw the figures: any change there draws them again.
SOURCES = (Path(__file__).resolve().parents[1], Path(fmu_controller.__file__).resolve().parent)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def figures_key(sweep_json: Path, out: Path, scenarios: Sequence[str]) -> str:
    """The SHA-256 of everything the figures of a sweep are drawn from (module docstring)."""
    h = hashlib.sha256()

    def part(data: bytes) -> None:
        h.update(len(data).to_bytes(8, "little") + data)

    part(sweep_json.read_bytes())
    part(os.fsencode(out.resolve()))
    part(json.dumps({k: scenario_info(k) for k in sorted(scenarios)}, sort_keys=True).encode())
    for folder in SOURCES:
        for path in sorted(folder.rglob("*.py")):
            part(path.relative_to(folder.parent).as_posix().encode())
            part(path.read_bytes())
    spec = importlib.util.find_spec("matplotlib")  # its version, without importing it
    version = Path(spec.origin).with_name("_version.py") if spec and spec.origin else None
    part(version.read_bytes() if version and version.is_file() else str(spec).encode())
    return h.hexdigest()


def _recorded(record: Path, out: Path) -> list[Path] | None:
    """The figures of ``record`` if every one is in ``out`` as it was drawn, else None."""
    try:
        digests = json.loads(record.read_text())["figures"]
        paths = [out / name for name in digests]
        pairs = zip(paths, digests.values(), strict=True)
        same = all(p.is_file() and _sha256(p) == d for p, d in pairs)
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    return paths if same else None


def write_sweep_outputs(
    out_dir: str | os.PathLike, rows: Sequence[dict[str, Any]], cache_dir: str | os.PathLike
) -> dict[str, Any]:
    """``sweep.csv``, ``sweep.json`` and the figures of a sweep into ``out_dir``; the
    figures are drawn unless the record in ``cache_dir`` (the run cache) shows that the
    same ones are there already.

    Returns
    -------
    dict
        ``csv`` and ``json``: the tables; ``figures``: the list of figure paths;
        ``figures_drawn``: False if they were kept.
    """
    out = Path(out_dir)
    files: dict[str, Any] = dict(write_sweep(out, rows))
    key = figures_key(files["json"], out, sorted({r["scenario"] for r in rows}))
    record = Path(cache_dir) / f"figures-{key}.json"
    figures = _recorded(record, out)
    drawn = figures is None
    if figures is None:
        figures = write_figures(out, rows)
        digests = {p.relative_to(out).as_posix(): _sha256(p) for p in figures}
        write_json(record, {"figures": digests})
    return files | {"figures": figures, "figures_drawn": drawn}
