"""A user's own scenario through ``cosim study --scenario`` and ``cosim report``."""

from __future__ import annotations

import json

import pytest

from cosim.cli import main

SCENARIO = """\
name = "my ellipse"
description = "park behind a keep-out ellipse"
controller = "qp"
stop_time = 1.0

[initial_state]
x = 3.0
y = 0.4
theta = 3.1
v = 0.0
omega = 0.0

[[obstacles]]
ellipse = {center = [1.5, 0.0], semi_axes = [0.5, 0.3]}
"""


def test_user_scenario_study_and_report(tmp_path, capsys):
    scenario = tmp_path / "scenarios" / "ellipse.toml"
    scenario.parent.mkdir()
    scenario.write_text(SCENARIO)
    out = tmp_path / "study"
    argv = ["study", "--scenario", str(scenario), "--ts", "0.01", "0.02", "--delay-samples", "0"]
    argv += ["--controller", "qp", "--engine", "native", "--quiet", "--out", str(out)]
    assert main(argv) == 0, capsys.readouterr().err
    page = (out / "study.md").read_text()
    assert "park behind a keep-out ellipse" in page
    assert "| example | controller | d | largest safe Ts | first unsafe Ts |" in page
    rows = json.loads((out / "sweep.json").read_text())
    assert sorted(r["Ts"] for r in rows) == [0.0, 0.01, 0.02]  # the reference once
    names = {p.name for p in (out / "figures").iterdir()}
    assert {"safety_map_my_ellipse.png", "min_h_vs_Ts_my_ellipse.png"} <= names
    assert "figures/safety_map_my_ellipse.png" in page
    assert not [p for p in (out / "figures").rglob("*") if p.is_dir()]

    (out / "study.md").unlink()
    assert main(["report", str(out)]) == 0
    assert (out / "study.md").read_text() == page
    assert main(["report", str(tmp_path / "missing")]) == 2


def test_user_study_with_the_deadlock_remedy_variant(tmp_path, capsys):
    """``--variants qp+detour`` on a keep-out scenario: the remedy runs over the grid and in
    continuous time, and the page names the variant."""
    scenario = tmp_path / "ellipse.toml"
    scenario.write_text(SCENARIO)
    out = tmp_path / "study"
    argv = ["study", "--scenario", str(scenario), "--ts", "0.01", "--delay-samples", "0"]
    argv += ["--variants", "qp+detour", "--engine", "native", "--quiet", "--out", str(out)]
    assert main(argv) == 0, capsys.readouterr().err
    rows = json.loads((out / "sweep.json").read_text())
    runs = sorted((r["deadlock_mode"], r["Ts"]) for r in rows)
    assert runs == [(0, 0.0), (0, 0.01), (1, 0.0), (1, 0.01)]  # each with its reference
    page = (out / "study.md").read_text()
    assert "- `qp+detour` — d = 0:" in page and "| my ellipse | qp+detour | 0 |" in page
    assert "**my ellipse, `qp+detour`**" in page
    # the findings table and the remedy's continuous-time reference
    assert page.count("| my ellipse | qp+detour |") == 2


def test_study_help_lists_the_remedy_variant(capsys):
    with pytest.raises(SystemExit):
        main(["study", "--help"])
    assert "qp+detour" in " ".join(capsys.readouterr().out.split())


def test_unknown_variant_is_refused(tmp_path, capsys):
    scenario = tmp_path / "ellipse.toml"
    scenario.write_text(SCENARIO)
    argv = ["study", "--scenario", str(scenario), "--variants", "qp+detuor", "--quiet"]
    assert main([*argv, "--out", str(tmp_path / "s")]) == 2
    assert "unknown variant 'qp+detuor'" in capsys.readouterr().err
