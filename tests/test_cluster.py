"""--scheduler: runs on dask.distributed (cosim.experiments.cluster), rows as a local run's.

The last tests start a real scheduler and two worker processes (``dask scheduler``,
``dask worker``) as subprocesses, in the clear on 127.0.0.1 and over TLS, and run
``cosim sweep --scheduler`` against them.
"""

from __future__ import annotations

import json
import os
import pickle
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from cosim.experiments.cluster import (
    TLS,
    DigestError,
    Shipped,
    ShippedRunner,
    parse_scheduler,
)
from cosim.experiments.pipeline import Execution, Plan, bound_runner, execute
from cosim.experiments.sweep import RunConfig, run_batch

ROOT = Path(__file__).resolve().parents[1]
FMU_DIR = ROOT / "build" / "fmus"
DASK = Path(sys.executable).with_name("dask")
COSIM = Path(sys.executable).with_name("cosim")
distributed = pytest.importorskip("distributed")


def same_rows(a: list[dict], b: list[dict]) -> bool:
    """Rows equal but for the wall time of each run."""
    strip = [{k: v for k, v in r.items() if k != "wall_time_s"} for r in (*a, *b)]
    return len(a) == len(b) and strip[: len(a)] == strip[len(a) :]


def read_rows(out: Path, name: str = "sweep") -> list[dict]:
    """The streamed rows (in the order the runs finished) in a fixed order."""
    rows = [json.loads(line) for line in (out / f"{name}-rows.jsonl").read_text().splitlines()]
    return sorted(rows, key=lambda r: (r["scenario"], r["controller"], r["Ts"]))


# -- the address --------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "workers", "address"),
    [
        ("local:3", 3, None),
        ("tcp://127.0.0.1:8786", None, "tcp://127.0.0.1:8786"),
        ("localhost:8786", None, "tcp://localhost:8786"),
        ("tls://cluster.example.org:8786", None, "tls://cluster.example.org:8786"),
        ("cluster.example.org:8786", None, "tls://cluster.example.org:8786"),
    ],
)
def test_scheduler_addresses(text, workers, address):
    s = parse_scheduler(text)
    assert (s.workers, s.address) == (workers, address)
    assert s.tls == (address is not None and address.startswith("tls://"))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("local:0", "N >= 1"),
        ("tcp://cluster.example.org:8786", "over TLS only"),
        ("ucx://cluster.example.org:8786", "unsupported protocol"),
    ],
)
def test_bad_scheduler_addresses_are_refused(text, message):
    with pytest.raises(ValueError, match=message):
        parse_scheduler(text)


def test_a_remote_scheduler_needs_a_ca_file(tmp_path):
    import dask

    with dask.config.set({"distributed.comm.tls.ca-file": None}):
        with pytest.raises(ValueError, match="--tls-ca-file"):
            TLS().security()
    with pytest.raises(ValueError, match="TLS file not found"):
        TLS(str(tmp_path / "missing.pem")).security()


def test_the_cli_refuses_plain_tcp_to_another_host_and_jobs_with_a_scheduler(tmp_path):
    from cosim.cli import main

    common = ["sweep", "--scenario", "example1", "--controller", "qp", "--ts", "0.02"]
    common += ["--stop-time", "0.5", "--quiet", "--out", str(tmp_path)]
    assert main([*common, "--scheduler", "tcp://192.0.2.1:8786"]) == 2
    assert main([*common, "--scheduler", "local:2", "--jobs", "2"]) == 2
    assert not (tmp_path / "sweep-rows.jsonl").exists()


def test_a_recording_plan_runs_on_no_remote_scheduler(tmp_path):
    plan = Plan("demo", [RunConfig.of("example1", controller="qp", Ts=0.02)], record=True)
    with pytest.raises(ValueError, match="local:N"):
        execute(plan, tmp_path, Execution(scheduler="tls://192.0.2.1:8786", tls=TLS()))


# -- what the workers receive -------------------------------------------------------------
def test_shipped_files_are_checked_against_their_digest(tmp_path):
    path = tmp_path / "a.fmu"
    path.write_bytes(b"some bytes")
    shipped = Shipped.read(path)
    written = shipped.materialize()
    assert written != path and written.read_bytes() == b"some bytes"
    assert written.parent.name == shipped.digest
    assert shipped.materialize() == written  # once per process
    forged = Shipped("b.fmu", b"other bytes", shipped.digest[::-1])
    with pytest.raises(DigestError, match="SHA-256"):
        forged.materialize()


def test_the_shipped_runner_gives_the_local_row_from_bytes_alone(fmus, tmp_path):
    from cosim.fmus import default_fmus

    local = default_fmus(FMU_DIR)
    copies = tmp_path / "fmus"
    copies.mkdir()
    copied = {k: shutil.copy(v, copies) for k, v in local.items()}
    scenario = tmp_path / "mine.toml"
    scenario.write_text((ROOT / "cosim" / "scenarios" / "example2.toml").read_text())
    configs = [
        RunConfig.of("example1", controller="qp", Ts=0.02, stop_time=1.0),
        RunConfig.of(str(scenario), controller="pmn", Ts=0.01, stop_time=1.0),
    ]
    shipped = pickle.dumps(ShippedRunner.of(copied, configs))
    assert len(shipped) > sum(p.stat().st_size for p in local.values())
    expected = [bound_runner(local)(c) for c in configs]
    shutil.rmtree(copies)  # the runner needs none of the files it was made from
    scenario.unlink()
    runner = pickle.loads(shipped)
    assert set(runner.digests) == {"controller", "plant", str(scenario)}
    rows = [runner(c) for c in configs]
    assert rows[1]["scenario"] == str(scenario)
    assert same_rows(rows, expected)


def test_a_run_timeout_also_stops_a_run_outside_the_main_thread():
    def forever(cfg):
        while True:
            time.sleep(0.001)

    out: list = []
    worker = threading.Thread(target=lambda: out.extend(run_batch(forever, [1, 2], 0.2)))
    started = time.perf_counter()
    worker.start()
    worker.join(10)
    assert not worker.is_alive() and time.perf_counter() - started < 5
    assert [e for _, e in out] == ["RunTimeout: run exceeded 0.2 s"] * 2


# -- a local cluster ----------------------------------------------------------------------
def test_a_sweep_on_a_local_cluster_gives_the_rows_of_a_local_run(fmus, tmp_path):
    scenario = tmp_path / "mine.toml"
    scenario.write_text((ROOT / "cosim" / "scenarios" / "example1.toml").read_text())
    configs = [
        RunConfig.of(sc, controller=ctl, Ts=0.02, stop_time=1.5)
        for sc in ("example2", str(scenario))
        for ctl in ("qp", "nominal")
    ]
    local = execute(Plan("sweep", configs), tmp_path / "local", Execution(FMU_DIR, jobs=1))
    how = Execution(FMU_DIR, scheduler="local:2", progress=False)
    try:
        remote = execute(Plan("sweep", configs[:3]), tmp_path / "dask", how)
        cluster = how._cluster
        listening = _listening_here()
        more = execute(Plan("sweep", configs), tmp_path / "dask", how)  # the same cluster
        assert how._cluster is cluster
    finally:
        how.close()
    assert how._cluster is None and cluster._client is None
    assert listening and all(ip == "127.0.0.1" for ip in listening)
    assert not remote["failed"] and remote["info"]["jobs"] == 2
    assert remote["info"]["scheduler"] == "local:2"
    assert more["info"]["cached"] == 3 and more["info"]["computed"] == 1
    assert same_rows(more["rows"], local["rows"])
    assert same_rows(read_rows(tmp_path / "dask"), read_rows(tmp_path / "local"))
    cached = Execution(FMU_DIR, scheduler="local:2", progress=False)
    again = execute(Plan("sweep", configs), tmp_path / "dask", cached)
    assert again["info"]["cached"] == 4 and again["info"]["jobs"] is None
    assert cached._cluster.workers_used is None  # all cached: no cluster started


def _listening_here() -> list[str]:
    """The addresses this process and its children (a local cluster's) listen on."""
    import psutil

    me = psutil.Process()
    conns = [c for q in (me, *me.children(recursive=True)) for c in q.net_connections("inet")]
    return [c.laddr.ip for c in conns if c.status == psutil.CONN_LISTEN]


def _group(pgid: int) -> list[str]:
    """The processes left in a process group."""
    return subprocess.run(["pgrep", "-g", str(pgid)], capture_output=True, text=True).stdout.split()


def test_sigint_stops_a_sweep_on_a_local_cluster_and_the_rerun_resumes(fmus, tmp_path):
    out = tmp_path / "sweep"
    command = [str(COSIM), "sweep", "--scenario", "example1", "--controller", "qp", "nominal"]
    command += ["pmn", "--ts", "0.002", "0.005", "--stop-time", "2"]
    command += ["--fmu-dir", str(FMU_DIR), "--out", str(out)]
    proc = subprocess.Popen(
        [*command, "--scheduler", "local:2"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 60.0
        while not list((out / "cache").glob("*.json")) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, "the sweep ended before it could be interrupted"
        os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C: to the workers too
        _, err = proc.communicate(timeout=30.0)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    err = err.decode()
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert err.strip().splitlines()[-1] == "cosim sweep: interrupted"
    deadline = time.monotonic() + 10.0  # multiprocessing's resource tracker ends last
    while _group(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _group(proc.pid), "the local cluster's processes outlived the command"
    # the same cache, whatever executes the runs: resumed by the local pool
    rerun = subprocess.run(
        [*command, "--jobs", "2"], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert rerun.returncode == 0, rerun.stderr
    assert re.search(r"6 runs \(([1-5]) cached\)", rerun.stdout), rerun.stdout


# -- a real scheduler and two workers -----------------------------------------------------
def _start(argv: list[str], log: Path) -> subprocess.Popen:
    with log.open("w") as f:
        return subprocess.Popen(
            argv, stdout=f, stderr=subprocess.STDOUT, start_new_session=True, cwd=log.parent
        )


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in reversed(procs):  # workers first, then the scheduler; each its own group
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in reversed(procs):
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)


def _listening(procs: list[subprocess.Popen]) -> list[str]:
    """The addresses the processes (and their children) listen on."""
    import psutil

    out = []
    for p in procs:
        parent = psutil.Process(p.pid)
        for q in [parent, *parent.children(recursive=True)]:
            conns = q.net_connections("inet")
            out += [c.laddr.ip for c in conns if c.status == psutil.CONN_LISTEN]
    return out


def _certificates(folder: Path) -> dict[str, Path]:
    """A CA and two certificates it signed (scheduler/workers, client), via openssl."""
    if shutil.which("openssl") is None:
        pytest.skip("needs openssl")

    def run(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=folder, check=True, capture_output=True)

    run(
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "ca.key",
        "-out",
        "ca.pem",
        "-days",
        "1",
        "-subj",
        "/CN=test-ca",
    )
    ext = folder / "leaf.ext"
    ext.write_text("basicConstraints=CA:FALSE\nsubjectAltName=IP:127.0.0.1,DNS:localhost\n")
    for name in ("node", "client"):
        run(
            "req",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-keyout",
            f"{name}.key",
            "-out",
            f"{name}.csr",
            "-subj",
            f"/CN={name}",
        )
        run(
            "x509",
            "-req",
            "-in",
            f"{name}.csr",
            "-CA",
            "ca.pem",
            "-CAkey",
            "ca.key",
            "-CAcreateserial",
            "-out",
            f"{name}.pem",
            "-days",
            "1",
            "-extfile",
            str(ext),
        )
    return {n: folder / n for n in ("ca.pem", "node.pem", "node.key", "client.pem", "client.key")}


@pytest.fixture(params=["tcp", "tls"])
def dask_cluster(request, tmp_path):
    """(scheduler address, the client's cosim options) of a scheduler and two workers."""
    if not DASK.exists():
        pytest.skip(f"needs the dask command next to {sys.executable}")
    folder = tmp_path / "cluster"
    folder.mkdir()
    tls: list[str] = []
    options: list[str] = []
    security = None
    if request.param == "tls":
        c = _certificates(folder)
        tls = ["--tls-ca-file", str(c["ca.pem"]), "--tls-cert", str(c["node.pem"])]
        tls += ["--tls-key", str(c["node.key"])]
        options = ["--tls-ca-file", str(c["ca.pem"]), "--tls-cert", str(c["client.pem"])]
        options += ["--tls-key", str(c["client.key"])]
        security = TLS(*options[1::2]).security()
    file = folder / "scheduler.json"
    procs = [
        _start(
            [
                str(DASK),
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--dashboard-address",  # its HTTP routes: else 0.0.0.0:8787
                "127.0.0.1:0",
                "--protocol",
                request.param,
                "--scheduler-file",
                str(file),
                *tls,
            ],
            folder / "scheduler.log",
        )  # fmt: skip
    ]
    try:
        deadline = time.monotonic() + 60
        while not (file.exists() and file.stat().st_size):
            assert procs[0].poll() is None, (folder / "scheduler.log").read_text()
            assert time.monotonic() < deadline, "the scheduler wrote no address"
            time.sleep(0.1)
        time.sleep(0.1)
        address = json.loads(file.read_text())["address"]
        assert address.startswith(f"{request.param}://127.0.0.1:")
        for i in range(2):
            worker = folder / f"worker{i}"
            worker.mkdir()
            procs.append(
                _start(
                    [
                        str(DASK),
                        "worker",
                        "--scheduler-file",
                        str(file),
                        "--nthreads",
                        "1",
                        "--host",
                        "127.0.0.1",
                        "--no-dashboard",
                        "--dashboard-address",  # its HTTP routes: else 0.0.0.0
                        "127.0.0.1:0",
                        "--name",
                        f"w{i}",
                        "--local-directory",
                        str(worker),
                        *tls,
                    ],
                    worker / "worker.log",
                )  # fmt: skip
            )
        with distributed.Client(address, security=security, timeout=60) as client:
            client.wait_for_workers(2, timeout=60)
        assert _listening(procs) and all(ip == "127.0.0.1" for ip in _listening(procs))
        yield address, options
    finally:
        _stop(procs)


def test_cosim_sweep_on_a_scheduler_and_two_workers_gives_the_local_rows(
    fmus, dask_cluster, tmp_path
):
    address, options = dask_cluster
    sweep = [str(COSIM), "sweep", "--scenario", "example1", "example2"]
    sweep += ["--controller", "qp", "nominal", "--ts", "0.01", "0.02", "--stop-time", "1"]
    sweep += ["--fmu-dir", str(FMU_DIR), "--quiet"]
    local = tmp_path / "local"
    remote = tmp_path / "remote"
    subprocess.run([*sweep, "--jobs", "1", "--out", str(local)], check=True, cwd=ROOT)
    done = subprocess.run(
        [*sweep, "--scheduler", address, *options, "--out", str(remote)],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    assert "8 runs (0 cached), 0 failed" in done.stdout
    rows = read_rows(remote)
    assert len(rows) == 8 and same_rows(rows, read_rows(local))
