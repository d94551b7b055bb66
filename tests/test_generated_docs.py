"""Generated documents follow from their stored data: re-rendered, they equal the files."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.reports.examples_page import TABLES, begin_marker, end_marker, fill_tables
from cosim.reports.obstacles_page import (
    LIMIT_TABLES,
    LIMITS_SOURCE,
    OBSTACLE_TABLES,
    OBSTACLES_SOURCE,
)
from cosim.reports.study import study_data_path, write_study
from cosim.reports.study_text import render_data

DOCS = Path(__file__).resolve().parents[1] / "docs"
STUDY_PAGE = DOCS / "sample-rate-study.md"
EXAMPLES_PAGE = DOCS / "examples.md"
#: Facts about a machine, which a page rendered from data must not state.
MACHINE_FACTS = re.compile(r"\d+[- ]core|\bthis machine\b|\bcores?\b|\bCPUs?\b", re.IGNORECASE)


def _load(path: Path):
    return json.loads(path.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def study_data() -> dict:
    return _load(study_data_path(STUDY_PAGE))


def test_study_page_is_rendered_from_its_stored_data(study_data):
    assert render_data(study_data) == STUDY_PAGE.read_text(encoding="utf-8"), (
        f"{STUDY_PAGE.name} differs from its rendering from {study_data_path(STUDY_PAGE).name}; "
        "regenerate it with `.venv/bin/cosim study --render-only` (the page from the stored "
        "data) or `.venv/bin/cosim study` (the sweep, the data and the page)"
    )


def test_study_page_links_existing_figures(study_data):
    for path in study_data["figures"].values():
        assert (STUDY_PAGE.parent / path).is_file(), path


def test_study_prose_states_no_machine_facts(study_data):
    text = render_data(study_data)
    assert not MACHINE_FACTS.findall(text)
    info = study_data["info"]
    assert f"wall time of the invocation: {info['wall_time_s']:.0f} s" in text


def test_study_prose_states_the_invocation_only_as_its_data(study_data):
    info = dict(study_data["info"], wall_time_s=12345.4, jobs=7)
    text = render_data(dict(study_data, info=info))
    assert "wall time of the invocation: 12345 s (worker processes: 7)" in text


def test_write_study_stores_the_data_it_renders_the_page_from(tmp_path, study_data):
    rows = [r for r in study_data["rows"] if r["scenario"] == "example1"]
    info = {"runs": len(rows), "computed": 0, "failed": 0, "jobs": None, "wall_time_s": 0.5}
    doc = write_study(tmp_path / "docs" / "study.md", rows, tmp_path / "docs" / "figs", info)
    stored = _load(study_data_path(doc))
    assert stored == {"info": info, "figures": stored["figures"], "rows": rows}
    assert sorted(stored["figures"].values())[0].startswith("figs/")
    assert all((doc.parent / path).is_file() for path in stored["figures"].values())
    assert doc.read_text(encoding="utf-8") == render_data(stored)
    doc.write_text("stale", encoding="utf-8")
    assert main(["study", "--render-only", "--doc", str(doc)]) == 0
    assert doc.read_text(encoding="utf-8") == render_data(stored)


def test_study_includes_the_deadlock_remedy(study_data):
    """``blocked``: the paper's QP and ``qp+detour`` over Ts x d and in continuous time, in
    the findings, the tables, the remedy's paragraph and the figures."""
    from cosim.experiments.goal_benchmark import row_variant
    from cosim.experiments.plans import BLOCKED_SCENARIO, STUDY_DELAYS, STUDY_TS, study_configs
    from cosim.experiments.sweep import flat_config

    blocked = [c for c in study_configs() if c.scenario == BLOCKED_SCENARIO]
    refs = [flat_config(c) for c in blocked if c.continuous]
    assert sorted(row_variant(r) for r in refs) == ["qp", "qp+detour"]
    assert len(blocked) == 2 * (1 + len(STUDY_TS) * len(STUDY_DELAYS))
    text = render_data(study_data)
    assert "### The deadlock remedy: `qp+detour`" in text
    assert "- `qp+detour` — d = 0:" in text and "**blocked, `qp+detour`**" in text
    for d in STUDY_DELAYS:
        assert f"| blocked | qp+detour | {d} |" in text  # findings and cost tables
        assert f"- **d = {d}**: `qp` parks in" in text
    assert text.count("| blocked | qp+detour |") == 2 * len(STUDY_DELAYS) + 1  # + reference
    assert {"safety_map_blocked.png", "min_h_vs_Ts_blocked.png"} <= set(study_data["figures"])


def test_render_only_without_stored_data_is_refused(tmp_path, capsys):
    assert main(["study", "--render-only", "--doc", str(tmp_path / "page.md")]) == 2
    assert "page.json" in capsys.readouterr().err
    assert not (tmp_path / "page.md").exists()


def test_examples_tables_are_rendered_from_the_stored_data():
    page = EXAMPLES_PAGE.read_text(encoding="utf-8")
    assert fill_tables(page, _load(DOCS / "examples_data.json")) == page, (
        f"the generated tables of {EXAMPLES_PAGE.name} differ from their rendering from "
        "examples_data.json; regenerate them with "
        "`.venv/bin/python benchmarks/examples_study.py --render-only`"
    )


def test_every_examples_table_is_marked_once():
    page = EXAMPLES_PAGE.read_text(encoding="utf-8")
    for name in TABLES:
        assert page.count(begin_marker(name)) == 1 and page.count(end_marker(name)) == 1
        assert page.index(begin_marker(name)) < page.index(end_marker(name))


def test_unmarked_page_is_refused():
    with pytest.raises(ValueError, match="begin controllers table"):
        fill_tables("no markers here", _load(DOCS / "examples_data.json"))


@pytest.mark.parametrize(
    ("data_file", "tables", "source"),
    [
        ("obstacles_data.json", OBSTACLE_TABLES, OBSTACLES_SOURCE),
        ("limits_study.json", LIMIT_TABLES, LIMITS_SOURCE),
    ],
)
def test_obstacle_and_limit_tables_are_rendered_from_the_stored_data(data_file, tables, source):
    page = EXAMPLES_PAGE.read_text(encoding="utf-8")
    assert fill_tables(page, _load(DOCS / data_file), tables, source) == page, (
        f"the tables of {EXAMPLES_PAGE.name} from {data_file} differ from their rendering: "
        f"rerun {source.split(' from ')[0]}"
    )
