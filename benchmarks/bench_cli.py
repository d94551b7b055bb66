"""Median wall time of the command line starting: ``cosim --help`` and a cached sweep.

Each repetition is a fresh process, as a user runs it: ``cosim --help`` (the parser of
every subcommand, nothing run), and ``cosim sweep`` of 4 runs (Example 1, QP, Ts = 1, 5,
10, 20 ms, 2 s) whose runs are all in the cache: a temporary cache and output directory,
filled by one sweep first, with the project's FMUs in ``build/fmus`` (built if needed).
Prints the medians and their ratio to the goals of issue 19 (``cosim --help`` <= 0.3 s, a
cached 4-run sweep <= 1 s; a ratio below 1 meets the goal).
Run: ``.venv/bin/python benchmarks/bench_cli.py [REPETITIONS]`` (default 7).
"""

from __future__ import annotations

import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GOALS = {"cosim --help": 0.3, "cached 4-run sweep": 1.0}
SWEEP = [
    "sweep",
    "--scenario",
    "example1",
    "--controller",
    "qp",
    "--ts",
    "0.001",
    "0.005",
    "0.01",
    "0.02",
    "--stop-time",
    "2",
    "--quiet",
]


def cosim_command() -> list[str]:
    """The ``cosim`` entry point of this interpreter's environment (else ``-m cosim``)."""
    script = Path(sys.executable).parent / "cosim"
    if script.is_file():
        return [str(script)]
    found = shutil.which("cosim")
    return [found] if found else [sys.executable, "-m", "cosim"]


def wall_time(argv: list[str]) -> float:
    """Seconds of one run of ``argv`` in a fresh process (it must succeed)."""
    start = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return time.perf_counter() - start


def main(repetitions: int = 7) -> None:
    cosim = cosim_command()
    with tempfile.TemporaryDirectory() as tmp:
        sweep = [
            *cosim,
            *SWEEP,
            "--out",
            f"{tmp}/sweep",
            "--cache",
            f"{tmp}/cache",
            "--fmu-dir",
            str(ROOT / "build" / "fmus"),
        ]
        fill = wall_time(sweep)
        commands = {"cosim --help": [*cosim, "--help"], "cached 4-run sweep": sweep}
        samples = {
            name: [wall_time(argv) for _ in range(repetitions)] for name, argv in commands.items()
        }
    print(f"{' '.join(cosim)}: {repetitions} fresh processes each (cache filled in {fill:.2f} s)")
    for name, times in samples.items():
        median, goal = statistics.median(times), GOALS[name]
        print(
            f"{name:20s} median {median:.3f} s (min {min(times):.3f}, max {max(times):.3f}); "
            f"goal {goal:g} s, ratio median/goal {median / goal:.2f}"
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 7)
