"""The goal-reaching benchmark: random scenarios whose straight way to the goal is blocked.

Drawing (:func:`draw_scenarios`), for each obstacle count k in 0..3, from a numpy
Generator seeded by ``(seed, k)``, draw after draw (so ``--n 2`` gives the first two
scenarios of ``--n 200``):

- the start: at distance ``START_DISTANCE`` = U(4, 8) m from the origin at a uniform
  random bearing, heading uniform in (-pi, pi], v = omega = 0;
- k keep-out ellipses, one after the other: each centred on the start-origin segment at
  fraction U(0.3, 0.7), moved perpendicular to it by U(-0.5, 0.5) times its smaller
  semi-axis; semi-axes U(0.4, 1.5) m, angle U(0, 180) deg
  (``cosim.experiments.obstacles.ellipse_coefficients``). An ellipse is kept if it
  intersects the segment (min of h along it < 0), the start and the origin have
  normalized radius r = sqrt(h + 1) >= ``CLEARANCE`` (1.5) for it, and it is disjoint
  with a gap from the ellipses kept before it: at ``BOUNDARY_POINTS`` (360) points of the
  boundary of each of the two, the other's r >= ``GAP`` (1.2). Else it is drawn again, at
  most ``ELLIPSE_TRIES`` times; then the whole scenario is drawn again from a new start,
  at most ``MAX_TRIES`` times, else :class:`DrawError`. (Rejecting whole sets instead
  needs some 10^4 draws per scenario with three ellipses.) Three ellipses fit only on the
  longer segments, so their starts are farther away on average;
- k = 0 is the control group: starts drawn by the same rule with nothing in the way. A
  scenario needs at least one obstacle, so it gets one far-away keep-out circle
  (``FAR_OBSTACLE``: radius 1 m, centred 50 m from the origin), which the robot never
  comes near.

Every draw is a scenario file ``DIR/scenarios/goal_<k>obs_<i>.toml`` (controller
``qp``, ``H_v = H_omega = 1`` as in ``corridor.toml``, stop time 20 s by default) that
``cosim run`` and ``cosim reference`` take as it is. :func:`benchmark_configs` is the
grid: the continuous-time reference (Ts = 0) of each variant without margin and
predictor, and every variant at every Ts x d (a predictor only at d > 0), run through
``cosim.experiments.sweep.run_sweep`` by :func:`run_benchmark`, which also stores the
paths of one typical scenario (:func:`example_paths`) for the page's figure.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from cosim.engine.results import atomic_writer, write_json
from cosim.experiments.goal_defaults import (
    BASE_VARIANTS,
    DEFAULT_DELAYS,
    DEFAULT_N,
    DEFAULT_OBSTACLES,
    DEFAULT_TS,
    SAMPLED_VARIANTS,
    STOP_TIME,
    WEIGHT_VARIANTS,
)
from cosim.experiments.obstacles import ellipse_coefficients
from cosim.experiments.scenarios import Scenario, document_toml
from fmu_controller.params import ControllerParams
from fmu_controller.settings import (
    ALL_VARIANTS,
    DEFAULT_SETTINGS,
    ControllerSettings,
    acts_in_continuous_time,
    variant_of,
    variant_settings,
)

START_DISTANCE = (4.0, 8.0)
FRACTION = (0.3, 0.7)
#: Perpendicular offset of a centre from the segment, times the smaller semi-axis.
OFFSET = 0.5
SEMI_AXES = (0.4, 1.5)
ANGLE_DEG = (0.0, 180.0)
#: Least normalized radius of the start and the goal for every ellipse.
CLEARANCE = 1.5
#: Least normalized radius of one ellipse's boundary points in another ellipse.
GAP = 1.2
BOUNDARY_POINTS = 360
#: Starts allowed per scenario, and draws per ellipse and start, before giving up.
MAX_TRIES = 2_000
ELLIPSE_TRIES = 100
#: Obstacle counts the benchmark draws (0: the control group).
OBSTACLE_COUNTS = (0, 1, 2, 3)
#: Stream of the starts in the seed (not an obstacle count).
STARTS_STREAM = 1000
#: The far-away keep-out circle of the control group (no obstacle in the way).
FAR_OBSTACLE = {"center": (50.0, 0.0), "semi_axes": (1.0, 1.0), "angle_deg": 0.0}
#: The controller parameters of every drawn scenario besides its obstacles.
PARAMS = {"H_v": 1.0, "H_omega": 1.0}
#: The continuous runs end where the closed loop is pure braking for good and take the
#: closed-form tail from there (``reference.simulate_reference``, ``rest``).
REST = True
#: The paper's QP: the baseline of every group.
BASELINE = "qp"
#: Keep every DECIMATE-th point of the example's 1 ms paths in the stored data.
DECIMATE = 10


class DrawError(RuntimeError):
    """No acceptable set of ellipses within the allowed tries."""


@dataclass(frozen=True)
class Ellipse:
    """A keep-out ellipse: centre (m), semi-axes (m), angle (deg, counter-clockwise)."""

    center: tuple[float, float]
    semi_axes: tuple[float, float]
    angle_deg: float

    @cached_property
    def coefficients(self) -> tuple[float, ...]:
        """(c0, cx, cy, cxx, cxy, cyy) of h = r^2 - 1 (``ellipse_coefficients``)."""
        return ellipse_coefficients(self.center, self.semi_axes, self.angle_deg)

    def h(self, x: Any, y: Any) -> Any:
        c0, cx, cy, cxx, cxy, cyy = self.coefficients
        return c0 + cx * x + cy * y + cxx * x * x + cxy * x * y + cyy * y * y

    def radius(self, x: Any, y: Any) -> Any:
        """Normalized radius sqrt(h + 1): 1 on the boundary, 0 at the centre."""
        return np.sqrt(np.maximum(np.asarray(self.h(x, y), dtype=float) + 1.0, 0.0))

    def boundary(self, n: int = BOUNDARY_POINTS) -> np.ndarray:
        """n points (n, 2) of the boundary, evenly spaced in the ellipse's parameter."""
        s = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
        a, b = self.semi_axes
        c, si = math.cos(math.radians(self.angle_deg)), math.sin(math.radians(self.angle_deg))
        xi, eta = a * np.cos(s), b * np.sin(s)
        return np.column_stack(
            (self.center[0] + c * xi - si * eta, self.center[1] + si * xi + c * eta)
        )

    def min_h_on_segment(self, p: Sequence[float], q: Sequence[float]) -> float:
        """The least h on the segment from p to q (h is quadratic along it)."""
        p, d = np.asarray(p, dtype=float), np.asarray(q, dtype=float) - np.asarray(p, dtype=float)
        _, cx, cy, cxx, cxy, cyy = self.coefficients
        a = cxx * d[0] ** 2 + cxy * d[0] * d[1] + cyy * d[1] ** 2
        b = cx * d[0] + cy * d[1] + 2 * cxx * p[0] * d[0] + cxy * (p[0] * d[1] + p[1] * d[0])
        b += 2 * cyy * p[1] * d[1]
        s = min(1.0, max(0.0, -b / (2 * a))) if a > 0 else 0.0
        candidates = [0.0, 1.0, s]
        return float(min(self.h(p[0] + t * d[0], p[1] + t * d[1]) for t in candidates))

    def as_dict(self) -> dict[str, Any]:
        return {
            "center": list(self.center),
            "semi_axes": list(self.semi_axes),
            "angle_deg": self.angle_deg,
        }


@dataclass(frozen=True)
class GoalDraw:
    """One drawn scenario: obstacle count, index, start (x, y, theta), the ellipses (the
    far-away circle for the control group) and the draws of ellipses it took."""

    obstacles: int
    index: int
    start: tuple[float, float, float]
    ellipses: tuple[Ellipse, ...]
    tries: int

    @property
    def name(self) -> str:
        return f"goal_{self.obstacles}obs_{self.index}"

    @property
    def file_name(self) -> str:
        return f"{self.name}.toml"

    def as_dict(self) -> dict[str, Any]:
        return {
            "file": self.file_name,
            "obstacles": self.obstacles,
            "index": self.index,
            "start": list(self.start),
            "ellipses": [e.as_dict() for e in self.ellipses],
            "tries": self.tries,
        }


def _draw_start(rng: np.random.Generator) -> tuple[float, float, float]:
    r, bearing, u = rng.uniform(*START_DISTANCE), rng.uniform(-math.pi, math.pi), rng.random()
    heading = math.pi - 2.0 * math.pi * u  # u in [0, 1): heading in (-pi, pi]
    return (r * math.cos(bearing), r * math.sin(bearing), heading)


def _draw_ellipse(rng: np.random.Generator, start: Sequence[float]) -> Ellipse:
    x0, y0 = start[0], start[1]
    length = math.hypot(x0, y0)
    frac = rng.uniform(*FRACTION)
    a, b = rng.uniform(*SEMI_AXES), rng.uniform(*SEMI_AXES)
    angle = rng.uniform(*ANGLE_DEG)
    offset = rng.uniform(-OFFSET, OFFSET) * min(a, b)
    nx, ny = -y0 / length, x0 / length  # unit normal of the segment
    center = ((1 - frac) * x0 + offset * nx, (1 - frac) * y0 + offset * ny)
    return Ellipse((float(center[0]), float(center[1])), (float(a), float(b)), float(angle))


def _clear(start: Sequence[float], e: Ellipse) -> bool:
    """e intersects the start-origin segment; the start and the origin clear it."""
    x0, y0 = start[0], start[1]
    return (
        e.min_h_on_segment((x0, y0), (0.0, 0.0)) < 0.0
        and e.radius(x0, y0) >= CLEARANCE
        and e.radius(0.0, 0.0) >= CLEARANCE
    )


def _apart(e: Ellipse, f: Ellipse) -> bool:
    """The boundary of each is at normalized radius >= GAP of the other."""
    for one, other in ((e, f), (f, e)):
        pts = one.boundary()
        if not np.all(other.radius(pts[:, 0], pts[:, 1]) >= GAP):
            return False
    return True


def acceptable(start: Sequence[float], ellipses: Sequence[Ellipse]) -> bool:
    """Every ellipse intersects the start-origin segment, the start and the origin are at
    normalized radius >= CLEARANCE of each, and each pair is disjoint with a gap (GAP)."""
    if not all(_clear(start, e) for e in ellipses):
        return False
    return all(_apart(e, f) for i, e in enumerate(ellipses) for f in ellipses[i + 1 :])


def far_obstacle() -> Ellipse:
    """The keep-out circle of the control group, 50 m from the origin."""
    return Ellipse(
        tuple(FAR_OBSTACLE["center"]), tuple(FAR_OBSTACLE["semi_axes"]), FAR_OBSTACLE["angle_deg"]
    )


def draw_scenarios(
    n: int, obstacles: int, seed: int = 0, max_tries: int = MAX_TRIES
) -> list[GoalDraw]:
    """n scenarios with ``obstacles`` ellipses in the way (0: the control group).

    Raises
    ------
    ValueError
        If n < 1 or obstacles is not in OBSTACLE_COUNTS.
    DrawError
        If a scenario needs more than ``max_tries`` draws of its ellipses.
    """
    if n < 1 or max_tries < 1:
        raise ValueError(f"n and max_tries must be >= 1, got {n} and {max_tries}")
    if obstacles not in OBSTACLE_COUNTS:
        raise ValueError(
            f"obstacles must be one of {', '.join(map(str, OBSTACLE_COUNTS))}, got {obstacles}"
        )
    rng = np.random.default_rng([seed, obstacles])
    out = []
    for i in range(n):
        tries = 0
        while tries < max_tries:
            tries += 1
            start = _draw_start(rng)
            if obstacles == 0:
                ellipses: tuple[Ellipse, ...] = (far_obstacle(),)
                break
            ellipses = ()
            for _ in range(obstacles):
                for _ in range(ELLIPSE_TRIES):
                    e = _draw_ellipse(rng, start)
                    if _clear(start, e) and all(_apart(e, f) for f in ellipses):
                        ellipses += (e,)
                        break
                else:
                    break
            if len(ellipses) == obstacles:
                break
        if len(ellipses) != obstacles and obstacles:
            raise DrawError(
                f"goal benchmark: no acceptable scenario with {obstacles} ellipse(s) in "
                f"{max_tries} starts for draw {i} (seed {seed}, {ELLIPSE_TRIES} draws per ellipse)"
            )
        out.append(GoalDraw(obstacles, i, start, ellipses, tries))
    return out


def goal_scenario(
    draw: GoalDraw, stop_time: float = STOP_TIME, weight: float | None = None
) -> Scenario:
    """The scenario of a draw: controller qp, H_v = H_omega = 1 (or ``weight``), its
    ellipses."""
    weights = {} if weight is None else {"H_v": float(weight), "H_omega": float(weight)}
    params = ControllerParams(
        **(PARAMS | weights), obstacles=tuple(e.coefficients for e in draw.ellipses)
    )
    x, y, theta = draw.start
    where = "far-away circle (control group)" if draw.obstacles == 0 else "in the way"
    shapes = "; ".join(
        f"center ({e.center[0]:.4g}, {e.center[1]:.4g}), semi-axes ({e.semi_axes[0]:.4g}, "
        f"{e.semi_axes[1]:.4g}), {e.angle_deg:.4g} deg"
        for e in draw.ellipses
    )
    return Scenario(
        name=draw.name,
        description=f"goal benchmark: {len(draw.ellipses)} keep-out ellipse(s) {where}: {shapes}",
        stop_time=stop_time,
        initial_state=(x, y, theta, 0.0, 0.0),
        settings=ControllerSettings(controller="qp", params=params),
    )


def weight_folder(weight: float) -> str:
    """The folder of ``scenarios/`` holding the draws with H = ``weight`` I."""
    return f"H_{weight:g}"


def row_weight(row: dict[str, Any]) -> float:
    """H_v (= H_omega) of a row's scenario: from its folder ``scenarios/H_<w>/``, else the
    benchmark's PARAMS."""
    folder = Path(row["scenario"]).parent.name
    return float(folder[2:]) if folder.startswith("H_") else float(PARAMS["H_v"])


def write_scenarios(
    out_dir: str | Path,
    draws: Sequence[GoalDraw],
    stop_time: float = STOP_TIME,
    weight: float | None = None,
) -> list[Path]:
    """``out_dir/scenarios/<name>.toml`` of every draw (atomically), or with H = ``weight``
    I in ``out_dir/scenarios/H_<weight>/``; their paths."""
    folder = Path(out_dir) / "scenarios"
    if weight is not None:
        folder = folder / weight_folder(weight)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for draw in draws:
        path = folder / draw.file_name
        header = (
            f"# {draw.name}: drawn by `cosim benchmark-goal` (cosim.experiments.goal_benchmark)\n"
        )
        with atomic_writer(path) as f:
            f.write(header + document_toml(goal_scenario(draw, stop_time, weight).as_document()))
        paths.append(path)
    return paths


def check_variants(variants: Sequence[str]) -> list[str]:
    """The variants with the baseline first; ValueError on an unknown or non-QP one."""
    known = [v for v in ALL_VARIANTS if variant_settings(v)["controller"] == "qp"]
    unknown = [v for v in variants if v not in known]
    if unknown:
        known = ", ".join(known)
        raise ValueError(f"unknown variant {unknown[0]!r}; known: {known}")
    return list(dict.fromkeys([BASELINE, *variants]))


def continuous_variant(name: str) -> bool:
    """A variant with a continuous-time reference: no margin and no predictor."""
    return acts_in_continuous_time(variant_settings(name))


def benchmark_configs(
    scenario_paths: Sequence[str | Path],
    Ts: Sequence[float] = DEFAULT_TS,
    delays: Sequence[int] = DEFAULT_DELAYS,
    variants: Sequence[str] | None = None,
    stop_time: float = STOP_TIME,
    engine: str = "native",
) -> list:
    """Every run: per scenario the references (Ts = 0) of the variants without margin and
    predictor, then every variant at every Ts x d (variants with the predictor at d > 0
    only). Default variants: ``BASE_VARIANTS`` everywhere and ``SAMPLED_VARIANTS`` at the
    sampled points with d > 0."""
    from cosim.experiments.sweep import RunConfig

    chosen = check_variants(variants if variants is not None else BASE_VARIANTS)
    sampled_only = [] if variants is not None else list(SAMPLED_VARIANTS)
    out = []
    for path in scenario_paths:
        sc = str(path)
        for v in chosen:
            if continuous_variant(v):
                out.append(
                    RunConfig.of(sc, **variant_settings(v), Ts=0.0, stop_time=stop_time, rest=REST)
                )
        for ts in Ts:
            for d in delays:
                for v in chosen + (sampled_only if d > 0 else []):
                    settings = variant_settings(v) | {"Ts": float(ts), "delay_samples": int(d)}
                    if DEFAULT_SETTINGS.replace(**settings).redundant:
                        continue
                    out.append(RunConfig.of(sc, **settings, stop_time=stop_time, engine=engine))
    return list(dict.fromkeys(out))


def weight_configs(
    scenario_paths: Sequence[str | Path],
    Ts: Sequence[float] = DEFAULT_TS,
    delays: Sequence[int] = DEFAULT_DELAYS,
    stop_time: float = STOP_TIME,
    engine: str = "native",
) -> list:
    """The runs of the weight table: WEIGHT_VARIANTS at every sampled Ts x d (those with
    the predictor at d > 0 only) for the scenario files of another H."""
    from cosim.experiments.sweep import RunConfig

    out = []
    for path in scenario_paths:
        for ts in Ts:
            for d in delays:
                for v in WEIGHT_VARIANTS:
                    settings = variant_settings(v) | {"Ts": float(ts), "delay_samples": int(d)}
                    if DEFAULT_SETTINGS.replace(**settings).redundant:
                        continue
                    out.append(
                        RunConfig.of(str(path), **settings, stop_time=stop_time, engine=engine)
                    )
    return list(dict.fromkeys(out))


def row_variant(row: dict[str, Any]) -> str:
    """The variant name of a sweep row."""
    return variant_of(row)


def _path_data(result: Any) -> dict[str, Any]:
    """The decimated path of a reference result, with its detour waypoints."""
    keep = np.zeros(len(result.t), dtype=bool)
    keep[::DECIMATE] = True
    keep[-1] = True
    d = result.diagnostics
    waypoints: list[list[float]] = []
    for on, tx, ty, t in zip(d["detour"], d["target_x"], d["target_y"], result.t, strict=True):
        point = [round(float(tx), 6), round(float(ty), 6)]
        if on and (not waypoints or waypoints[-1][:2] != point):
            waypoints.append([*point, round(float(t), 4)])
    summary = result.summary()
    return {
        "t": np.round(result.t[keep], 4).tolist(),
        "x": np.round(result.states[keep, 0], 5).tolist(),
        "y": np.round(result.states[keep, 1], 5).tolist(),
        "waypoints": waypoints,
        "parked": summary["parked"],
        "stuck": summary["stuck"],
        "final_rho": summary["final_rho"],
    }


def pick_example(rows: Sequence[dict[str, Any]]) -> tuple[str, str] | None:
    """(scenario key, why) of the typical scenario of the figure: the first (fewest
    obstacles > 0, then index) where the continuous ``qp`` is stuck and ``qp+detour``
    parks; else where ``qp`` does not park and ``qp+detour`` does; else the first with
    obstacles; None without continuous rows."""
    ref: dict[str, dict[str, dict[str, Any]]] = {}
    for r in rows:
        if r["Ts"] == 0.0:
            ref.setdefault(r["scenario"], {})[row_variant(r)] = r
    keys = sorted(
        (k for k in ref if "goal_0obs_" not in Path(k).name),
        key=lambda k: _draw_order(Path(k).name),
    )
    tests = (
        ("the baseline qp is stuck and qp+detour parks", lambda a, b: a["stuck"] and b["parked"]),
        (
            "no scenario where qp is stuck and qp+detour parks: qp does not park, qp+detour does",
            lambda a, b: not a["parked"] and b["parked"],
        ),
        ("no scenario where qp+detour parks and qp does not: the first one", lambda a, b: True),
    )
    for why, test in tests:
        for k in keys:
            a, b = ref[k].get("qp"), ref[k].get("qp+detour")
            if a is not None and b is not None and test(a, b):
                return k, why
    return None


def _draw_order(file_name: str) -> tuple[int, int]:
    stem = file_name.removesuffix(".toml").removeprefix("goal_")
    k, _, i = stem.partition("obs_")
    try:
        return int(k), int(i)
    except ValueError:
        return (99, 0)


def example_paths(scenario_key: str, why: str) -> dict[str, Any]:
    """The continuous-time paths of ``qp`` and ``qp+detour`` of one scenario (re-simulated,
    deterministic; decimated) with the detour waypoints."""
    from cosim.experiments.reference import simulate_reference
    from cosim.experiments.scenarios import load_scenario

    sc = load_scenario(scenario_key)
    paths = {
        v: _path_data(simulate_reference(sc.replace(**variant_settings(v))))
        for v in ("qp", "qp+detour")
    }
    return {
        "scenario": Path(scenario_key).name,
        "why": why,
        "document": sc.as_document(),
        "paths": paths,
    }


def _median(values: Sequence[float]) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def run_benchmark(
    out_dir: str | Path,
    *,
    n: int = DEFAULT_N,
    obstacles: Sequence[int] = DEFAULT_OBSTACLES,
    Ts: Sequence[float] = DEFAULT_TS,
    delays: Sequence[int] = DEFAULT_DELAYS,
    variants: Sequence[str] | None = None,
    seed: int = 0,
    stop_time: float = STOP_TIME,
    engine: str = "native",
    how: Any = None,
    command: str = "",
    weights: Sequence[float] = (),
) -> dict[str, Any]:
    """Draw, write the scenario files, run every configuration through the study pipeline
    (``cosim.experiments.pipeline.execute`` with ``how``, an ``Execution``: cached in
    ``OUT/cache`` by default), re-simulate the example's paths and write
    ``out_dir/goal_benchmark.json``; return its data."""
    from cosim.experiments.pipeline import Execution, Plan, execute

    how = how or Execution()
    started = time.perf_counter()
    out = Path(out_dir)
    draws = [d for k in obstacles for d in draw_scenarios(n, k, seed)]
    paths = write_scenarios(out, draws, stop_time)
    configs = benchmark_configs(paths, Ts, delays, variants, stop_time, engine)
    weights = [float(w) for w in dict.fromkeys(weights) if float(w) != PARAMS["H_v"]]
    for w in weights:
        configs += weight_configs(
            write_scenarios(out, draws, stop_time, w), Ts, delays, stop_time, engine
        )
    result = execute(Plan("goal_runs", configs), out, how)
    picked = pick_example(result["rows"])
    example = None
    if picked is not None:
        if how.progress:
            print(f"benchmark-goal: paths of {Path(picked[0]).name}", file=sys.stderr)
        example = example_paths(*picked)
    computed = [r for r in result["rows"] if r.get("wall_time_s") is not None]
    run_info = result["info"]
    info = {
        "command": command,
        "n": n,
        "obstacles": list(obstacles),
        "Ts": [float(t) for t in Ts],
        "delay_samples": [int(d) for d in delays],
        "variants": list(variants) if variants is not None else None,
        "weights": weights,
        "seed": seed,
        "stop_time": stop_time,
        "engine": engine,
        "jobs": how.jobs,
        "runs": len(configs),
        "cached": run_info["cached"],
        "failed": run_info["failed"],
        "wall_time_s": time.perf_counter() - started,
        "sweep_wall_time_s": run_info["sweep_wall_time_s"],
        "median_wall_time_continuous_s": _median(
            [r["wall_time_s"] for r in computed if r["Ts"] == 0.0]
        ),
        "median_wall_time_sampled_s": _median(
            [r["wall_time_s"] for r in computed if r["Ts"] > 0.0]
        ),
        "versions": run_info["versions"],
        "fmu_versions": run_info["fmu_versions"],
    }
    rules = {
        "start_distance": list(START_DISTANCE),
        "fraction": list(FRACTION),
        "offset": OFFSET,
        "semi_axes": list(SEMI_AXES),
        "angle_deg": list(ANGLE_DEG),
        "clearance": CLEARANCE,
        "gap": GAP,
        "boundary_points": BOUNDARY_POINTS,
        "max_tries": MAX_TRIES,
        "far_obstacle": {
            k: list(v) if isinstance(v, tuple) else v for k, v in FAR_OBSTACLE.items()
        },
        "params": dict(PARAMS),
    }
    data = {
        "info": info,
        "rules": rules,
        "thresholds": thresholds(),
        "scenarios": [d.as_dict() for d in draws],
        "rows": result["rows"],
        "failed": result["failed"],
        "example": example,
    }
    write_json(data_path(out), data)
    return data


def thresholds() -> dict[str, Any]:
    """The metrics' thresholds the page states (``cosim.experiments.metrics``)."""
    from cosim.experiments import metrics as m

    return {
        "rho_converged": m.RHO_CONVERGED,
        "theta_parked": m.THETA_PARKED,
        "stuck_window": m.STUCK_WINDOW,
        "stuck_progress": m.STUCK_PROGRESS,
        "rho_stuck": m.RHO_STUCK,
        "diverge_factor": m.DIVERGE_FACTOR,
        "diverge_speed": m.DIVERGE_SPEED,
        **m.parking_rule(),
        "rest": REST,
    }


def data_path(out_dir: str | Path) -> Path:
    """``out_dir/goal_benchmark.json``."""
    return Path(out_dir) / "goal_benchmark.json"


def draws_from_data(data: dict[str, Any]) -> list[GoalDraw]:
    """The draws stored in a benchmark's data."""
    out = []
    for s in data["scenarios"]:
        ellipses = tuple(
            Ellipse(tuple(e["center"]), tuple(e["semi_axes"]), e["angle_deg"])
            for e in s["ellipses"]
        )
        out.append(GoalDraw(s["obstacles"], s["index"], tuple(s["start"]), ellipses, s["tries"]))
    return out
