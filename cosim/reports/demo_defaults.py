"""The demo's sample periods, which the command line shows (``cosim demo --help``): here,
apart from :mod:`cosim.reports.demo`, which imports numpy, because the parser is built at
every start of ``cosim``."""

from __future__ import annotations

#: Sample periods of the demo: near-continuous, the default, and one where it breaks.
DEMO_PERIODS = (0.001, 0.01, 0.02)
