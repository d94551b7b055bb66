"""The demo's grid, which the command line shows (``cosim demo --help``): here, apart from
the plan (``cosim.experiments.plans.demo_configs``) and the report
(``cosim.reports.demo``), which import numpy, because the parser is built at every start
of ``cosim``."""

from __future__ import annotations

#: Sample periods of the demo: near-continuous, the default, and one where it breaks.
DEMO_PERIODS = (0.001, 0.01, 0.02)
#: Plant communication step of the demo runs (s): every Ts is a multiple of it.
DEMO_STEP = 0.001
#: The deadlock remedy (docs/theory.md, section 7): its scenario and the two variants
#: compared there (``fmu_controller.settings.variant_settings``).
REMEDY_SCENARIO = "blocked"
REMEDY_VARIANTS = ("qp", "qp+detour")
