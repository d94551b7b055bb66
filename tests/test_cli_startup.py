"""The command line starts without its heavy libraries: ``cosim --help`` builds the parser of
every subcommand without python-control, scipy, matplotlib, fmpy or numpy, and a sweep
whose runs are all cached (and whose figures are drawn already) without python-control,
scipy or matplotlib. Checked in fresh interpreters through ``sys.modules``; the times are
``benchmarks/bench_cli.py``'s (no timing here)."""

from __future__ import annotations

import json
import subprocess
import sys

from conftest import FMU_DIR, ROOT

#: Never loaded to print the help: each costs 0.1 s (numpy, fmpy) to 1.2 s (control).
HEAVY = ("control", "scipy", "matplotlib", "fmpy", "numpy")
#: Never loaded by a fully cached sweep (which needs numpy and fmpy for its FMU check).
HEAVY_FOR_A_CACHED_SWEEP = ("control", "scipy", "matplotlib")


def _loaded(code: str, cwd=ROOT) -> list[str]:
    """The top-level modules of HEAVY that running ``code`` in a fresh interpreter loads."""
    script = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    done = subprocess.run(
        [sys.executable, "-c", script], cwd=cwd, capture_output=True, text=True, check=True
    )
    modules = json.loads(done.stdout.strip().splitlines()[-1])
    return sorted({m.split(".")[0] for m in modules} & set(HEAVY))


def test_help_loads_no_heavy_library():
    code = "from cosim.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass"
    assert _loaded(code) == []


def test_every_subcommand_help_is_built_without_them():
    """build_parser() declares every subcommand's options, as ``cosim X --help`` does."""
    code = "from cosim.cli import build_parser\nbuild_parser().format_help()"
    assert _loaded(code) == []


def test_a_cached_sweep_loads_no_control_scipy_or_matplotlib(fmus, tmp_path):
    argv = [
        "sweep",
        "--scenario",
        "example1",
        "--controller",
        "qp",
        "--ts",
        "0.01",
        "--stop-time",
        "0.2",
        "--quiet",
        "--out",
        str(tmp_path / "sweep"),
        "--fmu-dir",
        str(FMU_DIR),
    ]
    code = f"from cosim.cli import main\nassert main({argv!r}) == 0"
    first = _loaded(code, cwd=tmp_path)  # runs it, draws the figures
    assert "matplotlib" in first
    loaded = _loaded(code, cwd=tmp_path)
    assert [m for m in loaded if m in HEAVY_FOR_A_CACHED_SWEEP] == []
    assert sorted(p.name for p in (tmp_path / "sweep").glob("*.png"))
