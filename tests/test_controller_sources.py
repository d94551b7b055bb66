"""The controller FMU's hand-written C files (fmu_controller/fmu/, listed in controller.h):
all shipped, each small, the state type hand-written, and the FMU's ``sources/`` enough to
compile it (FMI 2 and FMI 3) with nothing else."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from fmi_runtime.build import assemble_source_fmu
from fmu_controller import fmu as controller_fmu
from fmu_controller.fmu import SOURCES, controller_spec, controller_spec_fmi3

HERE = Path(controller_fmu.__file__).resolve().parent
#: Largest hand-written C file of the controller (issue 19: one file per part of the twin).
MAX_LINES = 400


def test_every_hand_written_c_file_is_shipped():
    on_disk = {p.name for p in HERE.iterdir() if p.suffix in (".c", ".h")}
    assert on_disk == set(SOURCES)
    assert set(SOURCES) <= set(controller_spec().sources)


@pytest.mark.parametrize("name", [n for n in SOURCES if n.endswith((".c", ".h"))])
def test_each_c_file_is_small(name):
    lines = len((HERE / name).read_text().splitlines())
    assert lines <= MAX_LINES, f"{name}: {lines} lines"


def test_the_state_type_is_hand_written():
    config = controller_spec().extra_config
    assert "typedef" not in config
    assert '#include "controller_state.h"' in config
    assert "typedef struct" in (HERE / "controller_state.h").read_text()


@pytest.mark.parametrize(
    ("spec", "symbol"),
    [(controller_spec, "fmi2Instantiate"), (controller_spec_fmi3, "fmi3InstantiateCoSimulation")],
    ids=["fmi2", "fmi3"],
)
def test_the_sources_folder_compiles_alone(tmp_path, spec, symbol):
    assemble_source_fmu(spec(), tmp_path)
    sources = tmp_path / "sources"
    files = sorted(str(p) for p in sources.glob("*.c"))
    library = tmp_path / "controller.so"
    command = ["gcc", "-O2", "-Wall", "-Werror", "-shared", "-fPIC", "-fvisibility=hidden"]
    done = subprocess.run(
        [*command, f"-I{sources}", *files, "-o", str(library), "-lm"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    exported = subprocess.run(
        ["nm", "-D", "--defined-only", str(library)], capture_output=True, text=True, check=True
    ).stdout
    assert f" {symbol}\n" in exported
