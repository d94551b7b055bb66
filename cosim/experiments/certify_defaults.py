"""The defaults of ``cosim certify``, which the command line shows: here, apart from
:mod:`cosim.experiments.certify` (numpy, scipy), because the parser is built at every
start of ``cosim``."""

from __future__ import annotations

#: The variants, delays and sample-period grid certified by default.
DEFAULT_VARIANTS = ("qp", "qp+margin")
DEFAULT_DELAYS = (0, 1, 2)
DEFAULT_TS_GRID = (1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2, 1e-1)
