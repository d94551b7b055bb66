"""The goal benchmark's defaults that the command line shows (``cosim benchmark-goal
--help``): here, apart from :mod:`cosim.experiments.goal_benchmark`, which imports numpy,
because the parser is built at every start of ``cosim``."""

from __future__ import annotations

#: Stop time of every run (s).
STOP_TIME = 20.0
#: Scenarios per obstacle count, obstacle counts, sample periods (s) and delays (samples).
DEFAULT_N = 200
DEFAULT_OBSTACLES = (1, 2)
DEFAULT_TS = (0.01,)
DEFAULT_DELAYS = (1,)
#: Variants run in continuous time and sampled.
BASE_VARIANTS = ("qp", "qp+detour")
#: Variants of the project's sampled-data tools, run at the sampled points with d > 0.
SAMPLED_VARIANTS = ("qp+margin+predict", "qp+margin+predict+detour")
