"""Results stream to disk as the run goes, in bounded memory (issue 22, item 2): the
blocks of both masters, result.csv written as the run goes, the streamed metrics, a long
run that is interrupted or fails keeping what it computed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from cosim.cli import main
from cosim.engine.master import CHUNK_ROWS, Timing, cosimulate
from cosim.engine.native import NativeMaster
from cosim.engine.results import CsvStream, write_csv
from cosim.experiments import metrics
from cosim.experiments.native_run import RECORDED
from cosim.experiments.run import (
    RunStream,
    controller_values,
    plant_values,
    run_scenario,
    timing,
)
from cosim.experiments.scenarios import load_scenario
from cosim.experiments.stopping import stop_rule
from fmu_controller.vocabulary import CONTROL_NAMES, STATE_NAMES

ROOT = Path(__file__).resolve().parents[1]
FMU_DIR = ROOT / "build" / "fmus"


def _values(sc):
    return {"controller_values": controller_values(sc), "plant_values": plant_values(sc)}


@pytest.mark.parametrize("latency", [0, 3])
@pytest.mark.parametrize("chunk", [1, 7, 250])
def test_blocks_are_the_in_memory_result(fmus, latency, chunk):
    """Any block size, with the latency FIFO carried over the blocks: the same rows."""
    sc = load_scenario("example2").replace(
        stop_time=1.0, Ts=0.01, delay_samples=1, plant_steps_per_sample=4, latency_steps=latency
    )
    ctl, plt, g = fmus["SafetyController"], fmus["ForceUnicycle"], timing(sc)
    whole = cosimulate(ctl, plt, g, **_values(sc))
    blocks: list[np.ndarray] = []
    streamed = cosimulate(ctl, plt, g, sink=blocks.append, chunk_rows=chunk, **_values(sc))
    assert len(streamed) == 0 and streamed.info["rows"] == len(whole) == 401
    assert max(len(b) for b in blocks) == min(chunk, 401)
    assert np.concatenate(blocks).tobytes() == whole.data.tobytes()
    native_blocks: list[np.ndarray] = []
    with NativeMaster(ctl, plt, RECORDED) as m:
        native = m.run(g, **_values(sc))
        m.run(g, sink=native_blocks.append, chunk_rows=chunk, **_values(sc))
    assert np.concatenate(native_blocks).tobytes() == native.data.tobytes()
    for name in native.data.dtype.names:
        assert np.array_equal(native[name], whole[name]), name


@pytest.mark.parametrize("chunk", [7, 1 << 16])
def test_a_clocked_controller_ticks_on_the_points_whatever_the_blocks(fmus, chunk):
    """The buffers' rows are not the communication points (latency FIFO, blocks): the
    clocked FMI 3 controller still ticks at every K-th point, as the plain one samples."""
    sc = load_scenario("example2").replace(
        controller="qp", Ts=0.01, plant_steps_per_sample=4, latency_steps=3, stop_time=1.0
    )

    def run(controller):
        return cosimulate(
            fmus[controller], fmus["ForceUnicycle"], timing(sc), chunk_rows=chunk, **_values(sc)
        )

    plain, clocked = run("fmi3/SafetyController"), run("fmi3/SafetyControllerClocked")
    for name in ("plant.x", "plant.u1", "controller.u1", "controller.h"):
        assert np.array_equal(plain[name], clocked[name]), name


def test_the_stream_equals_the_in_memory_result(fmus, tmp_path):
    """A normal run of ``cosim run`` (streamed) against the in-memory path: the same
    result.csv byte for byte, the same summary."""
    sc = load_scenario("example1").replace(controller="qp", Ts=0.01, stop_time=3.0)
    in_memory = run_scenario(sc)
    path = write_csv(tmp_path / "memory.csv", in_memory.cosim.data)
    streamed = run_scenario(sc, out_dir=tmp_path / "run")
    assert streamed.streamed == tmp_path / "run" / "result.csv"
    assert streamed.streamed.read_bytes() == path.read_bytes()
    assert streamed.whole and streamed.cosim.data.tobytes() == in_memory.cosim.data.tobytes()
    for key in metrics.SUMMARY_KEYS:
        assert streamed.summary[key] == in_memory.summary[key], key
    # past the rows kept in memory, the metrics come from the stream: the same numbers
    stream = RunStream(tmp_path / "small", sc, keep_rows=100)
    cosimulate(
        fmus["SafetyController"],
        fmus["ForceUnicycle"],
        timing(sc),
        sink=stream,
        chunk_rows=64,
        **_values(sc),
    )
    assert len(stream.close(in_memory.cosim.data.dtype)) == 0
    assert stream.metrics() == {k: in_memory.summary[k] for k in metrics.SUMMARY_KEYS}
    assert (tmp_path / "small" / "result.csv").read_bytes() == path.read_bytes()


def test_csv_stream_writes_what_write_csv_writes(tmp_path):
    dtype = np.dtype([("time", float), ("a.i", np.int32), ("a.b", bool), ("a.x", float)])
    data = np.zeros(10, dtype)
    data["time"], data["a.i"], data["a.b"] = np.arange(10) * 0.1, np.arange(10), np.arange(10) % 2
    data["a.x"] = np.linspace(-1, 1, 10) / 3
    stream = CsvStream(tmp_path / "s.csv")
    for block in (data[:3], data[3:3], data[3:]):
        stream(block)
    stream.close()
    assert stream.rows == 10
    assert (tmp_path / "s.csv").read_bytes() == write_csv(tmp_path / "w.csv", data).read_bytes()
    empty = CsvStream(tmp_path / "e.csv").close(dtype)
    assert empty.read_bytes() == write_csv(tmp_path / "we.csv", data[:0]).read_bytes()


@pytest.mark.parametrize(
    ("example", "changes"),
    [
        ("example1", {"controller": "nominal", "Ts": 0.01}),  # parks at 4.99 s
        ("example2", {"controller": "qp", "Ts": 0.02, "delay_samples": 1}),  # violates
        ("blocked", {"controller": "qp", "Ts": 0.01}),  # stuck in front of the ellipse
        ("example2", {"controller": "nominal", "Ts": 0.1, "delay_samples": 2}),  # fails
    ],
)
def test_streamed_metrics_equal_summarize(fmus, example, changes):
    sc = load_scenario(example).replace(**changes)
    run = run_scenario(sc)
    t, s, u = run.t, run.states, run.u
    h = sc.params.h(s[:, 0], s[:, 1])
    want = metrics.summarize(t, s, u, h=h)
    assert want == {k: run.summary[k] for k in metrics.SUMMARY_KEYS}
    rng = np.random.default_rng(len(t))
    for _ in range(3):
        cuts = np.sort(rng.choice(np.arange(1, len(t)), size=min(20, len(t) - 1), replace=False))
        stream = metrics.SummaryStream()
        for a, b in zip([0, *cuts], [*cuts, len(t)], strict=True):
            stream.update(t[a:b], s[a:b], u[a:b], h[a:b])
        assert stream.summary() == want
    if example == "blocked":
        assert want["stuck"]
    if example == "example1":
        assert want["parked"] and want["t_park"] is not None


def test_no_result_is_allocated_for_the_whole_grid(fmus):
    """A stop time of 1e9 s (1e12 points): both masters start, and a stop rule ends the
    run; nothing the size of the grid is allocated."""
    sc = load_scenario("example2").replace(
        controller="nominal", Ts=0.1, delay_samples=2, plant_steps_per_sample=100, stop_time=1e9
    )
    g = timing(sc)
    assert g.n_steps == 10**12
    rule = stop_rule(sc, ["divergence"])
    ctl, plt = fmus["SafetyController"], fmus["ForceUnicycle"]
    fmpy = cosimulate(ctl, plt, g, stop=rule, **_values(sc))
    with NativeMaster(ctl, plt, RECORDED) as m:
        native = m.run(g, stop=rule, **_values(sc))
    assert fmpy.stopped == native.stopped == "diverged" and len(fmpy) == len(native) == 1667


def _wait_for_block(path: Path, proc: subprocess.Popen, timeout: float = 300.0) -> None:
    """Until ``path`` holds a first block of rows (more than its header)."""
    start = time.monotonic()
    while time.monotonic() - start < timeout:
        if proc.poll() is not None:
            raise AssertionError(f"cosim run ended early: {proc.communicate()}")
        if path.is_file() and path.stat().st_size > 100_000:
            return
        time.sleep(0.2)
    raise AssertionError(f"{path} got no rows in {timeout} s")


def test_an_interrupted_long_run_keeps_its_result_on_disk(fmus, tmp_path):
    """``cosim run --stop-time 1e9``: result.csv grows as the run goes; Ctrl-C leaves the
    rows computed and a summary.json with complete: false."""
    out = tmp_path / "long"
    command = [
        sys.executable, "-c", "import sys; from cosim.cli import main; sys.exit(main())",
        "run", "--scenario", "example1", "--controller", "qp",
        "--ts", "0.01", "--stop-time", "1e9", "--fmu-dir", str(FMU_DIR), "--no-figures",
        "--out", str(out),
    ]  # fmt: skip
    proc = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        env=os.environ | {"PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    try:
        _wait_for_block(out / "result.csv", proc)
        placeholder = json.loads((out / "summary.json").read_text())
        assert placeholder["complete"] is False and "not finished" in placeholder["error"]
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted at t = " in err and "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["error"] == "interrupted"
    data = read_csv(out / "result.csv")
    assert len(data) == summary["steps"] + 1 >= CHUNK_ROWS
    assert data["time"][-1] == pytest.approx(summary["stop_time"])
    # what is on disk is the run: its start equals a short run's
    short = run_scenario(load_scenario("example1").replace(controller="qp", Ts=0.01))
    for name in ("plant.x", "plant.omega", "controller.u1"):
        assert np.array_equal(data[name][: len(short.cosim)], short.cosim[name])
    s = np.column_stack([data[f"plant.{n}"] for n in STATE_NAMES])
    assert summary["min_h"] == float(np.min(load_scenario("example1").params.h(s[:, 0], s[:, 1])))
    assert summary["max_abs_u1"] == float(
        np.max(np.abs(np.column_stack([data[f"plant.{n}"] for n in CONTROL_NAMES])[:, 0]))
    )


def test_a_long_run_that_fails_keeps_what_it_computed(fmus, tmp_path, capsys):
    """No allocation for 1e9 s: the unstable 2 Hz loop fails in the plant, and result.csv
    holds every point before the error."""
    out = tmp_path / "failed"
    options = "--scenario example1 --controller nominal --ts 0.5 --stop-time 1e9 --no-figures"
    code = main(["run", *options.split(), "--fmu-dir", str(FMU_DIR), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1 and "simulation failed" in err and "internal steps" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and "integratorMaxSteps" in summary["error"]
    data = read_csv(out / "result.csv")
    assert len(data) == summary["steps"] + 1 >= 2


def test_timing_grid_of_a_block():
    g = Timing(1e9, 1e-3)
    assert g.n_steps == 10**12
    block = g.grid(10**12 + 1, 10**12 - 2)
    assert block.tolist() == [g.time(n) for n in range(10**12 - 2, 10**12 + 1)]
    assert np.array_equal(Timing(2.0, 0.01).grid(50, 10), Timing(2.0, 0.01).grid()[10:50])
