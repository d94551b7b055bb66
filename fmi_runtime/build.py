"""Assemble, compile and zip source FMUs built on the shared runtime.

A source FMU directory holds ``modelDescription.xml``, ``sources/`` (runtime,
generated and model C files plus the FMI headers) and, after
:func:`fmpy.build.build_platform_binary`, ``binaries/linux64/<id>.so``; with
``platforms`` also the binaries :mod:`fmi_runtime.cross` compiles for Windows, macOS and
aarch64 Linux from the same ``sources/``. The ``.fmu`` is written atomically next to a
``.fmu.sha256`` file holding the digest of every input (and, with cross binaries, a
``.fmu.platforms`` file naming them), so later calls reuse an up-to-date build.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import subprocess
import sys
import tempfile
import uuid
import zipfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import fmpy
from fmpy.build import build_platform_binary

from fmi_runtime import cross
from fmi_runtime.description import (
    RUNTIME_SOURCES,
    ModelSpec,
    render_build_description,
    render_config_header,
    render_model_description,
    render_model_description_fmi3,
    render_variables_c,
)

#: The C runtime shipped in every FMU.
RUNTIME_DIR = Path(__file__).parent / "c"
#: FMI headers shipped in an FMU's ``sources/``, by FMI version (the FMI 3 build compiles
#: the FMI 2 core with the FMI 2 types, its API hidden).
FMI_HEADERS = {
    2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    3: (
        "fmi2FunctionTypes.h",
        "fmi2TypesPlatform.h",
        "fmi3Functions.h",
        "fmi3FunctionTypes.h",
        "fmi3PlatformTypes.h",
    ),
}
#: The folder of the binary under ``binaries/`` (FMI 2.0 section 2.4, FMI 3.0 section 2.5.1.4).
BINARY_FOLDER = {2: fmpy.platform, 3: fmpy.platform_tuple}
_FMPY_C_CODE = Path(fmpy.__file__).parent / "c-code"
#: Default output directory, relative to the current directory.
DEFAULT_OUT_DIR = Path("build") / "fmus"
#: CMake options: link libm, hide everything but the fmi2 functions.
CMAKE_OPTIONS = {
    "CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm",
    "CMAKE_C_VISIBILITY_PRESET:STRING": "hidden",
    "CMAKE_C_FLAGS:STRING": "-Wall -Wextra",
}
_PLACEHOLDER_GUID = "{00000000-0000-0000-0000-000000000000}"


def _runtime_files(fmi_version: int) -> dict[str, str]:
    runtime = {"model.h", *RUNTIME_SOURCES[fmi_version]} - {"variables.c"}
    files = {name: (RUNTIME_DIR / name).read_text() for name in sorted(runtime)}
    files.update({name: (_FMPY_C_CODE / name).read_text() for name in FMI_HEADERS[fmi_version]})
    return files


def _description(spec: ModelSpec, guid: str) -> dict[str, str]:
    """``modelDescription.xml`` (and, for FMI 3, ``sources/buildDescription.xml``)."""
    if spec.fmi_version == 3:
        return {
            "modelDescription.xml": render_model_description_fmi3(spec, guid),
            "sources/buildDescription.xml": render_build_description(spec),
        }
    return {"modelDescription.xml": render_model_description(spec, guid)}


def generated_files(spec: ModelSpec) -> dict[str, str]:
    """The FMU's files rendered from Python ``{file name: text}``: ``modelDescription.xml``
    (FMI 3: and ``buildDescription.xml``), ``config.h``, ``variables.c`` and
    ``spec.generated_sources`` (what a client keeps in its tree as generated code)."""
    guid = guid_of(spec)
    return {
        **{Path(path).name: text for path, text in _description(spec, guid).items()},
        "config.h": render_config_header(spec, guid),
        "variables.c": render_variables_c(spec),
        **spec.generated_sources,
    }


def source_files(spec: ModelSpec, guid: str) -> dict[str, str]:
    """All files of the FMU ``{path inside the FMU: text}``, without binaries."""
    runtime = _runtime_files(spec.fmi_version)
    files = {f"sources/{name}": text for name, text in runtime.items()}
    files.update({f"sources/{name}": text for name, text in spec.all_sources.items()})
    files["sources/config.h"] = render_config_header(spec, guid)
    files["sources/variables.c"] = render_variables_c(spec)
    files.update(_description(spec, guid))
    return files


def digest(spec: ModelSpec) -> str:
    """SHA-256 of everything that goes into the FMU (sources, XML, build options)."""
    h = hashlib.sha256()
    for path, text in sorted(source_files(spec, _PLACEHOLDER_GUID).items()):
        h.update(path.encode() + b"\0" + text.encode() + b"\0")
    h.update(repr(sorted(CMAKE_OPTIONS.items())).encode())
    h.update(fmpy.__version__.encode())
    return h.hexdigest()


def guid_of(spec: ModelSpec) -> str:
    """GUID derived from the digest: it changes whenever the model changes."""
    return "{" + str(uuid.UUID(digest(spec)[:32])) + "}"


def assemble_source_fmu(spec: ModelSpec, directory: Path) -> None:
    """Write the source FMU of ``spec`` into ``directory`` (no binary yet)."""
    for path, text in source_files(spec, guid_of(spec)).items():
        target = directory / path
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(text)


@contextmanager
def _cmake_on_path() -> Iterator[None]:
    """Prefer the ``cmake`` of the running environment (PyPI's cmake)."""
    old = os.environ.get("PATH", "")
    bindir = str(Path(sys.executable).parent)
    os.environ["PATH"] = bindir + os.pathsep + old
    try:
        yield
    finally:
        os.environ["PATH"] = old


@contextmanager
def _locked(path: Path) -> Iterator[None]:
    with open(path, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _zip_directory(directory: Path, target: Path) -> None:
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(p for p in directory.rglob("*") if p.is_file()):
            zf.write(path, path.relative_to(directory).as_posix())


@contextmanager
def _captured_output(verbose: bool) -> Iterator[None]:
    """Send this process's stdout and stderr (file descriptors 1 and 2, so the output of
    subprocesses too) to a temporary file, unless ``verbose``; a failing CMake step
    becomes a RuntimeError carrying the captured output."""
    if verbose:
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with tempfile.TemporaryFile("w+b") as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            yield
        except subprocess.CalledProcessError as exc:
            log.seek(0)
            output = log.read().decode(errors="replace").strip()
            raise RuntimeError(f"the FMU build failed ({exc}); CMake output:\n{output}") from exc
        finally:
            for fd, copy in zip((1, 2), saved, strict=True):
                os.dup2(copy, fd)
                os.close(copy)


def _platforms_stamp(platforms: Sequence[str]) -> str:
    """The text of ``<id>.fmu.platforms``: the cross builds' options digest, then the
    platforms."""
    return "\n".join([cross.options_digest(platforms), *platforms, ""])


def _has_platforms(stamp: Path, platforms: Sequence[str]) -> bool:
    """Whether the FMU of ``stamp`` holds binaries of ``platforms`` (no platform: always),
    built with the current cross options (``cross.options_digest``)."""
    if not platforms:
        return True
    if not stamp.exists():
        return False
    digest_line, *built = stamp.read_text().split()
    return set(platforms) <= set(built) and digest_line == cross.options_digest(built)


def build_fmu(
    spec: ModelSpec,
    out_dir: str | os.PathLike | None = None,
    force: bool = False,
    verbose: bool = False,
    platforms: Sequence[str] = (),
) -> Path:
    """Build ``<out_dir>/<model_identifier>.fmu`` unless an up-to-date one exists.

    Parameters
    ----------
    spec
        The model.
    out_dir
        Output directory (default ``build/fmus`` relative to the current directory).
    force
        Rebuild even if the stored digest matches.
    verbose
        Show CMake's output (else it is captured, and shown only in the error of a
        failed build).
    platforms
        Names of :data:`fmi_runtime.cross.PLATFORMS` (``win64``, ``darwin64``,
        ``aarch64-linux``) whose binaries, cross-compiled with zig, the FMU holds besides
        the gcc one. An up-to-date FMU with more platforms than asked for is reused as it is
        (so a plain build keeps the binaries of an earlier ``--platforms all`` build).

    Returns
    -------
    Path
        The ``.fmu`` file.

    Raises
    ------
    RuntimeError
        If the build fails (with CMake's output) or produces no binary;
        ``fmi_runtime.cross.CrossBuildError`` if a cross compilation fails or zig is missing.
    """
    out = Path(out_dir) if out_dir is not None else DEFAULT_OUT_DIR
    out.mkdir(parents=True, exist_ok=True)
    out = out.resolve()  # CMake needs absolute source paths
    fmu = out / f"{spec.model_identifier}.fmu"
    stamp = out / f"{spec.model_identifier}.fmu.sha256"
    platform_stamp = out / f"{spec.model_identifier}.fmu.platforms"
    platforms = cross.parse_platforms(",".join(platforms)) if platforms else ()
    wanted = digest(spec)
    with _locked(out / f".{spec.model_identifier}.lock"):
        if (
            not force
            and fmu.exists()
            and stamp.exists()
            and stamp.read_text().strip() == wanted
            and _has_platforms(platform_stamp, platforms)
        ):
            return fmu
        with tempfile.TemporaryDirectory(dir=out, prefix=f".{spec.model_identifier}-") as tmp:
            unzipdir = Path(tmp) / "fmu"
            cmake_dir = Path(tmp) / "cmake"
            cmake_dir.mkdir()
            assemble_source_fmu(spec, unzipdir)
            with _cmake_on_path(), _captured_output(verbose):
                build_platform_binary(unzipdir, cmake_dir, cmake_options=dict(CMAKE_OPTIONS))
            folder = BINARY_FOLDER[spec.fmi_version]
            binary = unzipdir / "binaries" / folder / f"{spec.model_identifier}.so"
            if not binary.exists():
                raise RuntimeError(f"the build did not produce {binary}")
            if platforms:
                cross.add_binaries(
                    unzipdir,
                    spec.model_identifier,
                    spec.source_names(),
                    spec.fmi_version,
                    platforms,
                )
            partial = Path(tmp) / fmu.name
            _zip_directory(unzipdir, partial)
            platform_stamp.unlink(missing_ok=True)
            os.replace(partial, fmu)
        stamp.write_text(wanted + "\n")
        if platforms:
            platform_stamp.write_text(_platforms_stamp(platforms))
    return fmu
