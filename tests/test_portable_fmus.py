"""Portable FMUs (``cosim build --platforms all``, ``fmi_runtime.cross``): every FMU, FMI 2 and
FMI 3, carries binaries for win64, darwin64 (x86_64 and arm64) and aarch64 Linux besides the
gcc one, cross-compiled with zig from its own ``sources/``.

What is checked: the folders and ``fmpy validate``; each binary's export table (PE, Mach-O,
ELF, read with lief) against the FMI functions its model description promises; a zig build
for x86_64 Linux co-simulates bit for bit like the gcc one; the win64 binaries close the loop
in the C host built for Windows under wine, the aarch64 ones in the C host built for aarch64
under qemu-user, agreeing with the Linux run to the math library's differences (the measured
tolerances below; docs/integration.md, "Portable FMUs").
"""

from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from fmu_helpers import STATES, value_refs

from cosim.engine.master import cosimulate
from cosim.experiments.run import controller_values, plant_values, timing
from cosim.experiments.scenarios import load_scenario
from cosim.fmus import FMI3_DIR, FMI3_MODELS, MODELS, build_all
from fmi_runtime import cross
from fmi_runtime.host import EmulatorMissing, build_c_host, emulator, host_args
from fmu_controller.params import EXAMPLE1, EXAMPLE2
from plants import start_parameter

ROOT = Path(__file__).resolve().parents[1]
#: The portable FMUs, apart from build/fmus (which a plain build keeps linux-only).
PORTABLE_DIR = ROOT / "build" / "portable-fmus"
#: The wine prefix of the Windows runs (created by the first run, ~7 s).
WINE_PREFIX = ROOT / "build" / "wine-prefix"
#: Every FMU: key of build_all -> FMI version.
FMUS = {**dict.fromkeys(MODELS, 2), **{f"{FMI3_DIR}/{n}": 3 for n in FMI3_MODELS}}
#: The folders under binaries/ of a portable FMU, by FMI version.
FOLDERS = {
    2: {"linux64", "win64", "darwin64", "aarch64-linux"},
    3: {"x86_64-linux", "x86_64-windows", "x86_64-darwin", "aarch64-darwin", "aarch64-linux"},
}
_C_CODE = Path(fmpy.__file__).parent / "c-code"
#: The (plant, controller) pairs of the co-simulations: FMI 2, FMI 2 plant with the FMI 3
#: controller, FMI 3.
PAIRS = [
    ("ForceUnicycle", "SafetyController"),
    ("ForceUnicycle", f"{FMI3_DIR}/SafetyController"),
    (f"{FMI3_DIR}/ForceUnicycle", f"{FMI3_DIR}/SafetyController"),
]


@pytest.fixture(scope="module")
def portable() -> dict[str, Path]:
    try:
        cross.zig_version()
    except cross.CrossBuildError as exc:
        pytest.skip(f"no cross compiler: {exc}")
    return build_all(PORTABLE_DIR, platforms=cross.ALL)


def _binaries(fmu: Path) -> dict[str, str]:
    """``{folder: file name}`` of the binaries in an FMU."""
    with zipfile.ZipFile(fmu) as zf:
        names = [n.split("/")[1:] for n in zf.namelist() if n.startswith("binaries/")]
    return {parts[0]: parts[1] for parts in names if len(parts) == 2 and parts[1]}


@pytest.mark.parametrize("key", FMUS)
def test_every_platform_folder_and_fmpy_validate_clean(portable, key):
    fmu = portable[key]
    md = read_model_description(fmu)
    ident = (md.coSimulation or md.modelExchange).modelIdentifier
    found = _binaries(fmu)
    assert set(found) == FOLDERS[FMUS[key]]
    extension = {"win": ".dll", "windows": ".dll", "darwin": ".dylib", "linux": ".so"}
    for folder, name in found.items():
        system = re.sub(r"\d+$", "", folder.split("-")[-1])
        assert name == ident + extension[system], (folder, name)
    assert {"c-code", "darwin64", "linux64", "win64"} <= set(fmpy.supported_platforms(fmu))
    assert validate_fmu(str(fmu)) == []


def test_a_plain_build_keeps_the_portable_binaries(portable):
    """``cosim build`` after ``cosim build --platforms all`` reuses the FMUs as they are."""
    before = {key: path.read_bytes() for key, path in portable.items()}
    again = build_all(PORTABLE_DIR)
    assert {key: path.read_bytes() for key, path in again.items()} == before


def test_platforms_are_built_only_when_asked_for(portable, tmp_path, monkeypatch):
    """A plain build never runs zig; a build asking for a platform the FMU lacks adds it,
    one asking for fewer reuses the FMU (tests/c_host/discrete_damper.c, the small CS FMU)."""
    from test_plant_fmu import damper_spec

    from fmi_runtime.build import build_fmu

    def no_zig(*args, **kwargs):
        raise AssertionError("a plain build ran zig")

    with monkeypatch.context() as m:
        m.setattr(cross, "zig_cc", no_zig)
        plain = build_fmu(damper_spec(), tmp_path)
    assert set(_binaries(plain)) == {"linux64"}
    assert set(_binaries(build_fmu(damper_spec(), tmp_path, platforms=["win64"]))) == {
        "linux64",
        "win64",
    }
    both = build_fmu(damper_spec(), tmp_path, platforms=["aarch64-linux", "win64"]).read_bytes()
    assert set(_binaries(plain)) == {"linux64", "win64", "aarch64-linux"}
    monkeypatch.setattr(cross, "zig_cc", no_zig)
    for platforms in ((), ["win64"], ["aarch64-linux"]):
        assert build_fmu(damper_spec(), tmp_path, platforms=platforms).read_bytes() == both
    with pytest.raises(ValueError, match="unknown platform win32: choose from win64"):
        build_fmu(damper_spec(), tmp_path, platforms=["win32"])


def test_cosim_build_refuses_an_unknown_platform_naming_the_known_ones(tmp_path, capsys):
    from cosim.cli import main

    assert main(["build", "--platforms", "win64,win32", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "cosim build: error: unknown platform win32: choose from win64, darwin64" in err
    assert not list(tmp_path.iterdir())  # nothing built


# -- export tables -----------------------------------------------------------------------------


def _header_functions(header: str) -> dict[str, set[str]]:
    """The functions an FMI header exports, by the section of the header: ``common``,
    ``ModelExchange``, ``CoSimulation``, ``ScheduledExecution``."""
    sections: dict[str, set[str]] = {}
    section = "common"
    for line in (_C_CODE / header).read_text().splitlines():
        text = line.strip()
        if text == "Common Functions":
            section = "common"
        elif text.startswith("Functions for"):  # "Functions for [FMI2 for] Model Exchange"
            section = re.sub(r"^Functions for (FMI2 for )?", "", text).replace(" ", "")
            section = section.replace("-", "")
        match = re.match(r"FMI[23]_Export\s+\w+\s+(fmi[23]\w+);", text)
        if match:
            sections.setdefault(section, set()).add(match.group(1))
    return sections


FMI2_FUNCTIONS = _header_functions("fmi2Functions.h")
FMI3_FUNCTIONS = _header_functions("fmi3Functions.h")


def test_the_header_sections_are_the_standards():
    """44 FMI 2 functions: 25 common, 10 for Model Exchange, 9 for Co-Simulation."""
    assert {k: len(v) for k, v in FMI2_FUNCTIONS.items()} == {
        "common": 25,
        "ModelExchange": 10,
        "CoSimulation": 9,
    }
    assert sum(len(v) for v in FMI2_FUNCTIONS.values()) == 44
    assert {"CoSimulation", "ModelExchange", "ScheduledExecution"} < set(FMI3_FUNCTIONS)
    assert "fmi3DoStep" in FMI3_FUNCTIONS["CoSimulation"]


def _promised(md) -> set[str]:
    """The functions an FMU must export: the common ones and those of every interface its
    model description declares (FMI 2.0 section 2.1, FMI 3.0 section 2.2.1: all of them,
    whatever the capability flags)."""
    functions = FMI3_FUNCTIONS if md.fmiVersion.startswith("3") else FMI2_FUNCTIONS
    interfaces = {
        "CoSimulation": md.coSimulation,
        "ModelExchange": md.modelExchange,
        "ScheduledExecution": getattr(md, "scheduledExecution", None),
    }
    return set(functions["common"]).union(
        *(functions[name] for name, declared in interfaces.items() if declared is not None)
    )


def _imports(path: Path) -> dict[str, set[str]]:
    """``{library: imported names}`` of an ELF shared library (symbol versions dropped)."""
    lief = pytest.importorskip("lief", reason="lief reads the export tables (pip install lief)")
    lief.logging.disable()
    elf = lief.ELF.parse(str(path))
    return {"": {s.name.split("@")[0] for s in elf.imported_symbols}}


def _exports(path: Path) -> dict[str, set[str]]:
    """``{architecture: exported names}`` of a shared library (one entry per slice of a
    universal Mach-O binary), read with lief."""
    lief = pytest.importorskip("lief", reason="lief reads the export tables (pip install lief)")
    lief.logging.disable()
    data = path.read_bytes()
    if data[:2] == b"MZ":
        pe = lief.PE.parse(str(path))
        arch = {lief.PE.Header.MACHINE_TYPES.AMD64: "x86_64"}[pe.header.machine]
        return {arch: {e.name for e in pe.get_export().entries}}
    if data[:4] == b"\x7fELF":
        elf = lief.ELF.parse(str(path))
        arch = {
            lief.ELF.ARCH.X86_64: "x86_64",
            lief.ELF.ARCH.AARCH64: "aarch64",
        }[elf.header.machine_type]
        return {arch: {s.name for s in elf.exported_symbols}}
    fat = lief.MachO.parse(str(path))
    cpus = {lief.MachO.Header.CPU_TYPE.X86_64: "x86_64", lief.MachO.Header.CPU_TYPE.ARM64: "arm64"}
    return {
        cpus[b.header.cpu_type]: {s.name.removeprefix("_") for s in b.exported_symbols} for b in fat
    }


#: Architectures of each folder's binary.
ARCHITECTURES = {
    "linux64": {"x86_64"},
    "x86_64-linux": {"x86_64"},
    "win64": {"x86_64"},
    "x86_64-windows": {"x86_64"},
    "darwin64": {"x86_64", "arm64"},
    "x86_64-darwin": {"x86_64"},
    "aarch64-darwin": {"arm64"},
    "aarch64-linux": {"aarch64"},
}
#: Symbols the macOS linker puts into every dylib.
MACHO_LINKER_SYMBOLS = {"_mh_dylib_header", "__dso_handle"}


@pytest.mark.parametrize("key", FMUS)
def test_each_binary_exports_every_promised_function_and_nothing_else(portable, key, tmp_path):
    fmu = portable[key]
    md = read_model_description(fmu)
    promised = _promised(md)
    version_functions = set().union(
        *(FMI3_FUNCTIONS if FMUS[key] == 3 else FMI2_FUNCTIONS).values()
    )
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(tmp_path)
    for folder, name in _binaries(fmu).items():
        exports = _exports(tmp_path / "binaries" / folder / name)
        assert set(exports) == ARCHITECTURES[folder], folder
        for arch, names in exports.items():
            assert promised <= names, (folder, arch, sorted(promised - names))
            assert names - MACHO_LINKER_SYMBOLS <= version_functions, (folder, arch)


# -- the same toolchain on Linux: bit for bit ---------------------------------------------------


def _with_zig_linux_binary(fmu: Path, directory: Path) -> Path:
    """A copy of ``fmu`` whose linux binary is zig's build of its sources for x86_64 Linux."""
    md = read_model_description(fmu)
    ident = md.coSimulation.modelIdentifier
    folder = fmpy.platform_tuple if md.fmiVersion.startswith("3") else fmpy.platform
    unzipped = directory / ident / "fmu"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(unzipped)
    sources = md.buildConfigurations[0].sourceFileSets[0].sourceFiles  # as the FMU declares
    binary = unzipped / "binaries" / folder / f"{ident}.so"
    cross.compile_shared_library(unzipped / "sources", sources, cross.LINUX_X86_64, binary)
    copy = directory / ident / fmu.name
    shutil.make_archive(str(copy.with_suffix("")), "zip", unzipped)
    return copy.with_suffix(".zip").rename(copy)


@pytest.mark.parametrize("name", ["example2", "corridor"])
def test_zig_linux_binaries_cosimulate_bit_for_bit_like_gcc(portable, tmp_path, name):
    """The FMI 2 pair, the FMI 2 plant with the FMI 3 controller and the FMI 3 pair, QP at
    Ts = 10 ms: every recorded column of the zig pair equals the gcc pair's (no tolerance)."""
    scenario = load_scenario(name).replace(controller="qp", Ts=0.01)
    for key in PAIRS:
        plant, controller = (portable[k] for k in key)
        zig_plant, zig_controller = (
            _with_zig_linux_binary(portable[k], tmp_path / "-".join(key) / k.replace("/", "-"))
            for k in key
        )
        runs = [
            cosimulate(
                c,
                p,
                timing(scenario, None, "gauss-seidel"),
                controller_values=controller_values(scenario),
                plant_values=plant_values(scenario),
            )
            for c, p in ((controller, plant), (zig_controller, zig_plant))
        ]
        gcc, zig = (r.data for r in runs)
        assert runs[1].complete and len(zig) == round(scenario.stop_time / 0.01) + 1
        assert zig.dtype.names == gcc.dtype.names
        for column in gcc.dtype.names:
            assert np.array_equal(zig[column], gcc[column]), (key, column)


# -- closed loops under wine and qemu-user -------------------------------------------------------

#: The paper's examples from the C host test (tests/test_c_host_controller.py).
START = {"example1": (7.0, 0.63, 2.55, -3.73, 4.13), "example2": (-5.0, 4.58, 4.65, -3.42, 4.71)}
PARAMS = {"example1": EXAMPLE1, "example2": EXAMPLE2}
#: Platform -> (zig target of its C host, binary folder by FMI version, Windows paths).
EMULATED = {
    "win64": (cross.WINDOWS_X86_64, {2: "win64", 3: "x86_64-windows"}, True),
    "aarch64-linux": (cross.LINUX_AARCH64, {2: "aarch64-linux", 3: "aarch64-linux"}, False),
}
#: Example 1 and 2 at Ts = 1 ms for 20 s (20,000 steps: both park at the goal).
TS, STOP = 1e-3, 20.0
#: The robot is within 1 mm of the goal: after that its heading is undefined (docs/theory.md),
#: and the libm's last-bit differences grow there.
NEAR_GOAL = 1e-3


def _host_run(command, env, plant, controller, folders, windows, example) -> np.ndarray:
    """Rows ``time, x, y, theta, v, omega, u1, u2, h`` of the closed loop in a C host."""
    pv, cv = value_refs(plant), value_refs(controller)

    def folder(fmu: Path) -> str | None:  # None: the native binary
        return folders and folders[int(read_model_description(fmu).fmiVersion[0])]

    args = [*command, "--plant", *host_args(plant, folder(plant), windows)]
    args += ["--controller", *host_args(controller, folder(controller), windows)]
    args += ["--step", repr(TS), "--stop", repr(STOP)]
    for name, value in zip(STATES, START[example], strict=True):
        args += ["--set-plant", f"{pv[start_parameter(name)]}={value!r}"]
    for name, value in PARAMS[example].as_public_dict().items():
        kind = "--set-controller-int" if isinstance(value, int) else "--set-controller"
        args += [kind, f"{cv[name]}={value!r}"]
    args += ["--set-controller", f"{cv['Ts']}={TS!r}"]
    for name in STATES:
        args += ["--p2c", f"{pv[name]}:{cv[name]}", "--out", f"{name}={pv[name]}"]
    for name in ("u1", "u2"):
        args += ["--c2p", f"{cv[name]}:{pv[name]}", "--cout", f"{name}={cv[name]}"]
    args += ["--cout", f"h={cv['h']}"]
    done = subprocess.run(args, capture_output=True, text=True, env=env, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    rows = done.stdout.strip().splitlines()[1:]
    return np.array([[float(c) for c in r.split(",")] for r in rows])


@pytest.fixture(scope="module", params=list(EMULATED))
def emulated(request, tmp_path_factory):
    """(platform, the C host built for it and the command running it here, its environment)."""
    platform = request.param
    target = EMULATED[platform][0]
    try:
        prefix, env = emulator(target, WINE_PREFIX)
    except EmulatorMissing as exc:
        pytest.skip(f"cannot run {platform} binaries here: {exc}")
    try:
        host = build_c_host(tmp_path_factory.mktemp(f"host-{platform}"), target)
    except cross.CrossBuildError as exc:
        pytest.skip(f"no cross compiler: {exc}")
    return platform, [*prefix, str(host)], env


def agreement(run: np.ndarray, linux: np.ndarray) -> dict[str, float]:
    """How far a run is from the Linux one: the largest |a - b| / (1 + |b|) of the states and
    of u while the robot is farther than NEAR_GOAL from the goal, and over the whole run the
    largest |a - b| of x, y and h and of min h."""
    near = np.hypot(linux[:, 1], linux[:, 2]) < NEAR_GOAL
    far = slice(0, int(np.argmax(near)) if near.any() else len(near))  # until it first gets there
    rel = np.abs(run[:, 1:] - linux[:, 1:]) / (1 + np.abs(linux[:, 1:]))
    return {
        "states_far": float(rel[far, :5].max()),
        "u_far": float(rel[far, 5:7].max()),
        "xy": float(np.abs(run[:, 1:3] - linux[:, 1:3]).max()),
        "h": float(np.abs(run[:, 8] - linux[:, 8]).max()),
        "min_h": float(abs(run[:, 8].min() - linux[:, 8].min())),
        "far_until": float(linux[far, 0].max()),
    }


#: The bounds of ``agreement``. Measured (Examples 1 and 2, the FMI 2 and the FMI 3 FMUs
#: alike; wine 8.0 and its UCRT math, qemu-user 7.2 with Debian's aarch64 glibc 2.36):
#: states_far 1.8e-12 (win64) / 3.5e-13 (aarch64), u_far 1.8e-11 / 3.7e-12, xy and h
#: 4.2e-10 / 6.0e-10, min_h 5.2e-15 / 1.3e-15; before the robot is within 1 mm of the goal
#: (t = 5.0 s in Example 1, 15.0 s in Example 2) the runs agree to 1e-14 in the states.
TOLERANCE = {"states_far": 1e-11, "u_far": 1e-10, "xy": 5e-9, "h": 5e-9, "min_h": 1e-12}


@pytest.mark.parametrize("example", ["example1", "example2"])
def test_closed_loop_on_another_platform_agrees_with_linux(portable, c_host, emulated, example):
    platform, command, env = emulated
    folders, windows = EMULATED[platform][1], EMULATED[platform][2]
    runs, linux_runs = {}, {}
    for key in PAIRS:
        plant, controller = (portable[k] for k in key)
        linux = linux_runs[key] = _host_run(
            [str(c_host)], None, plant, controller, None, False, example
        )
        run = runs[key] = _host_run(command, env, plant, controller, folders, windows, example)
        assert run.shape == linux.shape == (round(STOP / TS) + 1, 9)
        np.testing.assert_array_equal(run[:, 0], linux[:, 0])
        found = agreement(run, linux)
        assert all(found[k] <= TOLERANCE[k] for k in TOLERANCE), (platform, key, found)
        assert found["far_until"] > 3.0  # the strict comparison covers the approach
        for rows in (run, linux):
            assert rows[:, 8].min() > 0  # safe on both platforms
            assert np.hypot(rows[-1, 1], rows[-1, 2]) < 1e-5  # and parked at the goal
    # the FMI 3 binaries give the FMI 2 ones' loop on the same platform, bit for bit
    for key in PAIRS:
        np.testing.assert_array_equal(runs[key], runs[PAIRS[0]])
        np.testing.assert_array_equal(linux_runs[key], linux_runs[PAIRS[0]])


#: The functions of tests/c_host/libm_probe.c, in the order of its columns.
PROBED = (
    "sin",
    "cos",
    "atan2",
    "hypot",
    "acos",
    "log",
    "sqrt",
    "exp",
    "pow",
    "fmod",
    "fmin",
    "fmax",
)
#: What the FMUs import from the C library besides math (and gcc's sincos: sin and cos).
NOT_MATH = {"__cxa_finalize", "calloc", "free", "malloc", "memcpy", "memset", "sincos"}
NOT_MATH |= {"strcmp", "strcpy", "strlen", "strncmp", "vsnprintf"}


def _probe(command: list[str], env) -> np.ndarray:
    done = subprocess.run(command, capture_output=True, text=True, env=env, check=True)
    rows = [line.split() for line in done.stdout.strip().splitlines()]
    return np.array([[int(v, 16) for v in row] for row in rows], dtype=np.uint64)


def test_the_platforms_differ_in_the_math_functions_last_bit_only(
    portable, emulated, tmp_path, c_host
):
    """The source of the closed loops' differences: on 20,000 arguments each, every math
    function the FMUs import returns the Linux result or one a unit in the last place away
    (measured, share of arguments that differ: wine: sin 3 %, cos 3 %, atan2 18 %, hypot 13 %,
    acos 8 %, exp 9 %, log and pow < 0.1 %; aarch64 glibc: hypot 12 %, nothing else); sqrt,
    fmod, fmin and fmax are exact everywhere."""
    platform, _, env = emulated
    source = Path(__file__).parent / "c_host" / "libm_probe.c"
    with zipfile.ZipFile(portable["SafetyController"]) as zf:
        zf.extractall(tmp_path / "fmu")
    imported = set()
    for binary in (tmp_path / "fmu" / "binaries" / "linux64").glob("*.so"):
        imported |= set().union(*_imports(binary).values())
    assert imported - NOT_MATH <= set(PROBED)
    target = EMULATED[platform][0]
    exe = tmp_path / ("probe.exe" if "windows" in target else "probe")
    libs = [] if "windows" in target else ["-lm"]
    cross.zig_cc(target, ["-o", str(exe), str(source), *libs])
    linux_exe = tmp_path / "probe-gcc"
    subprocess.run(["gcc", "-O2", "-o", str(linux_exe), str(source), "-lm"], check=True)
    prefix, _ = emulator(target, WINE_PREFIX)
    here, there = _probe([str(linux_exe)], None), _probe([*prefix, str(exe)], env)
    assert here.shape == there.shape == (20000, len(PROBED))
    assert np.array_equal(here >> np.uint64(63), there >> np.uint64(63))  # the same signs
    ulps = np.where(here > there, here - there, there - here)  # so: the distance in ulps
    assert ulps.max() <= 1, dict(zip(PROBED, ulps.max(axis=0), strict=True))
    exact = [PROBED.index(n) for n in ("sqrt", "fmod", "fmin", "fmax")]
    assert not ulps[:, exact].any()
