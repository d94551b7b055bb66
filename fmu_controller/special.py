"""sinc(s) = sin(s)/s and its derivative, accurate at and near s = 0.

The direct formula for dsinc, (s cos s - sin s)/s^2, loses about 3e-16/s^2 relative
accuracy to cancellation; below |s| = 0.5 we sum its Taylor series instead, whose
truncation error after the s^13 term is below 1e-17 relative there. The C twin is
``fmu/special.c``; tests/test_special.py checks both against mpmath-free references.
"""

from __future__ import annotations

import math

import numpy as np

SERIES_LIMIT = 0.5
# dsinc(s) = sum_k (-1)^k 2k s^(2k-1) / (2k+1)!, k = 1..7
_DSINC_COEFFS = (
    -1.0 / 3.0,
    1.0 / 30.0,
    -1.0 / 840.0,
    1.0 / 45360.0,
    -1.0 / 3991680.0,
    1.0 / 518918400.0,
    -1.0 / 93405312000.0,
)


def sinc(s):
    """sin(s)/s with sinc(0) = 1 (paper, after eq. virtual); scalar or array."""
    if isinstance(s, float):  # the controllers' path: no array round trip
        return 1.0 if s == 0.0 else math.sin(s) / s
    s = np.asarray(s, dtype=float)
    safe = np.where(s == 0.0, 1.0, s)
    out = np.where(s == 0.0, 1.0, np.sin(safe) / safe)
    return out[()] if out.ndim == 0 else out


def dsinc(s):
    """d sinc(s)/ds, series for |s| < 0.5; scalar or array."""
    if isinstance(s, float):  # the controllers' path: no array round trip
        if abs(s) < SERIES_LIMIT:
            s2, series = s * s, 0.0
            for c in reversed(_DSINC_COEFFS):
                series = series * s2 + c
            return series * s
        return (s * math.cos(s) - math.sin(s)) / (s * s)
    s = np.asarray(s, dtype=float)
    s2 = s * s
    series = np.zeros_like(s)
    for c in reversed(_DSINC_COEFFS):
        series = series * s2 + c
    series = series * s
    small = np.abs(s) < SERIES_LIMIT
    safe = np.where(small, 1.0, s)
    direct = (safe * np.cos(safe) - np.sin(safe)) / (safe * safe)
    out = np.where(small, series, direct)
    return out[()] if out.ndim == 0 else out
