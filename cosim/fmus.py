"""The build registry: every FMU the project builds, where it goes, and its validation.

The one module that knows all models (plants and controller); it sits above them, so the
FMI runtime below knows none of its clients (docs/architecture.md).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from functools import partial
from pathlib import Path

import plants
from fmi_runtime.build import DEFAULT_OUT_DIR, build_fmu
from fmi_runtime.description import ModelSpec
from fmu_controller import fmu as controller_fmu

#: Model identifier of the controller FMU and of the plant the experiments use.
CONTROLLER_FMU = controller_fmu.MODEL_IDENTIFIER
PLANT_FMU = "ForceUnicycle"
#: Every FMU: model identifier -> (its ModelSpec factory, the folder of its generated files).
MODELS: dict[str, tuple[Callable[[], ModelSpec], Path]] = {
    **{
        name: (partial(plants.plant_spec, name), plants.GENERATED_DIR / name)
        for name in plants.PLANT_FILES
    },
    CONTROLLER_FMU: (controller_fmu.controller_spec, controller_fmu.GENERATED_DIR),
}

#: The FMI 3.0 builds, in the subfolder ``fmi3`` of the FMU directory and of the model's
#: generated folder: model identifier -> (ModelSpec factory, generated folder).
FMI3_MODELS: dict[str, tuple[Callable[[], ModelSpec], Path]] = {
    **{
        name: (partial(plants.plant_spec_fmi3, name), plants.GENERATED_DIR / name / "fmi3")
        for name in plants.PLANT_FILES
    },
    CONTROLLER_FMU: (controller_fmu.controller_spec_fmi3, controller_fmu.GENERATED_DIR / "fmi3"),
    controller_fmu.CLOCKED_IDENTIFIER: (
        controller_fmu.controller_spec_clocked,
        controller_fmu.GENERATED_DIR / "fmi3-clocked",
    ),
}
#: Key prefix of the FMI 3 builds in :func:`build_all` and subfolder of the FMU directory.
FMI3_DIR = "fmi3"

__all__ = [
    "FMI3_DIR",
    "FMI3_MODELS",
    "CONTROLLER_FMU",
    "MODELS",
    "PLANT_FMU",
    "build_all",
    "build_controller_copy",
    "default_fmus",
    "validate_fmus",
]


def build_all(
    out_dir: str | os.PathLike | None = None,
    force: bool = False,
    verbose: bool = False,
    platforms: Sequence[str] = (),
) -> dict[str, Path]:
    """Build (or reuse up-to-date) every FMU of ``MODELS`` into ``out_dir`` and of
    ``FMI3_MODELS`` into ``out_dir/fmi3``; ``verbose`` shows CMake's output, ``platforms``
    (``fmi_runtime.cross.PLATFORMS``) adds cross-compiled binaries for Windows, macOS and
    aarch64 Linux (``fmi_runtime.build.build_fmu``).

    Returns
    -------
    dict
        ``{model identifier: path of the .fmu}``, the FMI 3 builds as ``fmi3/<identifier>``.
    """
    out = Path(out_dir) if out_dir is not None else DEFAULT_OUT_DIR
    build = partial(build_fmu, force=force, verbose=verbose, platforms=platforms)
    built = {name: build(spec(), out) for name, (spec, _) in MODELS.items()}
    for name, (spec, _) in FMI3_MODELS.items():
        built[f"{FMI3_DIR}/{name}"] = build(spec(), out / FMI3_DIR)
    return built


def build_controller_copy(
    starts: Mapping[str, float | int | bool],
    suffix: str,
    out_dir: str | os.PathLike | None = None,
    stop_time: float | None = None,
    platforms: Sequence[str] = (),
) -> Path:
    """Build ``<out_dir>/SafetyController_<suffix>.fmu``, the controller whose parameters
    start at ``starts`` (by variable name; ``fmu_controller.fmu.controller_spec_with_starts``),
    with the cross-compiled binaries of ``platforms`` (as :func:`build_all`).

    Raises
    ------
    ValueError
        For a name that is no parameter of the controller, or a value out of range.
    """
    spec = controller_fmu.controller_spec_with_starts(starts, suffix, stop_time)
    out = Path(out_dir) if out_dir is not None else DEFAULT_OUT_DIR
    return build_fmu(spec, out, platforms=platforms)


def default_fmus(fmu_dir: str | os.PathLike | None = None) -> dict[str, Path]:
    """``{"controller": path, "plant": path}`` of the project's FMUs, built if needed."""
    built = build_all(fmu_dir)
    return {"controller": built[CONTROLLER_FMU], "plant": built[PLANT_FMU]}


def validate_fmus(paths: list[Path]) -> dict[Path, list[str]]:
    """``{path: problems}`` of ``fmpy.validation.validate_fmu`` (a missing or unreadable
    file is a problem too)."""
    from fmpy.validation import validate_fmu

    problems: dict[Path, list[str]] = {}
    for path in paths:
        if not Path(path).is_file():
            problems[path] = [f"file not found: {path}"]
            continue
        try:
            problems[path] = list(validate_fmu(str(path)))
        except Exception as exc:  # a broken zip, unreadable XML, ...
            problems[path] = [f"cannot validate {path}: {type(exc).__name__}: {exc}"]
    return problems
