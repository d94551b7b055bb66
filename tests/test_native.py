"""The native batch engine (cosim.engine.native) against the fmpy master: equal rows and
trajectories, its coupling orders, and its error paths."""

from __future__ import annotations

import math
import shutil
import subprocess
import zipfile
from dataclasses import replace
from itertools import product
from pathlib import Path

import fmpy
import numpy as np
import pytest

from cosim.engine import master
from cosim.engine.master import CosimError, FMULoadError, Timing, cosimulate
from cosim.engine.native import NativeMaster
from cosim.experiments.run import plant_values
from cosim.experiments.scenarios import load_scenario
from cosim.experiments.sweep import RunConfig, run_one, run_sweep
from cosim.fmus import default_fmus
from fmu_controller.settings import variant_settings
from fmu_controller.vocabulary import EXAMPLES, MODES

#: Fields of a row that are allowed to differ between the engines.
ENGINE_FIELDS = ("engine", "wall_time_s")
PLANT_VALUES = plant_values(load_scenario("example1"))


@pytest.fixture(scope="module")
def paths() -> dict[str, str]:
    return {k: str(v) for k, v in default_fmus().items()}


def equality_grid() -> list[RunConfig]:
    """Both examples, three controllers, d in {0, 1, 2}, Ts from 1 to 100 ms, latency 0/1,
    and the margin and predictor variants of the QP; 1.5 s each."""
    configs = [
        RunConfig.of(
            sc, controller=ctl, Ts=ts, delay_samples=d, latency_steps=(i + d) % 2, stop_time=1.5
        )
        for sc, ctl, (i, ts), d in product(EXAMPLES, MODES, enumerate((1e-3, 1e-2, 0.1)), (0, 1, 2))
    ]
    variants = [("qp+margin", 0), ("qp+predict", 1), ("qp+margin+predict", 2)]
    for sc, (v, d) in product(EXAMPLES, variants):
        configs.append(
            RunConfig.of(
                sc,
                **variant_settings(v),
                Ts=2e-2,
                delay_samples=d,
                latency_steps=1,
                stop_time=1.5,
            )
        )
    return configs


def assert_rows_equal(a: dict, b: dict, rtol: float = 1e-9) -> None:
    assert set(a) == set(b)
    for key in a:
        if key in ENGINE_FIELDS:
            continue
        x, y = a[key], b[key]
        if isinstance(x, float) and isinstance(y, float):
            assert math.isclose(x, y, rel_tol=rtol, abs_tol=1e-300) or x == y, (key, x, y)
        else:
            assert x == y, (key, x, y)


def test_native_rows_equal_the_fmpy_rows_on_the_test_grid(paths):
    for cfg in equality_grid():
        reference = run_one(cfg, paths)
        native = run_one(replace(cfg, engine="native"), paths)
        assert native["engine"] == "native" and reference["complete"]
        assert_rows_equal(reference, native)


@pytest.mark.parametrize("coupling, clock", list(product(master.COUPLINGS, master.CLOCKS)))
def test_native_trajectory_equals_the_fmpy_master_in_every_real(paths, coupling, clock):
    timing = Timing.sampled(2.0, 0.01, 4, latency_steps=1, coupling=coupling, clock=clock)
    values = {"mode": 2, "delay_samples": 0, "Ts": 0.01}
    ref = cosimulate(
        paths["controller"],
        paths["plant"],
        timing,
        controller_values=values,
        plant_values=PLANT_VALUES,
    )
    with NativeMaster(paths["controller"], paths["plant"]) as native:
        for _ in range(2):  # the library stays loaded: a second run is the same
            got = native.run(timing, controller_values=values, plant_values=PLANT_VALUES)
            assert got.complete and len(got) == len(ref) == timing.n_steps + 1
            reals = [n for n in got.names if got[n].dtype == np.float64]
            assert len(reals) > 20
            for name in reals:
                np.testing.assert_array_equal(got[name], ref[name], err_msg=name)


def test_plant_with_other_inputs_is_refused_like_the_fmpy_master(paths, fmus):
    other = fmus["DynamicUnicycle"]
    with pytest.raises(CosimError) as fmpy_error:
        cosimulate(paths["controller"], other, Timing(1.0, 0.01))
    with pytest.raises(CosimError) as native_error:
        NativeMaster(paths["controller"], other)
    assert str(native_error.value) == str(fmpy_error.value)
    assert "F_cmd" in str(native_error.value)


def test_refused_value_at_initialization_is_the_same_error(paths):
    timing = Timing(0.1, 0.01)
    bad = PLANT_VALUES | {"integratorTolerance": 1.0}
    ts = {"Ts": 0.01}  # the controller's sample period, an ordinary parameter
    with pytest.raises(master.FMUCallError) as fmpy_error:
        cosimulate(
            paths["controller"], paths["plant"], timing, controller_values=ts, plant_values=bad
        )
    with NativeMaster(paths["controller"], paths["plant"]) as native:
        with pytest.raises(master.FMUCallError) as native_error:
            native.run(timing, controller_values=ts, plant_values=bad)
        assert native_error.value.result is None
        assert str(native_error.value) == str(fmpy_error.value)
        assert "out of range" in str(native_error.value)
        assert native.run(timing, controller_values=ts, plant_values=PLANT_VALUES).complete


def _binary(fmu_dir: Path, identifier: str) -> Path:
    return fmu_dir / "binaries" / fmpy.platform / f"{identifier}{fmpy.sharedLibraryExtension}"


def _repack(src: Path, dst: Path, change) -> Path:
    """A copy of the FMU ``src`` at ``dst`` whose unpacked tree ``change(tree)`` edited."""
    tree = dst.with_suffix("")
    fmpy.extract(str(src), str(tree))
    change(tree)
    with zipfile.ZipFile(dst, "w") as z:
        for f in sorted(tree.rglob("*")):
            z.write(f, f.relative_to(tree))
    shutil.rmtree(tree)
    return dst


def test_missing_symbol_names_the_symbol_and_the_file(paths, tmp_path):
    stub = tmp_path / "stub.c"
    stub.write_text("int fmi2GetReal(void) { return 0; }\n")

    def replace_binary(tree: Path) -> None:
        so = _binary(tree, "ForceUnicycle")
        subprocess.run(["gcc", "-shared", "-fPIC", "-o", str(so), str(stub)], check=True)

    broken = _repack(Path(paths["plant"]), tmp_path / "Broken.fmu", replace_binary)
    with pytest.raises(
        FMULoadError, match=r"missing symbol fmi2Instantiate in .*ForceUnicycle\.so"
    ):
        NativeMaster(paths["controller"], broken)


#: fmi2DoStep of the real plant, failing from t = FAIL_AT on with a logged message.
FAILING_DO_STEP = r"""
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include "fmi2Functions.h"
static const fmi2CallbackFunctions *callbacks;
static fmi2DoStepTYPE *real_step;
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String uri,
                              const fmi2CallbackFunctions *f, fmi2Boolean vis, fmi2Boolean log) {
    fmi2InstantiateTYPE *real = (fmi2InstantiateTYPE *)dlsym(RTLD_NEXT, "fmi2Instantiate");
    real_step = (fmi2DoStepTYPE *)dlsym(RTLD_NEXT, "fmi2DoStep");
    callbacks = f;
    return real(name, type, guid, uri, f, vis, log);
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set) {
    char text[96];
    if (t < FAIL_AT) return real_step(c, t, h, no_set);
    snprintf(text, sizeof text, "injected failure at t = %g", t);
    callbacks->logger(callbacks->componentEnvironment, "plant", fmi2Error, "logError", text);
    return fmi2Error;
}
"""


@pytest.fixture(scope="module")
def failing_plant(paths, tmp_path_factory) -> Path:
    """The plant FMU with a binary whose fmi2DoStep fails from t = 0.3 s on."""
    tmp = tmp_path_factory.mktemp("failing")
    source = tmp / "failing.c"
    source.write_text(FAILING_DO_STEP)
    include = Path(fmpy.__file__).parent / "c-code"

    def wrap(tree: Path) -> None:
        # the wrapper is the FMU's binary (another model identifier); the real one, a
        # dependency of it, provides every other function
        xml = tree / "modelDescription.xml"
        text = xml.read_text().replace(
            'modelIdentifier="ForceUnicycle"', 'modelIdentifier="Failing"'
        )
        xml.write_text(text)
        real = _binary(tree, "ForceUnicycle")
        command = ["gcc", "-shared", "-fPIC", "-DFAIL_AT=0.3", f"-I{include}", str(source)]
        command += ["-o", str(_binary(tree, "Failing")), f"-L{real.parent}", "-Wl,--no-as-needed"]
        subprocess.run([*command, f"-l:{real.name}", "-Wl,-rpath,$ORIGIN", "-ldl"], check=True)

    return _repack(Path(paths["plant"]), tmp / "Failing.fmu", wrap)


def test_fmu_error_mid_run_gives_the_same_failed_row(paths, failing_plant, tmp_path):
    fmus = {"controller": paths["controller"], "plant": str(failing_plant)}
    configs = [
        RunConfig.of("example1", controller="qp", Ts=1e-2, stop_time=1.0, engine=e)
        for e in ("fmpy", "native")
    ]
    rows = [run_one(cfg, fmus) for cfg in configs]
    for row in rows:
        assert not row["complete"] and row["steps"] == 300
        assert "fmi2DoStep returned Error at t = 0.3 s" in row["error"]
        assert "FMU log: [Error] injected failure at t = 0.3" in row["error"]
    assert_rows_equal(*rows)
    # in a batched sweep the failed run is a row, and no other run is lost
    from functools import partial

    batch = [
        RunConfig.of("example1", controller="qp", Ts=ts, stop_time=1.0, engine="native")
        for ts in (1e-2, 2e-2, 5e-2)
    ]
    result = run_sweep(
        batch, tmp_path, jobs=1, run=partial(run_one, fmus=fmus), batch_size=3, progress=False
    )
    assert not result.failed and len(result.rows) == 3
    assert all(not r["complete"] and "injected failure" in r["error"] for r in result.rows)


def test_native_batches_on_a_dask_cluster_give_the_local_rows(paths, tmp_path):
    distributed = pytest.importorskip("distributed")
    from functools import partial

    run = partial(run_one, fmus=paths)
    configs = [
        RunConfig.of("example1", controller=ctl, Ts=ts, stop_time=1.0, engine="native")
        for ctl in ("qp", "pmn")
        for ts in (1e-2, 2e-2)
    ]
    local = run_sweep(configs, tmp_path / "local", jobs=1, run=run, batch_size=2, progress=False)
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        remote = run_sweep(
            configs,
            tmp_path / "dask",
            executor=client.get_executor(),
            run=run,
            batch_size=2,
            progress=False,
        )
    assert not remote.failed and len(remote.rows) == 4
    for a, b in zip(local.rows, remote.rows, strict=True):
        assert {k: v for k, v in a.items() if k != "wall_time_s"} == {
            k: v for k, v in b.items() if k != "wall_time_s"
        }
    assert len(list((tmp_path / "dask").glob("batch-*.json"))) == 2
