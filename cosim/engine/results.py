"""Recorded co-simulation results: in memory, as CSV, and atomic file writes.

A :class:`CosimResult` holds every recorded variable of both FMUs on the communication
grid as one numpy structured array: the first field is ``time``, the others are named
``<participant>.<variable>`` (``controller.u1``, ``plant.x``, ...) with the FMU's type
(Real: float64, Integer: int32, Boolean: bool).

CSV format (``write_csv``, read back with :func:`fmpy.util.read_csv`): one header line of
double-quoted column names, the same as the fields of the structured array, then one
line per communication point, values separated by commas; Reals are written with 17
significant digits (``%.17g``, exact round trip), Integers as integers, Booleans as 0/1.

Every file is written atomically (:func:`atomic_writer`): into a temporary file in the
target directory, then renamed over the target with ``os.replace``, so a reader sees the
old file or the complete new one, never a partial file. The file gets the mode of a newly
created one (0666 less the umask: 0644 under the usual umask 022), not mkstemp's 0600.
"""

from __future__ import annotations

import io
import json
import os
import signal
import tempfile
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

TIME = "time"
#: Receives the rows of a run block by block, as they are recorded (structured arrays).
Sink = Callable[[np.ndarray], None]


@dataclass
class CosimResult:
    """Every recorded variable of a co-simulation on the communication grid.

    Attributes
    ----------
    data : ndarray
        Structured array, one row per communication point t_n; fields ``time`` then
        ``<participant>.<variable>``.
    complete : bool
        True if the run reached its stop time. False if it ended early: on an error
        (``error``; ``data`` holds the points recorded before it), an interruption, or a
        stop rule (``stopped``).
    error : str or None
        The error message of a run that failed (``"interrupted"`` after Ctrl-C).
    info : dict
        Run configuration and timing (JSON-serializable): step_size, sample_period,
        steps_per_sample, latency_steps, steps, rows, wall_time_s, participants, ...
    stopped : str or None
        The reason of the stop rule's condition that ended the run
        (``cosim.engine.stop``), None if none did.
    """

    data: np.ndarray
    complete: bool = True
    error: str | None = None
    info: dict[str, Any] = field(default_factory=dict)
    stopped: str | None = None

    @property
    def names(self) -> tuple[str, ...]:
        """Column names, ``time`` first."""
        return tuple(self.data.dtype.names)

    @property
    def t(self) -> np.ndarray:
        return self.data[TIME]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    def __len__(self) -> int:
        return len(self.data)

    def columns(self, prefix: str, names: Sequence[str]) -> np.ndarray:
        """Columns ``<prefix>.<name>`` stacked as a float array of shape (n, len(names))."""
        return np.column_stack([self.data[f"{prefix}.{n}"].astype(float) for n in names])

    def as_dict(self) -> dict[str, np.ndarray]:
        """``{column name: array}``."""
        return {name: self.data[name] for name in self.names}

    def write_csv(self, path: str | os.PathLike) -> Path:
        """Write ``data`` as CSV (module docstring), atomically."""
        return write_csv(path, self.data)


def structured(columns: Mapping[str, np.ndarray]) -> np.ndarray:
    """A structured array from ``{name: 1-d array}`` (all of one length), in dict order."""
    arrays = list(columns.values())
    n = len(arrays[0]) if arrays else 0
    dtype = np.dtype([(name, np.asarray(a).dtype) for name, a in columns.items()])
    out = np.empty(n, dtype=dtype)
    for name, a in columns.items():
        out[name] = a
    return out


@contextmanager
def deferred_interrupt() -> Iterator[None]:
    """Hold a Ctrl-C back until the block ends, then raise it: a sink gets a block whole
    (its file, its memory and its metrics agree) or not at all. Only in the main thread and
    under Python's own SIGINT handler (a process that ignores SIGINT is left alone)."""
    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    ):
        yield
        return
    received: list[int] = []
    old = signal.signal(signal.SIGINT, lambda signum, _frame: received.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if received:
        raise KeyboardInterrupt


def concatenate(blocks: Sequence[np.ndarray]) -> np.ndarray:
    """Blocks of rows of one structured dtype as one array (the only block itself)."""
    return blocks[0] if len(blocks) == 1 else np.concatenate(blocks)


def _format(dtype: np.dtype) -> str:
    if dtype.kind == "f":
        return "%.17g"
    return "%d"


def write_csv(path: str | os.PathLike, data: np.ndarray) -> Path:
    """Write a structured array as CSV readable by ``fmpy.util.read_csv``, atomically.

    Parameters
    ----------
    path : path-like
    data : ndarray
        Structured array with scalar fields (``time`` first by convention).

    Returns
    -------
    Path
        The written file.
    """
    names = data.dtype.names
    header = ",".join(f'"{n}"' for n in names)
    fmt = ",".join(_format(data.dtype[n]) for n in names)
    with atomic_writer(path) as f:
        f.write(header + "\n")
        f.write(csv_lines(data, fmt))
    return Path(path)


def csv_lines(data: np.ndarray, fmt: str) -> str:
    """The lines of ``data``'s rows (``numpy.savetxt`` with ``fmt``, the rows as floats):
    the text of :func:`write_csv` and of :class:`CsvStream` after the header."""
    if not len(data):
        return ""
    matrix = np.column_stack([data[n].astype(float) for n in data.dtype.names])
    text = io.StringIO()
    np.savetxt(text, matrix, fmt=fmt, delimiter=",")
    return text.getvalue()


class CsvStream:
    """``result.csv`` written as the run goes: a :data:`Sink` appending every block of rows
    (the format of :func:`write_csv`, byte for byte the same file for the same rows).

    The file is written in place, not atomically: the header with the first block, then
    each block, flushed to the operating system, so a run that fails or is killed late
    leaves the rows it recorded. ``close`` ends it (with the header only, if no row came).
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rows = 0
        self._file: IO[str] | None = None
        self._fmt = ""

    def __call__(self, block: np.ndarray) -> None:
        if self._file is None:
            self._open(block.dtype)
        assert self._file is not None
        if len(block):
            self._file.write(csv_lines(block, self._fmt))  # one write: all of a block or none
            self._file.flush()
            self.rows += len(block)

    def _open(self, dtype: np.dtype) -> None:
        names = dtype.names
        self._fmt = ",".join(_format(dtype[n]) for n in names)
        self._file = open(self.path, "w", encoding="utf-8")  # noqa: SIM115 - closed in close
        self._file.write(",".join(f'"{n}"' for n in names) + "\n")
        self._file.flush()

    def close(self, dtype: np.dtype | None = None) -> Path:
        """Close the file (opened with ``dtype``'s header if no block came)."""
        if self._file is None and dtype is not None:
            self._open(dtype)
        if self._file is not None:
            self._file.close()
            self._file = None
        return self.path


def read_csv(path: str | os.PathLike) -> np.ndarray:
    """Read a result CSV with fmpy (every column as float64)."""
    from fmpy.util import read_csv as _fmpy_read_csv  # fmpy takes ~0.1 s to import

    return _fmpy_read_csv(str(path))


@contextmanager
def atomic_writer(path: str | os.PathLike, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file next to ``path``; on success rename it over ``path``.

    On an exception the temporary file is removed and ``path`` is left untouched. The
    file's mode honours the umask (0o666 & ~umask), as ``open`` would create it.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as f:
            yield f
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    """The process's umask (read by setting it and restoring it at once)."""
    old = os.umask(0)
    os.umask(old)
    return old


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented JSON (NaN and inf as null), atomically."""
    text = json.dumps(_jsonable(obj), indent=2, allow_nan=False) + "\n"
    with atomic_writer(path) as f:
        f.write(text)
    return Path(path)


def _jsonable(obj: Any) -> Any:
    """Plain JSON values: numpy scalars to Python, non-finite floats to None, paths to str."""
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        value = float(obj)
        return value if np.isfinite(value) else None
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return obj
