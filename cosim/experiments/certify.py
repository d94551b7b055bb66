"""``cosim certify``: the largest sample period whose violation probability is certified.

For each group (scenario, variant, computation delay d) and each Ts of a grid, runs from
random initial states of the scenario's ``[region]`` (``ic_region``, seeded, the same
states for every Ts) come in batches through the study pipeline until the sequential
test (``cosim.experiments.sequential``) decides the point: certified (the upper bound
of P(violation) <= target), refuted, or undecided at the run budget. A run counts as a
violation if it left the safe set, did not complete (safety not shown) or failed; it
stops at its first violation or when it diverges (``stop_on``: its answer is known).

The answer of a group is the largest Ts such that it and every smaller Ts of the grid are
certified. A point above one that is refuted or undecided cannot change that answer: it
is not run further (``skipped``). At most ``lookahead`` undecided points per group run at
a time, the smallest Ts first.

Every run is cached (``OUT/cache``), so an interrupted certification started again
recomputes nothing; ``OUT/certify.json`` holds the points, the groups' answers, the test
and the run info, and the page is rendered from it alone (``cosim.reports.certify_page``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from itertools import product
from pathlib import Path
from typing import Any

from cosim.engine.results import write_json
from cosim.experiments.certify_defaults import DEFAULT_DELAYS, DEFAULT_TS_GRID, DEFAULT_VARIANTS
from cosim.experiments.ic_region import sample_initial_states
from cosim.experiments.pipeline import Execution, Plan, execute
from cosim.experiments.scenarios import load_scenario
from cosim.experiments.sequential import (
    CERTIFIED,
    REFUTED,
    RUNNING,
    UNDECIDED,
    Decision,
    SequentialTest,
)
from cosim.experiments.stop_defaults import STOP_ON
from cosim.experiments.sweep import RunConfig
from fmu_controller.settings import SETTINGS, variant_of, variant_settings

#: A point that cannot change its group's answer (a smaller Ts is not certified).
SKIPPED = "skipped"
#: Columns of a run kept in the data.
KEEP = ("scenario", *(s.name for s in SETTINGS), "ic_index", "violated", "complete", "stopped")
DATA = "certify.json"


@dataclass
class Point:
    """One grid point: its group, Ts, the runs so far and the test's decision."""

    scenario: str
    variant: str
    delay_samples: int
    Ts: float
    n: int = 0
    violations: int = 0
    status: str = RUNNING
    upper: float = math.nan
    lower: float = math.nan
    failed: list[str] = field(default_factory=list)

    @property
    def group(self) -> tuple[str, str, int]:
        return self.scenario, self.variant, self.delay_samples


def unsafe(row: dict[str, Any]) -> bool:
    """A violation, or a run that did not complete or was stopped: safety not shown."""
    return bool(row.get("violated")) or not row.get("complete") or bool(row.get("stopped"))


def largest_certified(points: Sequence[Point]) -> float | None:
    """The largest Ts of a group's points such that it and every smaller one are
    certified; None if the smallest is not."""
    best = None
    for p in sorted(points, key=lambda p: p.Ts):
        if p.status != CERTIFIED:
            break
        best = p.Ts
    return best


def _config(
    p: Point,
    state: tuple[float, ...],
    i: int,
    engine: str,
    stop: float | None,
    stop_on: tuple[str, ...],
):
    common = {} if stop is None else {"stop_time": stop}
    settings = variant_settings(p.variant) | {"Ts": p.Ts, "delay_samples": p.delay_samples}
    return RunConfig.of(
        p.scenario,
        **settings,
        initial_state=state,
        ic_index=i,
        engine=engine,
        stop_on=stop_on,
        **common,
    )


def certify(
    scenarios: Sequence[str],
    out_dir: str | Path,
    *,
    variants: Sequence[str] = DEFAULT_VARIANTS,
    delays: Sequence[int] = DEFAULT_DELAYS,
    ts_grid: Sequence[float] = DEFAULT_TS_GRID,
    test: SequentialTest | None = None,
    seed: int = 0,
    engine: str = "native",
    stop_time: float | None = None,
    lookahead: int = 2,
    stop_on: tuple[str, ...] = STOP_ON,
    how: Execution | None = None,
    log: Any = None,
) -> dict[str, Any]:
    """Certify every group; write and return ``OUT/certify.json``'s data.

    Raises
    ------
    ValueError
        For an unknown variant, a bad sample period or delay, or a region that holds
        too few safe states (before any run).
    """
    test = test or SequentialTest()
    how = how or Execution()
    if lookahead < 1:
        raise ValueError(f"lookahead must be >= 1, got {lookahead}")
    started = time.perf_counter()
    for v in variants:
        variant_settings(v)
    states = {sc: sample_initial_states(load_scenario(sc), test.max_runs, seed) for sc in scenarios}
    grid = sorted({float(t) for t in ts_grid})
    points = [
        Point(sc, v, int(d), ts) for sc, v, d in product(scenarios, variants, delays) for ts in grid
    ]
    decisions: dict[int, Decision] = {}
    rounds = runs = 0
    while True:
        active = _active(points, lookahead)
        if not active:
            break
        configs, spans = [], []
        for p in active:
            end = test.next_look(p.n)
            spans.append((p, end))
            configs += [
                _config(p, states[p.scenario][i], i, engine, stop_time, stop_on)
                for i in range(p.n, end)
            ]
        data = execute(Plan("certify_runs", configs, keep=KEEP), out_dir, how)
        rounds, runs = rounds + 1, runs + len(configs)
        rows = {_key(r): r for r in data["rows"]}
        failed = {_key(r): r for r in data["failed"]}
        for p, end in spans:
            for i in range(p.n, end):
                key = (p.scenario, p.variant, p.Ts, p.delay_samples, i)
                if key in failed:
                    p.failed.append(f"initial state {i}: {failed[key]['error']}")
                    p.violations += 1
                elif unsafe(rows[key]):
                    p.violations += 1
            p.n = end
            decision = test.decide(p.violations, p.n, decisions.get(id(p)))
            decisions[id(p)] = decision
            p.status, p.upper, p.lower = decision.status, decision.upper, decision.lower
        if log is not None:
            done = sum(p.status != RUNNING for p in points)
            log(f"certify: round {rounds}, {runs} runs, {done}/{len(points)} points decided")
    groups = {}
    for p in points:
        groups.setdefault(p.group, []).append(p)
    data = {
        "test": asdict(test) | {"first_look": test.first_look, "looks": test.certify_looks()},
        "info": {
            "scenarios": list(scenarios),
            "variants": list(variants),
            "delays": [int(d) for d in delays],
            "ts_grid": grid,
            "seed": seed,
            "engine": engine,
            "stop_time": stop_time,
            "lookahead": lookahead,
            "rounds": rounds,
            "runs": runs,
            "wall_time_s": time.perf_counter() - started,
        },
        "points": [asdict(p) for p in points],
        "groups": [
            {
                "scenario": sc,
                "variant": v,
                "delay_samples": d,
                "largest_certified_Ts": largest_certified(ps),
                "runs_at_answer": next((p.n for p in ps if p.Ts == largest_certified(ps)), None),
                "runs": sum(p.n for p in ps),
            }
            for (sc, v, d), ps in groups.items()
        ],
    }
    write_json(Path(out_dir) / DATA, data)
    return data


def _key(row: dict[str, Any]) -> tuple:
    return row["scenario"], variant_of(row), row["Ts"], row["delay_samples"], row["ic_index"]


def _active(points: Sequence[Point], lookahead: int) -> list[Point]:
    """The points to run next: per group, up to ``lookahead`` running points of the
    smallest Ts, none above a point that is refuted or undecided (those become
    ``skipped``)."""
    groups: dict[tuple, list[Point]] = {}
    for p in points:
        groups.setdefault(p.group, []).append(p)
    out = []
    for members in groups.values():
        blocked = False
        taken = 0
        for p in sorted(members, key=lambda p: p.Ts):
            if blocked and p.status == RUNNING:
                p.status = SKIPPED
            elif p.status in (REFUTED, UNDECIDED):
                blocked = True
            elif p.status == RUNNING and taken < lookahead:
                out.append(p)
                taken += 1
    return out


def read(out_dir: str | Path) -> dict[str, Any]:
    """``OUT/certify.json`` as written by :func:`certify`."""
    import json

    return json.loads((Path(out_dir) / DATA).read_text(encoding="utf-8"))
