"""Every generated file of the project, and the one entry point that checks or rewrites them.

``cosim codegen --check`` lists the files whose committed text differs from what the
generators make now (exit 1), ``cosim codegen --update`` rewrites them. The generated
files, each with a "do not edit" banner:

- the sympy kernel (``fmu_controller/kernel_codegen.py`` from ``symbolic.py``):
  ``fmu_controller/generated/kernel.py``, ``fmu_controller/fmu/generated/kernel.{c,h}``;
- per FMU of ``cosim.fmus.MODELS``, in its ``generated/`` folder: ``modelDescription.xml``,
  ``config.h``, ``variables.c`` and the model's generated sources (the controller's
  ``params.{c,h}``, a plant's ``model.c`` translated from its ``.mo`` file); the FMI 3
  builds of ``cosim.fmus.FMI3_MODELS`` in ``generated/fmi3/``: the files that differ from
  the FMI 2 build's (``modelDescription.xml``, ``buildDescription.xml``, ``config.h``); an
  FMI 3 model without an FMI 2 build (the clocked controller, ``generated/fmi3-clocked/``)
  all but its generated sources (which are the FMI 2 model's).

The FMU build renders the files of the second kind itself (they can never be stale in an
FMU); the committed copies are for review and for building without Python, and the tests
keep them equal. The kernel needs sympy (a test dependency), so the build reads it from
the tree. The FMU files depend on the kernel (through the GUID), so ``update`` writes the
kernel first.
"""

from __future__ import annotations

from pathlib import Path

from cosim.fmus import FMI3_MODELS, MODELS
from fmi_runtime.build import generated_files

ROOT = Path(__file__).resolve().parents[1]


def kernel_files() -> dict[Path, str]:
    """``{path: text}`` of the sympy kernel (imports sympy)."""
    from fmu_controller import kernel_codegen

    return kernel_codegen.generate()


def fmu_files() -> dict[Path, str]:
    """``{path: text}`` of the generated files of every FMU; an FMI 3 build's folder holds
    only the files that differ from its FMI 2 build's (the shared sources live once)."""
    files = {}
    for name, (spec, directory) in MODELS.items():
        fmi2 = generated_files(spec())
        files |= {directory / f: text for f, text in fmi2.items()}
        if name in FMI3_MODELS:
            fmi3_spec, fmi3_directory = FMI3_MODELS[name]
            files |= {
                fmi3_directory / f: text
                for f, text in generated_files(fmi3_spec()).items()
                if fmi2.get(f) != text
            }
    for name, (spec, directory) in FMI3_MODELS.items():  # FMI 3 only (the clocked controller)
        if name not in MODELS:
            model = spec()
            rendered = generated_files(model).items()
            files |= {directory / f: t for f, t in rendered if f not in model.generated_sources}
    return files


def _stale(files: dict[Path, str]) -> list[Path]:
    return [p for p, text in files.items() if not p.is_file() or p.read_text() != text]


def _write(files: dict[Path, str]) -> list[Path]:
    stale = _stale(files)
    for path in stale:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(files[path])
    return stale


def check() -> list[Path]:
    """The generated files that are missing or differ from their generator's output."""
    return _stale(kernel_files()) + _stale(fmu_files())


def update() -> list[Path]:
    """Rewrite every stale generated file (kernel first); returns the files written."""
    return _write(kernel_files()) + _write(fmu_files())


def relative(path: Path) -> str:
    """``path`` relative to the project root, for messages."""
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)
