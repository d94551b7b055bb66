"""The cap on the power (docs/theory.md, section 8): one run that spins on the goal beside
one that parks.

goal_1obs_14 of the goal benchmark (docs/scenarios/, seed 0), the paper's QP with H = I
in continuous time (the continuous-time reference with its closed-form braking tail at
rest), with the paper's barrier (variant ``qp``) and with the faded one (``qp+fade``):
theta (wrapped), omega, the CLF calV and the QP's active set against time, and rho
on a log scale. Writes ``docs/figures/cap_spin_vs_park.png`` and prints the parking
metrics of both runs. Run: ``.venv/bin/python benchmarks/cap_figures.py``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from cosim.experiments.metrics import wrap_angle  # noqa: E402
from cosim.experiments.reference import simulate_reference  # noqa: E402
from cosim.experiments.scenarios import load_scenario  # noqa: E402
from fmu_controller.settings import variant_settings

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "docs" / "scenarios" / "goal_1obs_14.toml"
OUT = ROOT / "docs" / "figures" / "cap_spin_vs_park.png"
LABELS = {"qp": "paper's barrier (qp)", "qp+fade": "faded barrier (qp+fade)"}


def runs(scenario: Path = SCENARIO) -> dict[int, object]:
    """The two continuous-time references, by barrier."""
    sc = load_scenario(scenario)
    return {v: simulate_reference(sc.replace(**variant_settings(v)), rest=True) for v in LABELS}


def figure(results: dict[int, object], title: str) -> Figure:
    fig = Figure(figsize=(10.0, 9.0), layout="constrained")
    axes = fig.subplots(5, 2, sharex=True, squeeze=False)
    for col, (b, r) in enumerate(results.items()):
        t, s, d = r.t, r.states, r.diagnostics
        rows = [
            (wrap_angle(s[:, 2]), "theta (rad)", "linear"),
            (s[:, 4], "omega (rad/s)", "linear"),
            (np.maximum(d["rho"], 1e-12), "rho (m)", "log"),
            (np.maximum(d["V"], 1e-16), "CLF calV", "log"),
            (d["active_set"], "active set", "linear"),
        ]
        for ax, (y, label, scale) in zip(axes[:, col], rows, strict=True):
            ax.plot(t, y, lw=0.9, drawstyle="steps-post" if label == "active set" else "default")
            ax.set_yscale(scale)
            ax.grid(True, alpha=0.3)
            if col == 0:
                ax.set_ylabel(label)
        axes[0, col].axhspan(-0.1, 0.1, color="tab:green", alpha=0.15, lw=0)
        axes[-1, col].set_yticks([0, 1, 2, 3], ["none", "CLF", "CBF", "both"])
        axes[-1, col].set_xlabel("t (s)")
        summary = r.summary()
        verdict = "parked" if summary["parked"] else "not parked"
        axes[0, col].set_title(
            f"{LABELS[b]}: {verdict}, final theta {summary['final_theta']:.3g} rad",
            fontsize="medium",
        )
    fig.suptitle(title)
    return fig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(SCENARIO), help="a goal benchmark scenario")
    parser.add_argument("--out", default=str(OUT), help="the figure (PNG)")
    args = parser.parse_args()
    results = runs(Path(args.scenario))
    for b, r in results.items():
        s = r.summary()
        print(
            f"{b}: parked {s['parked']}, t_park {s['t_park']}, final theta "
            f"{s['final_theta']:.4g} rad, final omega {s['final_omega']:.3g} rad/s, final rho "
            f"{s['final_rho']:.3g} m, min h {s['min_h']:.4g}, t_rest {r.solver['t_rest']}"
        )
    name = Path(args.scenario).stem
    fig = figure(results, f"{name}, the paper's QP with H = I, continuous time")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=90)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
