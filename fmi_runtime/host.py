"""The C host: a minimal FMI 2.0 Co-Simulation master without Python (``host/fmu_host.c``).

Used by the tests (FMUs load and run in a non-Python host, closed loop equals the Python
master) and by the benchmarks (the cost of a step without Python). ``build_c_host``
compiles it, with the FMU loader it shares with the native batch engine
(``host/fmu_loader.c``), against the FMI headers fmpy ships; ``host_args`` gives an FMU's
``SO GUID RESOURCE_URI`` arguments.
"""

from __future__ import annotations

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


def host_args(fmu: Path) -> list[str]:
    """``SO GUID RESOURCE_URI`` of an FMU for the C host."""
    md, directory = unpacked(fmu)
    so = Path(directory) / "binaries" / fmpy.platform / f"{md.coSimulation.modelIdentifier}.so"
    return [str(so), md.guid, (Path(directory) / "resources").as_uri()]


def build_c_host(directory: Path) -> Path:
    """Compile the C host into ``directory``; returns the executable."""
    exe = Path(directory) / "fmu_host"
    include = Path(fmpy.__file__).parent / "c-code"
    command = ["gcc", "-O2", "-Wall", "-Werror", "-o", str(exe), str(SOURCE), str(LOADER)]
    command += [f"-I{include}", f"-I{LOADER.parent}"]
    subprocess.run([*command, "-ldl", "-lm"], check=True)
    return exe
