"""Ctrl-C: ``cosim`` exits 130 with one line, at once; an interrupted sweep resumes."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosim.cli import main

ROOT = Path(__file__).resolve().parents[1]
COSIM = Path(sys.executable).parent / "cosim"


def test_keyboard_interrupt_in_a_command_is_one_line_and_130(monkeypatch, capsys):
    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr("cosim.commands.build._cmd_architecture", interrupted)
    assert main(["architecture"]) == 130
    assert capsys.readouterr().err == "cosim architecture: interrupted\n"


@pytest.mark.usefixtures("fmus")
def test_sigint_stops_a_sweep_within_2_s_and_the_rerun_resumes(tmp_path):
    out = tmp_path / "sweep"
    command = [str(COSIM), "sweep", "--scenario", "example1", "--controller", "qp", "nominal"]
    command += ["pmn", "--ts", "0.001", "0.002", "--stop-time", "8", "--jobs", "2"]
    command += ["--out", str(out)]
    proc = subprocess.Popen(
        command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
    )
    deadline = time.monotonic() + 60.0
    while not list((out / "cache").glob("*.json")) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep ended before it could be interrupted"
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C: to the workers too
    sent = time.monotonic()
    _, err = proc.communicate(timeout=10.0)
    assert time.monotonic() - sent < 2.0
    err = err.decode()
    assert proc.returncode == 130 and "Traceback" not in err
    assert err.strip().splitlines()[-1] == "cosim sweep: interrupted"
    rerun = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    cached = int(re.search(r"6 runs \((\d+) cached\)", rerun.stdout).group(1))
    assert 0 < cached < 6
