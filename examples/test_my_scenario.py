"""A sample-rate sensitivity test to copy into your own test suite.

It states a requirement of your scenario in the terms of the sampled-data controller:
"the QP keeps the robot safe for every sample period up to 10 ms with one sample of
computation delay, and parks it". Point SCENARIO at your own TOML file
(docs/scenarios.md), set the periods and the delay you must support, and run
``pytest test_my_scenario.py``. The FMUs are built on first use (into build/fmus) and
every run is cached in the pytest cache directory's ``cosim`` folder, so a second run of
the test suite only computes what changed.
"""

from __future__ import annotations

import pytest

import cosim

#: Your scenario: a shipped name or a path to a TOML file.
SCENARIO = "example1"
#: The sample periods (s) and the computation delay (samples) the controller must support.
PERIODS = (1e-3, 5e-3, 1e-2)
DELAY = 1


@pytest.fixture(scope="module")
def results(request: pytest.FixtureRequest) -> cosim.Results:
    out = request.config.cache.mkdir("cosim") / "my_scenario"
    settings = {"controller": ["qp"], "Ts": list(PERIODS), "delay_samples": [DELAY]}
    return cosim.sweep(SCENARIO, out=out, settings=settings)


def test_every_run_finished(results: cosim.Results) -> None:
    assert results.failed == [], [r["error"] for r in results.failed]


def test_safe_up_to_10_ms_with_one_sample_of_delay(results: cosim.Results) -> None:
    assert results.unsafe() == []
    assert results.largest_safe_Ts(delay_samples=DELAY) == max(PERIODS)


def test_parks_at_every_period(results: cosim.Results) -> None:
    for row in results.where(delay_samples=DELAY):
        assert row["converged"], f"Ts = {row['Ts']:g} s does not park: final rho {row['final_rho']}"
