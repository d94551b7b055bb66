"""The prose of docs/sample-rate-study.md, filled in from the study's rows."""

from __future__ import annotations

from cosim.study import findings_table, runs_table


def render(rows, figures: dict[str, str], info: dict) -> str:
    parts = ["# Sample-rate study (draft)", "", findings_table(rows), ""]
    for sc in ("example1", "example2"):
        for ctl in ("nominal", "pmn", "qp"):
            parts += [f"## {sc} {ctl}", "", runs_table(rows, sc, ctl), ""]
    parts += [f"![]({p})" for p in figures.values()]
    return "\n".join(parts) + "\n"
