"""The C host: a minimal FMI 2.0 Co-Simulation master without Python (``host/fmu_host.c``).

Used by the tests (FMUs load and run in a non-Python host, closed loop equals the Python
master) and by the benchmarks (the cost of a step without Python). ``build_c_host``
compiles it, with the FMU loader it shares with the native batch engine
(``host/fmu_loader.c``), against the FMI headers fmpy ships; ``host_args`` gives an FMU's
``SO GUID RESOURCE_URI`` arguments.

``build_c_host(directory, target)`` cross-compiles the same host with zig for a
:mod:`fmi_runtime.cross` target (the Windows build loads the FMU's DLL with LoadLibraryA);
:func:`emulator` gives the command that runs it here (wine, qemu-user) or says what is
missing, and ``host_args(fmu, folder, windows=True)`` the arguments for the binary of another
platform folder, its path as Windows sees it under wine.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from functools import cache
from pathlib import Path

import fmpy
from fmpy import extract, read_model_description

SOURCE = Path(__file__).parent / "host" / "fmu_host.c"
#: The FMU loader (dlopen + dlsym of the FMI functions), also compiled into the native batch
#: master of ``cosim.engine.native``.
LOADER = SOURCE.with_name("fmu_loader.c")


@cache
def unpacked(fmu: Path) -> tuple[object, str]:
    """(model description, unzip directory) of an FMU, extracted once per process."""
    md = read_model_description(fmu)
    directory = extract(fmu, tempfile.mkdtemp(prefix=f"{Path(fmu).stem}-"))
    return md, directory


def wine_path(path: str | os.PathLike) -> str:
    """An absolute path as a Windows program under wine sees it (drive Z: is ``/``)."""
    return "Z:" + str(Path(path).resolve()).replace("/", "\\")


def host_args(fmu: Path, folder: str | None = None, windows: bool = False) -> list[str]:
    """``SO GUID RESOURCE_URI`` of an FMU for the C host (FMI 3: the instantiation token for
    GUID): its binary in ``binaries/<folder>`` (default: this platform's, ``linux64`` or
    ``x86_64-linux``), with ``windows`` the ``.dll`` and the paths as a Windows host under wine
    sees them."""
    md, directory = unpacked(fmu)
    name = f"{md.coSimulation.modelIdentifier}{'.dll' if windows else '.so'}"
    native = fmpy.platform_tuple if md.fmiVersion.startswith("3") else fmpy.platform
    so = Path(directory) / "binaries" / (folder or native) / name
    resources = Path(directory) / "resources"
    if windows:
        return [wine_path(so), md.guid, "file:///" + wine_path(resources).replace("\\", "/")]
    return [str(so), md.guid, resources.as_uri()]


def build_c_host(directory: Path, target: str | None = None) -> Path:
    """Compile the C host into ``directory`` with gcc, or with ``zig cc`` for ``target`` (a
    zig target triple, e.g. ``fmi_runtime.cross.WINDOWS_X86_64``: ``fmu_host.exe``);
    returns the executable."""
    include = Path(fmpy.__file__).parent / "c-code"
    sources = [str(SOURCE), str(LOADER), f"-I{include}", f"-I{LOADER.parent}"]
    if target is not None:
        from fmi_runtime import cross

        windows = "windows" in target
        exe = Path(directory) / ("fmu_host.exe" if windows else "fmu_host")
        libs = [] if windows else ["-ldl", "-lm"]
        cross.zig_cc(target, ["-Werror", "-o", str(exe), *sources, *libs])
        return exe
    exe = Path(directory) / "fmu_host"
    command = ["gcc", "-O2", "-Wall", "-Werror", "-o", str(exe), *sources]
    subprocess.run([*command, "-ldl", "-lm"], check=True)
    return exe


#: Where the aarch64 glibc that qemu-user runs the aarch64 host with lives (Debian's
#: ``libc6-arm64-cross``).
AARCH64_SYSROOT = Path("/usr/aarch64-linux-gnu")


class EmulatorMissing(RuntimeError):
    """This machine cannot run binaries of a target (the message says what to install)."""


def emulator(target: str, wine_prefix: str | os.PathLike) -> tuple[list[str], dict[str, str]]:
    """``(command prefix, environment)`` that runs an executable built for ``target`` on this
    x86_64 Linux machine: the target's own binaries natively, Windows ones under wine (in the
    prefix ``wine_prefix``, created on first use; no debug output, no Mono or Gecko
    installer), aarch64 Linux ones under qemu-user with Debian's aarch64 glibc.

    Raises
    ------
    EmulatorMissing
        If wine, qemu-aarch64(-static) or the aarch64 glibc is not installed.
    """
    env = dict(os.environ)
    if "windows" in target:
        wine = shutil.which("wine64") or shutil.which("wine")
        if wine is None:
            raise EmulatorMissing("wine is not installed (apt-get install wine64)")
        env |= {
            "WINEPREFIX": str(Path(wine_prefix).resolve()),
            "WINEDEBUG": "-all",
            "WINEDLLOVERRIDES": "mscoree,mshtml=",
        }
        env.pop("DISPLAY", None)
        return [wine], env
    if target.startswith("aarch64-linux"):
        qemu = shutil.which("qemu-aarch64-static") or shutil.which("qemu-aarch64")
        if qemu is None:
            raise EmulatorMissing("qemu-user is not installed (apt-get install qemu-user-static)")
        if not (AARCH64_SYSROOT / "lib" / "ld-linux-aarch64.so.1").exists():
            raise EmulatorMissing(
                f"no aarch64 glibc in {AARCH64_SYSROOT} (apt-get install libc6-arm64-cross)"
            )
        return [qemu, "-L", str(AARCH64_SYSROOT)], env
    if target.startswith("x86_64-linux"):
        return [], env
    raise EmulatorMissing(f"no way to run {target} binaries on this machine")
