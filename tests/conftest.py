"""Shared pytest fixtures."""

from __future__ import annotations

from pathlib import Path

# The package imports python-control (with scipy.signal, ~1 s) only where it is used: import
# it once here, so that no timed Hypothesis example pays for the first import.
import control  # noqa: F401
import pytest

ROOT = Path(__file__).resolve().parents[1]
FMU_DIR = ROOT / "build" / "fmus"


@pytest.fixture(scope="session")
def plant_fmus() -> dict[str, Path]:
    """``{name: .fmu path}`` of the plant FMUs, built once (reused when up to date)."""
    from plants import build_plants

    return build_plants(FMU_DIR)


@pytest.fixture(scope="session")
def fmus() -> dict[str, Path]:
    """``{name: .fmu path}`` of every FMU of the project (see cosim.fmus.build_all)."""
    from cosim.fmus import build_all

    return build_all(FMU_DIR)


@pytest.fixture(scope="session")
def c_host(tmp_path_factory) -> Path:
    """The non-Python FMI host (fmi_runtime/host/fmu_host.c), compiled once."""
    from fmi_runtime.host import build_c_host

    return build_c_host(tmp_path_factory.mktemp("host"))
