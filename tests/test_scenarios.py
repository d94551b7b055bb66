"""Scenario files: the shipped examples and the validation of every key."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from cosim.cli import main
from cosim.experiments.obstacles import ellipse_coefficients
from cosim.experiments.scenarios import Scenario, list_scenarios, load_scenario
from fmu_controller.params import EXAMPLE1, EXAMPLE2

VALID = """
name = "tiny"
stop_time = 1.0
controller = "pmn"
[initial_state]
x = 1.0
y = 0.1
theta = 0.0
v = 0.0
omega = 0.0
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_shipped_scenarios_are_the_paper_examples_and_the_obstacle_demos():
    assert list_scenarios() == ["blocked", "corridor", "example1", "example2", "example2_limits"]
    corridor, limited = load_scenario("corridor"), load_scenario("example2_limits")
    assert corridor.params.n_obstacles == 3 and not corridor.params.has_limits
    assert limited.params == EXAMPLE2.replace(u1_max=50.0, u2_max=50.0)
    assert limited.initial_state == load_scenario("example2").initial_state
    s1, s2 = load_scenario("example1"), load_scenario("example2")
    assert s1.params == EXAMPLE1
    assert s2.params == EXAMPLE2
    assert s1.initial_state == (7.0, 0.63, 2.55, -3.73, 4.13)
    assert s2.initial_state == (-5.0, 4.58, 4.65, -3.42, 4.71)
    for s in (s1, s2):
        assert s.controller == "qp"
        assert (s.Ts, s.delay_samples, s.latency_steps, s.plant_steps_per_sample) == (
            0.001,
            0,
            0,
            1,
        )
        assert s.params.h(*s.initial_state[:2]) > 0


def test_load_by_path_defaults_and_name(tmp_path):
    s = load_scenario(write(tmp_path, VALID.replace('name = "tiny"\n', "")))
    assert s.name == "s"  # the file stem
    assert s.description == ""
    assert s.params == EXAMPLE1  # ControllerParams defaults
    assert s.Ts == 0.001 and s.plant_steps_per_sample == 1


def test_replace_validates_and_accepts_param_dict():
    s = load_scenario("example1")
    r = s.replace(controller="nominal", stop_time=2.0, params={"eps": 0.5})
    assert (r.controller, r.stop_time, r.params.eps) == ("nominal", 2.0, 0.5)
    assert r.params.H_v == s.params.H_v
    with pytest.raises(ValueError, match="controller"):
        s.replace(controller="lqr")
    with pytest.raises(ValueError, match="unknown scenario field"):
        s.replace(colour="red")
    with pytest.raises(dataclass_frozen_error()):
        s.stop_time = 3.0


def dataclass_frozen_error() -> type[Exception]:
    from dataclasses import FrozenInstanceError

    return FrozenInstanceError


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        ("colour = 1\n", "colour"),
        ("[params]\nk_roh = 2.0\n", "k_roh"),
        ("[sampling]\nTs_ms = 1\n", "Ts_ms"),
    ],
)
def test_unknown_key_refused_with_its_name_file_and_allowed_keys(tmp_path, edit, key):
    text = edit + VALID if not edit.startswith("[") else VALID + edit
    path = write(tmp_path, text)
    with pytest.raises(ValueError) as info:
        load_scenario(path)
    message = str(info.value)
    assert repr(key) in message and str(path) in message and "allowed keys" in message


def test_unknown_initial_state_key_refused(tmp_path):
    path = write(tmp_path, VALID + "z = 1.0\n")  # still inside [initial_state]
    with pytest.raises(ValueError, match=r"unknown key 'z' in \[initial_state\]"):
        load_scenario(path)


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("stop_time = 1.0", "stop_time = -1.0", "stop_time"),
        ("stop_time = 1.0", 'stop_time = "long"', "stop_time"),
        ('controller = "pmn"', 'controller = "lqr"', "controller"),
        ('controller = "pmn"', "controller = 3", "controller"),
        ("x = 1.0", "x = nan", "initial_state.x"),
        ("x = 1.0", "x = inf", "initial_state.x"),
        ("v = 0.0", "v = true", "initial_state.v"),
        ("x = 1.0", "x = -3.0", "outside the safe set"),  # h = 1 - 3 - 0.08 < 0
        ("y = 0.1\n", "", "missing y"),
        ("stop_time = 1.0", "", "missing required key 'stop_time'"),
    ],
)
def test_bad_value_refused(tmp_path, old, new, match):
    path = write(tmp_path, VALID.replace(old, new))
    with pytest.raises(ValueError, match=match) as info:
        load_scenario(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize(
    ("table", "match"),
    [
        ("[params]\nk_rho = -1.0\n", "k_rho"),
        ("[params]\neps = 1.5\n", "eps"),
        ("[params]\nm = 0.5\n", "parameter m"),
        ("[sampling]\nTs = 0.0\n", "Ts"),
        ("[sampling]\ndelay_samples = 1.5\n", "delay_samples"),
        ("[sampling]\nlatency_steps = -1\n", "latency_steps"),
        ("[sampling]\nplant_steps_per_sample = 0\n", "plant_steps_per_sample"),
    ],
)
def test_bad_params_and_sampling_refused_with_file_name(tmp_path, table, match):
    path = write(tmp_path, VALID + table)
    with pytest.raises(ValueError, match=match) as info:
        load_scenario(path)
    assert str(path) in str(info.value)


def test_params_override_changes_safe_set_check(tmp_path):
    # Example 2's safe set 1 - x + 8 y^2 > 0 makes (1.5, 0.1) unsafe, Example 1's does not.
    text = VALID.replace("x = 1.0", "x = 1.5") + "[params]\nh_cx = -1.0\nh_cyy = 8.0\n"
    with pytest.raises(ValueError, match="outside the safe set"):
        load_scenario(write(tmp_path, text))


def test_unknown_name_and_unreadable_or_invalid_file(tmp_path):
    with pytest.raises(ValueError, match="unknown scenario 'example9'.*example1"):
        load_scenario("example9")
    with pytest.raises(ValueError, match="cannot read"):
        load_scenario(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match="invalid TOML"):
        load_scenario(write(tmp_path, "stop_time = = 1"))


def test_scenario_constructed_in_code_is_validated():
    s = Scenario("a", 1.0, (1.0, 0.0, 0.0, 0.0, 0.0))
    assert s.source is None and math.isclose(s.params.h(1.0, 0.0), 2.0)
    assert s.controller == s.settings.controller == "qp" and s.Ts == s.settings.Ts
    with pytest.raises(ValueError, match="5 components"):
        Scenario("a", 1.0, (1.0, 0.0))
    with pytest.raises(ValueError, match="settings must be a ControllerSettings"):
        Scenario("a", 1.0, (1.0, 0.0, 0.0, 0.0, 0.0), settings="qp")
    with pytest.raises(AttributeError, match="no attribute 'Tss'"):
        _ = s.Tss
    with pytest.raises(ValueError, match="unknown scenario field"):
        s.replace(Tss=1.0)
    assert s.replace(Ts=0.01, delay_samples=2).settings == s.settings.replace(
        Ts=0.01, delay_samples=2
    )


@pytest.mark.parametrize(
    "argv",
    [
        ["--scenario", "example9"],
        ["--scenario", "example1", "--param", "eps=2"],
        ["--scenario", "example1", "--param", "k_roh=1"],
        ["--scenario", "example1", "--param", "eps"],
        ["--scenario", "example1", "--stop-time", "-1"],
    ],
)
def test_cli_reference_bad_input_exit_2_without_traceback(tmp_path, capsys, argv):
    assert main(["reference", *argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("cosim reference: error:") and "Traceback" not in err
    assert not any(tmp_path.iterdir())


def test_params_take_public_names_and_refuse_lam_naming_lambda(tmp_path):
    scenario = load_scenario(write(tmp_path, VALID + "[params]\nlambda = 2.5\n"))
    assert scenario.params.lam == 2.5
    refusal = r"s\.toml: \[params\]: parameter 'lam' is called 'lambda'"
    with pytest.raises(ValueError, match=refusal):
        load_scenario(write(tmp_path, VALID + "[params]\nlam = 2.5\n"))


@given(
    st.floats(-5, 5),
    st.floats(-5, 5),
    st.floats(0.1, 3),
    st.floats(0.1, 3),
    st.floats(-180, 180),
    st.floats(0, 2 * math.pi),
)
def test_ellipse_coefficients_vanish_on_the_ellipse(px, py, a, b, angle, t):
    c0, cx, cy, cxx, cxy, cyy = ellipse_coefficients((px, py), (a, b), angle)
    c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    for scale, expected in ((1.0, 0.0), (0.0, -1.0), (2.0, 3.0)):
        ex, ey = scale * a * math.cos(t), scale * b * math.sin(t)
        x, y = px + c * ex - s * ey, py + s * ex + c * ey
        h = c0 + cx * x + cy * y + cxx * x * x + cxy * x * y + cyy * y * y
        assert h == pytest.approx(expected, abs=1e-7 * (1 + abs(c0)))


def test_obstacles_and_limits_tables(tmp_path):
    text = VALID + (
        "[[obstacles]]\nellipse = { center = [3.0, 3.0], semi_axes = [1.0, 0.5] }\n"
        "[[obstacles]]\nc0 = 2.0\ncx = -1.0\n"
        "[limits]\nu1_max = 5.0\nu2_max = 7.0\n"
    )
    s = load_scenario(write(tmp_path, text))
    assert s.params.n_obstacles == 2 and s.params.obstacles[1] == (2.0, -1.0, 0.0, 0.0, 0.0, 0.0)
    assert s.params.h_each(3.0, 3.0)[0] == pytest.approx(-1.0)
    assert (s.params.u1_max, s.params.u2_max) == (5.0, 7.0)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ("[[obstacles]]\nellipse = { center = [3.0, 3.0] }\n", "missing \\['semi_axes'\\]"),
        ("[[obstacles]]\nellipse = { center = [3, 3], semi_axes = [1, -1] }\n", "must be > 0"),
        (
            "[[obstacles]]\nc0 = 1.0\nellipse = { center = [3, 3], semi_axes = [1, 1] }\n",
            "either ellipse or the coefficients",
        ),
        ("[[obstacles]]\nc9 = 1.0\n", "#1: unknown key"),
        ("[params]\nh_c0 = 2.0\n[[obstacles]]\nc0 = 1.0\n", "either as \\[\\[obstacles\\]\\]"),
        ("[limits]\nu1_max = -1.0\n", "u1_max .* must be >= 0"),
        ("[limits]\nu3_max = 1.0\n", "unknown key 'u3_max' in \\[limits\\]"),
        ("".join("[[obstacles]]\nc0 = 1.0\n" for _ in range(9)), "at most 8"),
    ],
)
def test_bad_obstacles_and_limits_are_refused_by_name(tmp_path, extra, message):
    with pytest.raises(ValueError, match=message):
        load_scenario(write(tmp_path, VALID + extra))
