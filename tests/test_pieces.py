"""The law's smooth pieces (``Controller.piece``, ``on_piece``): on its own region a
piece is the law, bit for bit, and its guards are >= 0 there; beyond it the piece is the
smooth continuation and some guard is < 0."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.experiments.scenarios import load_scenario
from fmu_controller.controllers import Controller, Piece
from fmu_controller.detour import GOAL
from fmu_controller.qp import ACTIVE_BOTH, ACTIVE_CBF, ACTIVE_CLF, ACTIVE_NONE

ALL_QP = (ACTIVE_NONE, ACTIVE_CLF, ACTIVE_CBF, ACTIVE_BOTH)


def _states(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [rng.uniform(-6, 6, n), rng.uniform(-6, 6, n), rng.uniform(-3, 3, n),
         rng.uniform(-4, 4, n), rng.uniform(-4, 4, n)]
    )  # fmt: skip


@pytest.mark.parametrize(("name", "mode"), [("example1", "pmn"), ("example2", "qp"),
                                            ("example1", "qp"), ("corridor", "qp")])  # fmt: skip
def test_the_piece_in_force_is_the_law(name, mode):
    sc = load_scenario(name).replace(controller=mode)
    ctl = Controller.of(sc.settings.continuous().replace(params={"u1_max": 0.0, "u2_max": 0.0}))
    seen = set()
    for s in _states(400, 1):
        piece = ctl.piece(s)
        if piece is None:  # outside the safe set: braking, no pieces
            assert ctl(s).h <= 0.0
            continue
        seen.add(piece.active)
        out, guards = ctl.on_piece(s, GOAL, piece)
        law = ctl(s)
        assert (out.u1, out.u2) == (law.u1, law.u2)
        assert min(guards) >= -1e-9 * (1.0 + max(abs(g) for g in guards))
        others = [1 - piece.active] if mode == "pmn" else [a for a in ALL_QP if a != piece.active]
        for other in others:  # another piece's guards say it is not in force here
            _, g = ctl.on_piece(s, GOAL, Piece(other, 0 if other & ACTIVE_CBF else -1))
            assert min(g) <= 1e-9 * (1.0 + max(abs(x) for x in g))
    assert len(seen) >= 2


def test_pieces_meet_continuously_at_a_switch():
    """Bisect the PMN's switch a = 0 between two states: on either side of it the two
    pieces give the same control, to the bisection's width."""
    ctl = Controller.of(load_scenario("example1").replace(controller="pmn").settings)
    states = _states(400, 2)
    pieces = [ctl.piece(s) for s in states]
    pairs = [(a, b) for a, b, pa, pb in zip(states, states[1:], pieces, pieces[1:], strict=False)
             if pa != pb]  # fmt: skip
    assert pairs
    for a, b in pairs[:10]:
        lo, hi = a, b
        for _ in range(60):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if ctl.piece(mid) == ctl.piece(lo) else (lo, mid)
        on = [ctl.on_piece(lo, GOAL, Piece(k))[0] for k in (0, 1)]
        assert abs(on[0].u1 - on[1].u1) < 1e-6 and abs(on[0].u2 - on[1].u2) < 1e-6
