"""The sample-rate study's grid, which the command line shows (``cosim study --help``): here,
apart from :mod:`cosim.experiments.plans`, which imports numpy, because the parser is built
at every start of ``cosim``."""

from __future__ import annotations

#: The sample-rate study's grid: sample periods (s) and delays (samples).
STUDY_TS = (5e-4, 1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2, 1e-1)
STUDY_DELAYS = (0, 1, 2)
