"""The goal benchmark's defaults that the command line shows (``cosim benchmark-goal
--help``): here, apart from :mod:`cosim.experiments.goal_benchmark`, which imports numpy,
because the parser is built at every start of ``cosim``."""

from __future__ import annotations

#: Stop time of every run (s).
STOP_TIME = 20.0
#: Scenarios per obstacle count, obstacle counts, sample periods (s) and delays (samples).
DEFAULT_N = 200
DEFAULT_OBSTACLES = (0, 1, 2)
DEFAULT_TS = (0.001, 0.01)
DEFAULT_DELAYS = (1,)
#: Variants run in continuous time and sampled: the paper's barrier and the faded one.
BASE_VARIANTS = ("qp", "qp+detour", "qp+fade", "qp+detour+fade")
#: Variants of the project's sampled-data tools, run at the sampled points with d > 0.
SAMPLED_VARIANTS = (
    "qp+margin+predict",
    "qp+margin+predict+detour",
    "qp+margin+predict+fade",
    "qp+margin+predict+detour+fade",
)
#: Variants run again with the weights H of ``--weights`` (sampled points only; those
#: with the predictor at d > 0 only).
WEIGHT_VARIANTS = (
    "qp+detour",
    "qp+detour+fade",
    "qp+margin+predict+detour",
    "qp+margin+predict+detour+fade",
)
