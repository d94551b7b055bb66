"""``cosim run``, ``cosim validate``, ``cosim demo``: outputs, exit codes, messages."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from cosim.cli import main

ROOT = Path(__file__).resolve().parents[1]
FMU_DIR = ROOT / "build" / "fmus"

REQUIRED_SUMMARY_KEYS = (
    "min_h",
    "violated",
    "t_violation",
    "converged",
    "final_rho",
    "t_rho_001",
    "max_abs_u1",
    "max_abs_u2",
    "steps",
    "wall_time_s",
    "complete",
    "error",
    "config",
)


def _run(capsys, out: Path, *options: str) -> tuple[int, str, str]:
    code = main(["run", "--fmu-dir", str(FMU_DIR), "--out", str(out), *options])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def test_run_writes_result_summary_and_figures(fmus, tmp_path, capsys):
    out = tmp_path / "run"
    code, stdout, err = _run(
        capsys,
        out,
        "--scenario",
        "example1",
        "--controller",
        "qp",
        "--ts",
        "0.01",
        "--plant-steps-per-sample",
        "2",
        "--stop-time",
        "1.0",
    )
    assert code == 0, err
    assert "min_h:" in stdout and "wrote" in stdout
    data = read_csv(out / "result.csv")
    assert data.dtype.names[0] == "time"
    assert {"controller.u1", "controller.active_set", "plant.x", "plant.u2"} <= set(
        data.dtype.names
    )
    assert len(data) == 201 and data["time"][-1] == pytest.approx(1.0)
    summary = _summary(out)
    for key in REQUIRED_SUMMARY_KEYS:
        assert key in summary, key
    assert summary["complete"] is True and summary["error"] is None
    assert summary["steps"] == 200
    config = summary["config"]
    assert config["Ts"] == 0.01 and config["step_size"] == pytest.approx(0.005)
    assert config["controller"] == "qp" and config["params"]["h1_cyy"] == -8.0
    for name in ("path", "polar", "h", "u"):
        assert (out / f"{name}.png").stat().st_size > 1000
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temp files left


def test_python_controller_gives_the_same_csv(fmus, tmp_path, capsys):
    options = (
        "--scenario",
        "example2",
        "--controller",
        "nominal",
        "--ts",
        "0.005",
        "--delay-samples",
        "1",
        "--latency-steps",
        "2",
        "--stop-time",
        "0.5",
        "--no-figures",
    )
    assert _run(capsys, tmp_path / "fmu", *options)[0] == 0
    assert _run(capsys, tmp_path / "py", *options, "--python-controller")[0] == 0
    a, b = read_csv(tmp_path / "fmu" / "result.csv"), read_csv(tmp_path / "py" / "result.csv")
    assert a.dtype.names == b.dtype.names
    for name in a.dtype.names:
        np.testing.assert_allclose(a[name], b[name], rtol=0, atol=1e-9, err_msg=name)
    assert _summary(tmp_path / "py")["fmus"]["controller"] == "python"
    assert _summary(tmp_path / "fmu")["config"]["loop_delay_s"] == pytest.approx(0.015)


def test_scenario_file_with_an_unknown_key_is_refused(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    text = (
        Path("cosim/scenarios/example1.toml")
        .read_text()
        .replace("[sampling]", "[sampling]\nTss = 1")
    )
    bad.write_text(text)
    code, _, err = _run(capsys, tmp_path / "out", "--scenario", str(bad))
    assert code == 2
    assert "unknown key 'Tss' in [sampling]" in err and str(bad) in err
    assert "Traceback" not in err and not (tmp_path / "out").exists()


def test_unknown_scenario_name_is_refused(tmp_path, capsys):
    code, _, err = _run(capsys, tmp_path / "out", "--scenario", "example9")
    assert code == 2 and "unknown scenario 'example9'" in err


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (("--ts", "0.01", "--step-size", "0.003"), "is not an integer multiple"),
        (("--delay-samples", "-1"), "parameter delay_samples (computation delay d"),
        (("--latency-steps", "-2"), "latency_steps must be an integer >= 0, got -2"),
        (("--ts", "-0.01"), "parameter Ts (sample period Ts in s) must be > 0, got -0.01"),
        (("--param", "eps"), "--param expects NAME=NUMBER"),
        (("--plant-param", "nonsense=1"), "has no variable(s) 'nonsense'"),
    ],
)
def test_bad_options_exit_2_with_a_message(fmus, tmp_path, capsys, options, message):
    code, _, err = _run(
        capsys, tmp_path / "out", "--scenario", "example1", "--stop-time", "0.1", *options
    )
    assert code == 2, err
    assert message in err and err.startswith("cosim run: error:") and "Traceback" not in err
    assert not (tmp_path / "out" / "result.csv").exists()


def test_missing_fmu_names_the_file(tmp_path, capsys):
    missing = tmp_path / "Missing.fmu"
    code, _, err = _run(
        capsys, tmp_path / "out", "--scenario", "example1", "--controller-fmu", str(missing)
    )
    assert code == 1 and f"controller FMU not found: {missing}" in err


def test_broken_fmu_names_the_file_and_leaves_old_results(fmus, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "result.csv").write_text("old\n")
    garbage = tmp_path / "Broken.fmu"
    garbage.write_bytes(b"\x00garbage" * 100)
    code, _, err = _run(capsys, out, "--scenario", "example1", "--plant-fmu", str(garbage))
    assert code == 1 and f"cannot read plant FMU {garbage}" in err
    assert (out / "result.csv").read_text() == "old\n"  # completely or not at all


def test_fmu_refusing_a_value_at_initialization(fmus, tmp_path, capsys):
    code, _, err = _run(
        capsys,
        tmp_path / "out",
        "--scenario",
        "example1",
        "--plant-param",
        "integratorTolerance=1.0",
    )
    assert code == 1 and "Traceback" not in err
    assert "plant FMU" in err and "fmi2ExitInitializationMode returned Error at t = 0 s" in err
    assert "integratorTolerance = 1 is out of range" in err
    assert not (tmp_path / "out" / "result.csv").exists()


def test_fmu_error_mid_run_writes_partial_results(fmus, tmp_path, capsys):
    """Nominal at Ts = 0.5 s is unstable: the plant FMU fails at t = 3.5 s."""
    out = tmp_path / "out"
    code, _, err = _run(
        capsys,
        out,
        "--scenario",
        "example1",
        "--controller",
        "nominal",
        "--ts",
        "0.5",
        "--stop-time",
        "10",
    )
    assert code == 1
    assert "simulation failed: plant FMU" in err and "ForceUnicycle.fmu" in err
    assert "fmi2DoStep returned Error at t = 2 s" in err
    assert "more than 1000 internal steps (integratorMaxSteps)" in err and "Traceback" not in err
    data = read_csv(out / "result.csv")
    assert len(data) == 5 and data["time"][-1] == pytest.approx(2.0)
    summary = _summary(out)
    assert summary["complete"] is False and "t = 2 s" in summary["error"]
    assert summary["steps"] == 4 and summary["stop_time"] == pytest.approx(2.0)


def test_validate_built_fmus(fmus, capsys):
    assert main(["validate", "--fmu-dir", str(FMU_DIR)]) == 0
    stdout = capsys.readouterr().out
    for name in ("ForceUnicycle", "DynamicUnicycle", "SafetyController"):
        assert f"{name}.fmu: OK" in stdout


def test_validate_reports_problems(tmp_path, capsys):
    garbage = tmp_path / "Broken.fmu"
    garbage.write_bytes(b"not a zip")
    assert main(["validate", str(garbage), str(tmp_path / "Missing.fmu")]) == 1
    captured = capsys.readouterr()
    assert "Broken.fmu: 1 problem(s)" in captured.out and "cannot validate" in captured.err
    assert "file not found" in captured.err


def test_demo_writes_the_report(fmus, tmp_path, capsys):
    out = tmp_path / "demo"
    assert (
        main(
            [
                "demo",
                "--out",
                str(out),
                "--fmu-dir",
                str(FMU_DIR),
                "--ts",
                "0.01",
                "--stop-time",
                "0.3",
            ]
        )
        == 0
    )
    report = (out / "report.md").read_text()
    assert (
        "| example1 | qp | continuous |" in report and "| example2 | pmn | Ts = 10 ms |" in report
    )
    for e in ("example1", "example2"):
        for c in ("nominal", "pmn", "qp"):
            assert f"figures/{e}_{c}_path.png" in report
            assert (out / "figures" / f"{e}_{c}_h.png").exists()
            assert (out / "runs" / e / c / "Ts_10ms" / "result.csv").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["runs"]) == {
        f"{e}/{c}" for e in ("example1", "example2") for c in ("nominal", "pmn", "qp")
    }
    # the deadlock remedy: blocked with qp and qp+detour, continuous and sampled
    assert "## The deadlock remedy" in report and "figures/blocked_path.png" in report
    assert "| qp+detour | continuous |" in report and "| qp | Ts = 10 ms |" in report
    assert (out / "figures" / "blocked_path.png").exists()
    assert (out / "runs" / "blocked" / "qp+detour" / "Ts_10ms" / "result.csv").exists()
    assert set(summary["remedy"]) == {"blocked/qp", "blocked/qp+detour"}


def test_param_lambda_is_accepted_lam_refused_and_summary_says_lambda(fmus, tmp_path, capsys):
    base = ("--scenario", "example1", "--stop-time", "0.05", "--no-figures")
    code, _, err = _run(capsys, tmp_path / "ok", *base, "--param", "lambda=2.5")
    assert code == 0, err
    params = _summary(tmp_path / "ok")["config"]["params"]
    assert params["lambda"] == 2.5 and "lam" not in params
    code, _, err = _run(capsys, tmp_path / "old", *base, "--param", "lam=2.5")
    assert code == 2 and "parameter 'lam' is called 'lambda'" in err
