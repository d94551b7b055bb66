"""Every continuous-time reference of the shipped scenarios finishes within its budget.

The budget is the number of right-hand sides (deterministic, not the wall clock). Before
the reference integrated the law one smooth piece at a time (``Controller.on_piece``,
docs/theory.md section 4), ``cosim reference --scenario example2 --controller pmn`` could
stall at t = 9.152 s of 16 s, in the blend into braking, where the PMN's slope jumps by
~1/|Lg1 calV| ~ 1e9 at its switch a = 0 and Radau's steps fell to 1e-11 s (400k right-hand
sides in 60 s on one machine; here with the initial state moved by 1e-12)."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.experiments.reference import simulate_reference
from cosim.experiments.scenarios import list_scenarios, load_scenario
from fmu_controller.vocabulary import MODES

#: Right-hand sides one reference run of a shipped scenario may use (the most a healthy one
#: takes: ~175,000, blocked with qp, creeping in front of its ellipse for 20 s).
BUDGET = 400_000
#: The stalled run's budget to t = 9.5 s (healthy: ~10,000).
STALL_BUDGET = 100_000


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", list_scenarios())
def test_shipped_reference_finishes_within_its_budget(name, mode):
    sc = load_scenario(name).replace(controller=mode)
    r = simulate_reference(sc, max_wall=None, max_nfev=BUDGET)
    assert r.complete, r.stopped
    assert r.t[-1] == pytest.approx(sc.stop_time) and r.solver["pieces_off"] is None


def test_the_pmn_run_that_stalled_finishes_and_matches_its_neighbour():
    sc = load_scenario("example2").replace(controller="pmn")
    moved = sc.replace(
        initial_state=tuple(np.add(sc.initial_state, 1e-12 * np.array([1, -1, 1, 1, -1])))
    )
    a = simulate_reference(sc, max_wall=None, max_nfev=BUDGET)
    b = simulate_reference(moved, max_wall=None, max_nfev=BUDGET)
    assert a.complete and b.complete and b.solver["piece_switches"] > 0
    assert np.max(np.abs(a.states - b.states)) < 1e-6
    sa, sb = a.summary(), b.summary()
    assert sa["parked"] and sb["parked"]
    assert sa["t_rho_001"] == pytest.approx(sb["t_rho_001"], abs=1e-6)


def test_without_pieces_the_moved_pmn_run_exhausts_the_budget():
    """The stall itself, for the record: the law integrated as it is."""
    sc = load_scenario("example2").replace(controller="pmn", stop_time=9.5)
    moved = sc.replace(
        initial_state=tuple(np.add(sc.initial_state, 1e-12 * np.array([1, -1, 1, 1, -1])))
    )
    r = simulate_reference(moved, max_wall=None, max_nfev=STALL_BUDGET, pieces=False)
    assert not r.complete and 9.0 < r.t[-1] < 9.2
    ok = simulate_reference(moved, max_wall=None, max_nfev=STALL_BUDGET)
    assert ok.complete and ok.solver["nfev"] < STALL_BUDGET / 4
