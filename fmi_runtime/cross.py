"""Binaries for other platforms: an FMU's own ``sources/`` cross-compiled with zig's C compiler.

``cosim build --platforms all`` (``fmi_runtime.build.build_fmu(..., platforms=ALL)``) adds to
the gcc build of ``binaries/linux64`` (FMI 3: ``x86_64-linux``) one binary per platform,
compiled by ``zig cc`` (PyPI ``ziglang``, run as ``python -m ziglang``) from the very files
the FMU ships in ``sources/``, with the definitions of its ``config.h``:

============== ============================== ============================================
platform       FMI 2.0 folder                 FMI 3.0 folders (platform tuples)
============== ============================== ============================================
win64          ``win64/<id>.dll``             ``x86_64-windows/<id>.dll``
darwin64       ``darwin64/<id>.dylib``        ``x86_64-darwin/<id>.dylib``,
               (universal: x86_64 + arm64)    ``aarch64-darwin/<id>.dylib``
aarch64-linux  ``aarch64-linux/<id>.so``      ``aarch64-linux/<id>.so``
============== ============================== ============================================

FMI 2.0 names no folder for 64-bit ARM Linux (its ``linux64`` holds the x86_64 binary), so the
FMI 2 FMUs use the FMI 3.0 platform tuple there too; macOS gets one universal (fat) Mach-O
binary in ``darwin64``, as FMI 2.0 has one folder for both architectures.

The flags mirror the gcc build (CMake's Release: ``-O3 -DNDEBUG``; only the FMI functions
exported) plus ``-ffp-contract=off``: no fused multiply-add on aarch64 either, so that every
platform computes the same IEEE operations and differs from Linux only in its math library
(docs/integration.md, "Portable FMUs").
"""

from __future__ import annotations

import hashlib
import os
import shutil
import struct
import subprocess
import sys
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path

#: ``zig`` from PyPI's ziglang package, run with the current interpreter.
ZIG = (sys.executable, "-m", "ziglang")
#: Compiler flags of every cross build (and of the C hosts built for other platforms).
CFLAGS = ("-O3", "-DNDEBUG", "-ffp-contract=off", "-fvisibility=hidden", "-Wall", "-Wextra")
#: Oldest systems the binaries run on: glibc 2.17 (the first with aarch64), macOS 11.
LINUX_AARCH64 = "aarch64-linux-gnu.2.17"
LINUX_X86_64 = "x86_64-linux-gnu.2.17"
WINDOWS_X86_64 = "x86_64-windows-gnu"
MACOS_X86_64 = "x86_64-macos.11.0"
MACOS_AARCH64 = "aarch64-macos.11.0"
_EXTENSION = {"windows": ".dll", "macos": ".dylib", "linux": ".so"}


@dataclass(frozen=True)
class Binary:
    """One binary of an FMU: its folder under ``binaries/`` and the zig targets it holds
    (two: a universal macOS binary)."""

    folder: str
    targets: tuple[str, ...]

    @property
    def extension(self) -> str:
        return _EXTENSION[self.targets[0].split("-")[1].split(".")[0]]


#: Platform name (``cosim build --platforms``) -> FMI version -> its binaries.
PLATFORMS: dict[str, dict[int, tuple[Binary, ...]]] = {
    "win64": {
        2: (Binary("win64", (WINDOWS_X86_64,)),),
        3: (Binary("x86_64-windows", (WINDOWS_X86_64,)),),
    },
    "darwin64": {
        2: (Binary("darwin64", (MACOS_X86_64, MACOS_AARCH64)),),
        3: (
            Binary("x86_64-darwin", (MACOS_X86_64,)),
            Binary("aarch64-darwin", (MACOS_AARCH64,)),
        ),
    },
    "aarch64-linux": {
        2: (Binary("aarch64-linux", (LINUX_AARCH64,)),),
        3: (Binary("aarch64-linux", (LINUX_AARCH64,)),),
    },
}
#: Every platform, the meaning of ``--platforms all``.
ALL = tuple(PLATFORMS)


class CrossBuildError(RuntimeError):
    """zig is missing or a cross compilation failed (the message holds the compiler's output)."""


def parse_platforms(text: str) -> tuple[str, ...]:
    """``"all"`` or comma-separated platform names -> the platforms, in ``ALL`` order.

    Raises
    ------
    ValueError
        Naming an unknown platform and the known ones.
    """
    names = [n.strip() for n in text.split(",") if n.strip()]
    if names == ["all"]:
        return ALL
    unknown = [n for n in names if n not in PLATFORMS]
    if unknown or not names:
        raise ValueError(
            f"unknown platform {', '.join(unknown) or repr(text)}: choose from "
            f"{', '.join(ALL)} or all"
        )
    return tuple(p for p in ALL if p in names)


def binaries(platforms: Iterable[str], fmi_version: int) -> tuple[Binary, ...]:
    """The binaries that ``platforms`` add to an FMU of ``fmi_version``."""
    return tuple(b for p in ALL if p in set(platforms) for b in PLATFORMS[p][fmi_version])


@cache
def zig_version() -> str:
    """The version of zig (``python -m ziglang version``).

    Raises
    ------
    CrossBuildError
        If the ziglang package is not installed.
    """
    try:
        done = subprocess.run([*ZIG, "version"], capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        raise CrossBuildError(
            f"cross builds need zig: pip install ziglang (or -e '.[test]'): {exc}"
        ) from exc
    return done.stdout.strip()


def options_digest(platforms: Sequence[str]) -> str:
    """SHA-256 of what the cross binaries depend on besides the sources: the platforms, their
    targets, the flags and zig's version."""
    h = hashlib.sha256()
    h.update(repr((sorted(platforms), CFLAGS, zig_version())).encode())
    for p in sorted(platforms):
        h.update(repr(PLATFORMS[p]).encode())
    return h.hexdigest()


def zig_cc(target: str, arguments: Sequence[str], cwd: str | os.PathLike | None = None) -> None:
    """Run ``zig cc -target TARGET CFLAGS ARGUMENTS``.

    Raises
    ------
    CrossBuildError
        With the compiler's output, if it fails.
    """
    zig_version()
    command = [*ZIG, "cc", "-target", target, *CFLAGS, *arguments]
    done = subprocess.run(command, cwd=cwd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise CrossBuildError(
            f"zig cc -target {target} failed:\n{(done.stdout + done.stderr).strip()}"
        )


def compile_shared_library(
    sources_dir: str | os.PathLike, source_names: Sequence[str], target: str, output: Path
) -> Path:
    """Compile the C files ``source_names`` of ``sources_dir`` into the shared library
    ``output`` for ``target`` (a zig target triple); only the library is kept (not the
    import library and debug database lld writes next to a Windows DLL)."""
    with tempfile.TemporaryDirectory(prefix="zig-") as tmp:
        library = Path(tmp) / output.name
        link = ["-shared", "-s", "-o", str(library)]
        if "macos" in target:  # the dylib's own name: not the temporary path
            link.append(f"-Wl,-install_name,@rpath/{output.name}")
        libs = [] if "windows" in target else ["-lm"]
        zig_cc(target, [*link, *source_names, *libs], cwd=sources_dir)
        output.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(library, output)
    return output


# Mach-O universal ("fat") binary: <mach-o/fat.h>, every field big-endian.
_FAT_MAGIC = 0xCAFEBABE
_CPU_TYPE = {0x01000007: "x86_64", 0x0100000C: "arm64"}


def universal_binary(slices: Sequence[bytes]) -> bytes:
    """One Mach-O universal binary holding the thin Mach-O ``slices`` (as ``lipo -create``):
    a fat header, one ``fat_arch`` record per slice (CPU type and subtype from the slice's
    own header) and the slices, each aligned to 2^14 bytes."""
    page = 1 << 14
    records, offsets = [], []
    offset = 8 + 20 * len(slices)
    for data in slices:
        magic, cputype, cpusubtype = struct.unpack_from("<III", data)
        if magic != 0xFEEDFACF or cputype not in _CPU_TYPE:
            raise ValueError("a slice of a universal binary must be a 64-bit Mach-O file")
        offset = -(-offset // page) * page
        records.append(struct.pack(">5I", cputype, cpusubtype, offset, len(data), 14))
        offsets.append(offset)
        offset += len(data)
    out = bytearray(struct.pack(">2I", _FAT_MAGIC, len(slices)) + b"".join(records))
    for start, data in zip(offsets, slices, strict=True):
        out += b"\0" * (start - len(out))
        out += data
    return bytes(out)


def add_binaries(
    unzipdir: str | os.PathLike,
    model_identifier: str,
    source_names: Sequence[str],
    fmi_version: int,
    platforms: Iterable[str],
) -> list[Path]:
    """Cross-compile the source FMU in ``unzipdir`` (its ``sources/``) for ``platforms`` and
    write the binaries into its ``binaries/`` folders; returns their paths."""
    root = Path(unzipdir)
    written = []
    for binary in binaries(platforms, fmi_version):
        target = root / "binaries" / binary.folder / f"{model_identifier}{binary.extension}"
        with tempfile.TemporaryDirectory(prefix="zig-slices-") as tmp:
            slices = [
                compile_shared_library(
                    root / "sources", source_names, triple, Path(tmp) / str(k) / target.name
                ).read_bytes()
                for k, triple in enumerate(binary.targets)
            ]
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(slices[0] if len(slices) == 1 else universal_binary(slices))
        written.append(target)
    return written
