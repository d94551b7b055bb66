"""Runs on a dask.distributed cluster: ``--scheduler local:N`` or a scheduler's address.

:func:`parse_scheduler` reads the address of ``--scheduler``:

- ``local:N`` (``local``: one worker per core) starts a local cluster of N worker processes
  with one thread each, the scheduler and the workers listening on 127.0.0.1 only, no
  dashboard;
- ``tls://HOST:PORT`` (or ``HOST:PORT``) is a running scheduler, reached over TLS with the
  credentials of :class:`TLS` (``--tls-ca-file``, ``--tls-cert``, ``--tls-key``) or, when
  none is given, dask's configuration (``distributed.comm.tls.ca-file``,
  ``distributed.comm.tls.client.cert``, ``.key``); without a CA file it is refused;
- ``tcp://127.0.0.1:PORT`` or ``tcp://localhost:PORT`` is a scheduler on this machine,
  reached in the clear; ``tcp://`` to any other host is refused.

:class:`ClusterExecutor` is the ``concurrent.futures.Executor`` the pipeline
(``cosim.experiments.pipeline.execute``) runs the batches on: it starts the local cluster or
connects at its first task (a fully cached study starts nothing) and closes them on
``shutdown`` or at the end of the process. Its ``max_workers`` is the cluster's worker
threads.

The workers need the package installed and nothing else: no shared file system, no built
FMU. :class:`ShippedRunner` is the run function; it carries the FMUs and the scenario files
of the runs as bytes with their SHA-256 (:class:`Shipped`). In each worker process the files
are written once into a private temporary directory, keyed by their digest, and checked
against it before the first run uses them; a file whose bytes do not match its digest fails
the runs with :class:`DigestError`. Then ``cosim.experiments.sweep.run_one`` runs as in a
local pool, so the rows are those of a local run. The FMUs' binaries are the ones built here:
the workers must run the same platform (e.g. linux64), and ``--engine native`` compiles its C
master on each worker (gcc).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping
from concurrent.futures import Executor, Future
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from cosim.experiments.sweep import RunConfig

#: Hosts whose scheduler may be reached without TLS (this machine).
LOOPBACK = ("127.0.0.1", "localhost", "::1", "[::1]")
#: Seconds to wait for a remote scheduler to answer, and for the client and a local
#: cluster to close.
CONNECT_TIMEOUT = 30.0
CLOSE_TIMEOUT = 10.0
#: dask settings of the local cluster's workers: no 10 ms stack sampler, slower ticks and
#: monitors. Their threads take the GIL from the run's thread (fmpy's master is Python);
#: runs took about 7 % longer with dask's defaults (0.170 s against 0.158 s, docs/cluster.md).
QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.tick.limit": "30s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
}


class DigestError(ValueError):
    """A shipped file's bytes do not match the SHA-256 it was shipped with."""


@dataclass(frozen=True)
class TLS:
    """The TLS credentials of the client: PEM files (None: from dask's configuration)."""

    ca_file: str | None = None
    cert: str | None = None
    key: str | None = None

    def security(self):
        """The ``distributed.Security`` of the client (encryption required)."""
        from distributed.security import Security

        given = {
            "tls_ca_file": self.ca_file,
            "tls_client_cert": self.cert,
            "tls_client_key": self.key,
        }
        given = {k: v for k, v in given.items() if v is not None}
        for path in given.values():
            if not Path(path).is_file():
                raise ValueError(f"TLS file not found: {path}")
        security = Security(require_encryption=True, **given)
        if security.tls_ca_file is None:
            raise ValueError(
                "a remote scheduler is reached over TLS: give --tls-ca-file (and --tls-cert, "
                "--tls-key if the scheduler asks for a client certificate) or set "
                "distributed.comm.tls.ca-file in the dask configuration"
            )
        return security


@dataclass(frozen=True)
class Scheduler:
    """Where the runs execute: ``workers`` local processes, or the scheduler at
    ``address`` (``tls`` True: over TLS)."""

    text: str
    workers: int | None = None
    address: str | None = None
    tls: bool = False

    @property
    def local(self) -> bool:
        """A local cluster started for the runs (``local:N``)."""
        return self.address is None


def parse_scheduler(text: str) -> Scheduler:
    """The scheduler of ``--scheduler`` (module docstring); ValueError naming the problem."""
    text = text.strip()
    if text == "local" or text.startswith("local:"):
        count = text.partition(":")[2] or str(os.cpu_count() or 1)
        if not count.isdigit() or int(count) < 1:
            raise ValueError(f"--scheduler local:N needs a worker count N >= 1, got {text!r}")
        return Scheduler(text, workers=int(count))
    protocol, sep, rest = text.rpartition("://")
    if not sep:
        protocol, rest = "", text
    elif not protocol:
        raise ValueError(f"--scheduler: no protocol before :// in {text!r}")
    host = _host(rest)
    if not host:
        raise ValueError(f"--scheduler: no host in {text!r} (tls://HOST:PORT or local:N)")
    if protocol == "tls" or (protocol == "" and host not in LOOPBACK):
        return Scheduler(text, address=f"tls://{rest}", tls=True)
    if protocol in ("tcp", "") and host in LOOPBACK:
        return Scheduler(text, address=f"tcp://{rest}")
    if protocol == "tcp":
        raise ValueError(
            f"--scheduler {text}: a scheduler on another machine is reached over TLS only "
            f"(tls://{rest} with --tls-ca-file, --tls-cert, --tls-key); tcp:// only to "
            "127.0.0.1 or localhost"
        )
    raise ValueError(f"--scheduler {text}: unsupported protocol {protocol!r} (tls, tcp, local)")


def _host(rest: str) -> str:
    """The host of ``HOST:PORT``, ``HOST``, ``[IPv6]:PORT``."""
    if rest.startswith("["):
        return rest[: rest.find("]") + 1]
    return rest.split(":", 1)[0]


@contextmanager
def _interrupt_ignored() -> Iterator[None]:
    """SIGINT ignored meanwhile (in the main thread; processes started now inherit it)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextmanager
def _quiet(cancelling: bool) -> Iterator[None]:
    """When cancelling runs in flight (Ctrl-C), the errors of results arriving as the
    connections close are not logged (``tornado.application``, ``distributed``)."""
    import logging

    loggers = [logging.getLogger(n) for n in ("tornado.application", "distributed")]
    levels = [lg.level for lg in loggers]
    if cancelling:
        for lg in loggers:
            lg.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)


def require_distributed() -> None:
    """ValueError naming the extra to install if dask.distributed is missing."""
    from importlib.util import find_spec

    if find_spec("distributed") is None:
        raise ValueError(
            "--scheduler needs dask.distributed: pip install 'safecosim[cluster]' (on the "
            "workers too)"
        )


class ClusterExecutor(Executor):
    """A ``concurrent.futures.Executor`` on a dask.distributed cluster, started (local:N)
    or connected to at the first task or ``max_workers``, closed by ``shutdown``."""

    def __init__(self, scheduler: Scheduler | str, tls: TLS | None = None):
        self.scheduler = parse_scheduler(scheduler) if isinstance(scheduler, str) else scheduler
        self.tls = tls or TLS()
        self._cluster: Any = None
        self._client: Any = None
        self._executor: Executor | None = None
        self._workers: int | None = None
        require_distributed()
        if self.scheduler.tls:
            self.tls.security()  # the credentials are checked before anything runs

    def _start(self) -> Executor:
        if self._executor is not None:
            return self._executor
        import atexit
        import logging

        import dask
        import distributed

        atexit.register(self.shutdown)  # unless shut down before (idempotent)

        if self.scheduler.local:
            # the workers inherit SIG_IGN (Ctrl-C is this process's) and get the settings
            with _interrupt_ignored(), dask.config.set(QUIET_WORKERS):
                self._cluster = distributed.LocalCluster(
                    n_workers=self.scheduler.workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    scheduler_port=0,
                    dashboard_address=None,
                    worker_dashboard_address=None,
                    # no dashboard; the scheduler's HTTP routes (health, metrics) on a free port
                    scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                    silence_logs=logging.ERROR,  # not the cancelled tasks of a Ctrl-C
                )
            self._client = distributed.Client(self._cluster, set_as_default=False)
        else:
            security = self.tls.security() if self.scheduler.tls else None
            self._client = distributed.Client(
                self.scheduler.address,
                security=security,
                timeout=CONNECT_TIMEOUT,
                set_as_default=False,
            )
        self._executor = self._client.get_executor(pure=False)
        return self._executor

    @property
    def max_workers(self) -> int:
        """The cluster's worker threads (at least 1: tasks wait for a worker)."""
        self._start()
        self._workers = max(1, sum(self._client.nthreads().values()))
        return self._workers

    @property
    def workers_used(self) -> int | None:
        """``max_workers`` when it was last asked for (None: the cluster never started)."""
        return self._workers

    def submit(self, fn: Callable, /, *args: Any, **kwargs: Any) -> Future:
        return self._start().submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Close the client and the local cluster (a later task starts them again)."""
        import atexit

        atexit.unregister(self.shutdown)
        executor, client, cluster = self._executor, self._client, self._cluster
        self._executor = self._client = self._cluster = None
        with _quiet(not wait or cancel_futures):
            if executor is not None:
                executor.shutdown(wait=wait and not cancel_futures)
            if client is not None:
                client.close(timeout=CLOSE_TIMEOUT)
            if cluster is not None:
                cluster.close(timeout=CLOSE_TIMEOUT)


# -- what the workers receive -------------------------------------------------------------
#: The files this process wrote, by digest, and the directory holding them.
_WRITTEN: dict[str, Path] = {}
_FOLDER: list[tempfile.TemporaryDirectory] = []


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@dataclass(frozen=True)
class Shipped:
    """A file carried to the workers: its name, its bytes and their SHA-256."""

    name: str
    data: bytes
    digest: str

    @classmethod
    def read(cls, path: str | os.PathLike) -> Shipped:
        data = Path(path).read_bytes()
        return cls(Path(path).name, data, sha256(data))

    def __repr__(self) -> str:  # not the bytes
        return f"Shipped({self.name!r}, {len(self.data)} bytes, sha256 {self.digest[:12]})"

    def materialize(self) -> Path:
        """The file in this process's temporary directory, written and checked once."""
        path = _WRITTEN.get(self.digest)
        if path is not None:
            return path
        if sha256(self.data) != self.digest:
            raise DigestError(
                f"{self.name}: the received bytes have SHA-256 {sha256(self.data)}, "
                f"not {self.digest}"
            )
        if not _FOLDER:  # private (0700), removed when the process exits
            _FOLDER.append(tempfile.TemporaryDirectory(prefix="safecosim-shipped-"))
        folder = Path(_FOLDER[0].name) / self.digest
        folder.mkdir(exist_ok=True)
        path = folder / self.name
        path.write_bytes(self.data)
        if sha256(path.read_bytes()) != self.digest:
            raise DigestError(f"{path}: the written file does not match SHA-256 {self.digest}")
        _WRITTEN[self.digest] = path
        return path


def is_scenario_file(name: str) -> bool:
    """Whether a run's scenario is a file (as ``load_scenario`` decides), not a shipped name."""
    path = Path(name)
    return path.suffix == ".toml" or path.exists()


@dataclass(frozen=True)
class ShippedRunner:
    """``run_one`` on a worker that has nothing but the package: the FMUs ``{name:
    Shipped}`` and the runs' scenario files ``{as the runs name them: Shipped}`` are
    materialized (:meth:`Shipped.materialize`) before the run; the row names the scenario
    as the run does. Picklable."""

    fmus: tuple[tuple[str, Shipped], ...]
    scenarios: tuple[tuple[str, Shipped], ...] = ()
    record_dir: str | None = None

    @classmethod
    def of(
        cls,
        fmus: Mapping[str, str | os.PathLike],
        configs: Iterable[RunConfig] = (),
        record_dir: str | os.PathLike | None = None,
    ) -> ShippedRunner:
        """The runner of these FMU files and of the scenario files the runs read."""
        files = sorted({c.scenario for c in configs if is_scenario_file(c.scenario)})
        return cls(
            tuple((k, Shipped.read(v)) for k, v in sorted(fmus.items())),
            tuple((name, Shipped.read(name)) for name in files),
            None if record_dir is None else str(record_dir),
        )

    @property
    def digests(self) -> dict[str, str]:
        """SHA-256 of every shipped file, by FMU name or scenario."""
        return {k: f.digest for k, f in (*self.fmus, *self.scenarios)}

    def __call__(self, config: RunConfig) -> dict[str, Any]:
        from cosim.experiments.sweep import run_one

        fmus = {k: str(f.materialize()) for k, f in self.fmus}
        scenario = dict(self.scenarios).get(config.scenario)
        local = (
            config if scenario is None else replace(config, scenario=str(scenario.materialize()))
        )
        row = run_one(local, fmus=fmus, record_dir=self.record_dir)
        row["scenario"] = config.scenario
        return row
