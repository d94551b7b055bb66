"""Compile the C batch master (``batch_master.c``) into a shared library at first use.

It is compiled with the FMU loader it shares with the C host,
``fmi_runtime/host/fmu_loader.{c,h}`` (a C file of the runtime's folder, read by path: the
engine imports no other layer). The library is cached by the digest of its sources (and of
the compiler command) under
``build/native/<digest>/``; a changed source is a new library. It is compiled into a
temporary file and renamed into place, so concurrent workers (process pool, dask) that
compile at the same time never load a partial file.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import tempfile
from functools import cache
from pathlib import Path

import fmpy

SOURCE = Path(__file__).with_name("batch_master.c")
#: The FMU loader shared with the C host (``fmi_runtime/host/``): source and header folder.
LOADER_DIR = Path(__file__).resolve().parents[3] / "fmi_runtime" / "host"
LOADER = LOADER_DIR / "fmu_loader.c"
#: Where the compiled libraries are cached (one folder per source digest).
BUILD_DIR = Path(__file__).resolve().parents[3] / "build" / "native"
#: The FMI 2 headers fmpy ships.
INCLUDE = Path(fmpy.__file__).parent / "c-code"
FLAGS = ("-O2", "-shared", "-fPIC", "-Wall", "-Wextra", "-Werror")


class NativeBuildError(RuntimeError):
    """The C batch master could not be compiled (the message holds gcc's output)."""


def _command(output: Path) -> list[str]:
    sources = [str(SOURCE), str(LOADER)]
    return ["gcc", *FLAGS, f"-I{INCLUDE}", f"-I{LOADER_DIR}", "-o", str(output), *sources, "-ldl"]


def digest() -> str:
    """SHA-256 (first 16 hex digits) of the sources, the headers used and the flags."""
    sha = hashlib.sha256(SOURCE.read_bytes())
    sha.update(LOADER.read_bytes())
    sha.update(LOADER.with_suffix(".h").read_bytes())
    sha.update((INCLUDE / "fmi2FunctionTypes.h").read_bytes())
    sha.update(" ".join(FLAGS).encode())
    return sha.hexdigest()[:16]


@cache
def library(build_dir: Path = BUILD_DIR) -> Path:
    """The compiled library for the current source, compiled if missing.

    Raises
    ------
    NativeBuildError
        If gcc is missing or the compilation fails.
    """
    target = Path(build_dir) / digest() / "libbatch_master.so"
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".libbatch_master.", suffix=".so")
    os.close(fd)
    try:
        done = subprocess.run(_command(Path(tmp)), capture_output=True, text=True, check=False)
    except FileNotFoundError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise NativeBuildError(f"the native engine needs gcc: {exc}") from exc
    if done.returncode != 0:
        Path(tmp).unlink(missing_ok=True)
        raise NativeBuildError(f"cannot compile {SOURCE} with {LOADER}:\n{done.stderr.strip()}")
    os.replace(tmp, target)
    return target
