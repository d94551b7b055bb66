"""Build the plant FMUs from the Modelica files of this package."""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

from fmi_runtime.build import build_fmu
from fmi_runtime.description import ModelSpec
from plants.c_model import model_spec
from plants.modelica import load

#: Where the generated files of each plant live: ``generated/<model identifier>/``.
GENERATED_DIR = Path(__file__).parent / "generated"
#: The plant models, by model identifier.
PLANT_FILES = {
    "ForceUnicycle": Path(__file__).parent / "ForceUnicycle.mo",
    "DynamicUnicycle": Path(__file__).parent / "DynamicUnicycle.mo",
}


def start_parameter(state: str) -> str:
    """The parameter that sets the initial value of ``state`` in every plant:
    ``Real x(start = x0, fixed = true)`` (``tests/test_plant_fmu.py`` holds the models to it)."""
    return f"{state}0"


def plant_spec(name: str) -> ModelSpec:
    """The :class:`~fmi_runtime.ModelSpec` of plant ``name``."""
    return model_spec(load(PLANT_FILES[name]))


def plant_spec_fmi3(name: str) -> ModelSpec:
    """Plant ``name`` as an FMI 3.0 FMU, Co-Simulation and Model Exchange: the same
    ``model.c`` and variables as :func:`plant_spec`, through the runtime's FMI 3 API layer."""
    return replace(plant_spec(name), fmi_version=3)


def build_plants(out_dir: str | os.PathLike | None = None, force: bool = False) -> dict[str, Path]:
    """Build (or reuse up-to-date) ``ForceUnicycle.fmu`` and ``DynamicUnicycle.fmu``.

    Returns
    -------
    dict
        ``{model identifier: path of the .fmu}``.
    """
    return {name: build_fmu(plant_spec(name), out_dir, force) for name in PLANT_FILES}
