"""The outputs of ``cosim sweep``: its figures are drawn again only when what they show (or
the files on disk) changed (``cosim.reports.sweep_outputs``); the drawing itself is
``cosim.reports.study.write_figures``, stood in for here by a writer of small files."""

from __future__ import annotations

import json

import pytest

from cosim.reports import sweep_outputs


def _rows(min_h=0.5):
    return [
        {"scenario": "example1", "controller": "qp", "Ts": ts, "min_h": min_h, "error": None}
        for ts in (0.001, 0.01)
    ]


@pytest.fixture
def drawn(monkeypatch):
    """The calls of the stand-in for ``write_figures``, which writes one file per row."""
    calls = []

    def write_figures(out, rows):
        calls.append(list(rows))
        paths = []
        for r in rows:
            path = out / f"min_h_{r['Ts'] * 1e3:g}ms.png"
            path.write_text(json.dumps(r))
            paths.append(path)
        return paths

    monkeypatch.setattr(sweep_outputs, "write_figures", write_figures)
    return calls


def test_the_same_rows_again_keep_the_figures(tmp_path, drawn):
    out, cache = tmp_path / "out", tmp_path / "cache"
    first = sweep_outputs.write_sweep_outputs(out, _rows(), cache)
    assert first["figures_drawn"] and len(drawn) == 1
    stamps = {p: p.stat().st_mtime_ns for p in first["figures"]}
    again = sweep_outputs.write_sweep_outputs(out, _rows(), cache)
    assert not again["figures_drawn"] and len(drawn) == 1
    assert again["figures"] == first["figures"]
    assert {p: p.stat().st_mtime_ns for p in again["figures"]} == stamps
    assert (out / "sweep.csv").is_file() and (out / "sweep.json").is_file()
    # the record is in the run cache, nothing new in the output directory
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["sweep.csv", "sweep.json", *(p.name for p in first["figures"])]
    )
    assert [p.name.startswith("figures-") for p in cache.iterdir()] == [True]


def test_other_rows_draw_again(tmp_path, drawn):
    out, cache = tmp_path / "out", tmp_path / "cache"
    sweep_outputs.write_sweep_outputs(out, _rows(), cache)
    assert sweep_outputs.write_sweep_outputs(out, _rows(min_h=0.25), cache)["figures_drawn"]
    assert drawn[-1] == _rows(min_h=0.25)
    # and back: the first record still holds, but its figures were overwritten
    assert sweep_outputs.write_sweep_outputs(out, _rows(), cache)["figures_drawn"]


@pytest.mark.parametrize("change", ["edited", "deleted"])
def test_a_figure_changed_on_disk_draws_again(tmp_path, drawn, change):
    out, cache = tmp_path / "out", tmp_path / "cache"
    figures = sweep_outputs.write_sweep_outputs(out, _rows(), cache)["figures"]
    if change == "edited":
        figures[0].write_text("by hand")
    else:
        figures[0].unlink()
    assert sweep_outputs.write_sweep_outputs(out, _rows(), cache)["figures_drawn"]
    assert figures[0].read_text() == json.dumps(_rows()[0])


def test_another_output_directory_draws_its_own(tmp_path, drawn):
    cache = tmp_path / "cache"
    sweep_outputs.write_sweep_outputs(tmp_path / "a", _rows(), cache)
    assert sweep_outputs.write_sweep_outputs(tmp_path / "b", _rows(), cache)["figures_drawn"]
    assert (tmp_path / "b" / "min_h_1ms.png").is_file()


def test_a_broken_record_draws_again(tmp_path, drawn):
    out, cache = tmp_path / "out", tmp_path / "cache"
    sweep_outputs.write_sweep_outputs(out, _rows(), cache)
    (record,) = cache.iterdir()
    record.write_text("{not json")
    assert sweep_outputs.write_sweep_outputs(out, _rows(), cache)["figures_drawn"]


def test_the_key_covers_the_drawing_code(tmp_path, monkeypatch):
    table = tmp_path / "sweep.json"
    table.write_text("[]")
    source = tmp_path / "pkg" / "draw.py"
    source.parent.mkdir()
    source.write_text("A = 1\n")
    monkeypatch.setattr(sweep_outputs, "SOURCES", (source.parent,))
    key = sweep_outputs.figures_key(table, tmp_path, ["example1"])
    assert sweep_outputs.figures_key(table, tmp_path, ["example1"]) == key
    source.write_text("A = 2\n")
    assert sweep_outputs.figures_key(table, tmp_path, ["example1"]) != key
