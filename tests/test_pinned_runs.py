"""``cosim run`` results pinned bit for bit: a refactoring must not change a number.

The digests are SHA-256 of each ``result.csv`` column (as float64 bytes), taken before
the layers were restructured (issue 10). A change of the controller's or the plant's
arithmetic changes them on purpose only: then regenerate with
``python tests/test_pinned_runs.py`` after
checking the change, and say why in the commit.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from cosim.cli import main

ROOT = Path(__file__).resolve().parents[1]
PINS = Path(__file__).with_name("pinned_runs.json")
EXAMPLE1 = ROOT / "cosim" / "scenarios" / "example1.toml"
#: name: (scenario, controller, extra options): both examples, all three controllers,
#: and the delay, latency, margin and predictor paths of the component.
RUNS = {
    f"{example}-{controller}": (example, controller, ())
    for example in ("example1", "example2")
    for controller in ("nominal", "pmn", "qp")
} | {
    "example2-qp-delayed": (
        "example2",
        "qp",
        tuple("--ts 0.01 --delay-samples 1 --latency-steps 1".split()),
    ),
    "example1-qp-margin-predict": ("margin-predict", "qp", ()),
}


#: Columns added after the pins (issue 14, several obstacles and limits), with the value
#: they must take in every pinned run (one obstacle, no input limit).
ADDED = {
    "controller.feasible": 1,
    "controller.cbf_slack": 0.0,
    "controller.detour": 0,
    "controller.target_x": 0.0,
    "controller.target_y": 0.0,
}


def _margin_predict_scenario(directory: Path) -> Path:
    """Example 1 at Ts = 10 ms, d = 2, with the sampled-data margin and the predictor."""
    text = EXAMPLE1.read_text().replace(
        "Ts = 0.001\ndelay_samples = 0",
        "Ts = 0.01\ndelay_samples = 2\nmargin_mode = 1\npredict_delay = true",
    )
    path = directory / "margin_predict.toml"
    path.write_text(text)
    return path


def column_digests(csv: Path) -> dict[str, str]:
    """``{column: sha256 of its float64 values}`` of a result.csv."""
    data = read_csv(csv)
    return {
        name: hashlib.sha256(
            np.ascontiguousarray(data[name], dtype=np.float64).tobytes()
        ).hexdigest()
        for name in data.dtype.names
    }


def run_digests(key: str, directory: Path, fmu_dir: Path) -> dict[str, str]:
    """Run ``cosim run`` for ``RUNS[key]`` (1.5 s) and digest its result.csv."""
    scenario, controller, extra = RUNS[key]
    if scenario == "margin-predict":
        scenario = str(_margin_predict_scenario(directory))
    out = directory / key
    options = f"--controller {controller} --stop-time 1.5 --no-figures".split()
    args = ["run", "--scenario", scenario, *options, *extra]
    assert main([*args, "--fmu-dir", str(fmu_dir), "--out", str(out)]) == 0
    return column_digests(out / "result.csv")


@pytest.mark.parametrize("key", sorted(RUNS))
def test_result_columns_are_bit_identical_to_the_pins(key, fmus, tmp_path, capsys):
    pinned = json.loads(PINS.read_text())[key]
    got = run_digests(key, tmp_path, ROOT / "build" / "fmus")
    capsys.readouterr()
    added = set(got) - set(pinned)
    assert set(pinned) <= set(got), f"columns removed: {sorted(set(pinned) - set(got))}"
    assert added <= set(ADDED), f"unexpected new columns: {sorted(added - set(ADDED))}"
    changed = [name for name in pinned if got[name] != pinned[name]]
    assert not changed, f"columns changed: {changed}"
    data = read_csv(tmp_path / key / "result.csv")
    for name in added:  # the outputs of issue 14 take their one-obstacle values
        assert np.all(data[name] == ADDED[name]), name


if __name__ == "__main__":  # python tests/test_pinned_runs.py: rewrite the pins
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        pins = {key: run_digests(key, Path(tmp), ROOT / "build" / "fmus") for key in RUNS}
    PINS.write_text(json.dumps(pins, indent=1, sort_keys=True) + "\n")
    print(f"wrote {PINS}")
