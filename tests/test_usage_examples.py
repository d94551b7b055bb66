"""The Python examples of docs/usage.md run as written, and examples/test_my_scenario.py
is a test file a user can copy: it passes for a requirement the scenario meets and fails
for one it does not."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
USAGE = ROOT / "docs" / "usage.md"
EXAMPLE = ROOT / "examples" / "test_my_scenario.py"
#: A block right after this comment is documentation only (it needs a cluster).
NOT_RUN = "<!-- not run:"


def python_blocks(text: str) -> list[tuple[int, str, bool]]:
    """(line, code, runnable) of every ```python block of a Markdown page."""
    out = []
    for m in re.finditer(r"^( *)```python\n(.*?)^\1```", text, flags=re.M | re.S):
        before = text[: m.start()].rstrip().splitlines()[-1:] or [""]
        code = "\n".join(line[len(m.group(1)) :] for line in m.group(2).splitlines())
        out.append((text[: m.start()].count("\n") + 1, code, NOT_RUN not in before[0]))
    return out


def test_the_page_has_runnable_examples() -> None:
    blocks = python_blocks(USAGE.read_text(encoding="utf-8"))
    assert sum(runnable for _, _, runnable in blocks) >= 3
    assert any(not runnable for _, _, runnable in blocks)  # the cluster example is marked


@pytest.mark.parametrize(
    "line, code",
    [(n, c) for n, c, run in python_blocks(USAGE.read_text(encoding="utf-8")) if run],
    ids=lambda v: f"line{v}" if isinstance(v, int) else "",
)
def test_usage_example_runs(line: int, code: str, fmus, tmp_path: Path) -> None:
    """Each example in a fresh directory whose build/fmus are the project's FMUs."""
    (tmp_path / "build").mkdir()
    (tmp_path / "build" / "fmus").symlink_to(next(iter(fmus.values())).parent)
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, f"docs/usage.md line {line}:\n{done.stderr[-3000:]}"


def _run_example(path: Path, cwd: Path, fmus) -> subprocess.CompletedProcess:
    (cwd / "build").mkdir(exist_ok=True)
    link = cwd / "build" / "fmus"
    if not link.exists():
        link.symlink_to(next(iter(fmus.values())).parent)
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:randomly", str(path)]
    command += ["-o", f"cache_dir={cwd / 'cache'}", "--rootdir", str(cwd)]
    return subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=900)


def test_example_test_file_passes_as_a_user_runs_it(fmus, tmp_path: Path) -> None:
    copy = tmp_path / "test_my_scenario.py"
    copy.write_text(EXAMPLE.read_text(encoding="utf-8"))
    done = _run_example(copy, tmp_path, fmus)
    assert done.returncode == 0, done.stdout[-3000:]
    assert "3 passed" in done.stdout


def test_example_test_file_fails_for_a_requirement_not_met(fmus, tmp_path: Path) -> None:
    """Example 2 at Ts up to 100 ms with d = 2 leaves the safe set (docs/sample-rate-study.md):
    the copied test must say so, not pass."""
    text = EXAMPLE.read_text(encoding="utf-8")
    text = text.replace('SCENARIO = "example1"', 'SCENARIO = "example2"')
    text = text.replace("PERIODS = (1e-3, 5e-3, 1e-2)", "PERIODS = (1e-2, 1e-1)")
    text = text.replace("DELAY = 1", "DELAY = 2")
    copy = tmp_path / "test_my_scenario.py"
    copy.write_text(text)
    done = _run_example(copy, tmp_path, fmus)
    assert done.returncode == 1, done.stdout[-3000:]
    assert "test_safe_up_to_10_ms_with_one_sample_of_delay FAILED" in done.stdout or (
        "FAILED" in done.stdout and "test_safe_up_to" in done.stdout
    )
