"""sinc and its derivative against 50-digit references (mpmath ships with sympy)."""

from __future__ import annotations

import mpmath
import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from fmu_controller.special import dsinc, sinc

mpmath.mp.dps = 50


def _ref_sinc(s: float) -> float:
    return 1.0 if s == 0 else float(mpmath.sin(s) / s)


def _ref_dsinc(s: float) -> float:
    if s == 0:
        return 0.0
    lost = max(0, int(-2 * np.log10(abs(s))))  # digits lost to cancellation
    with mpmath.workdps(50 + lost):
        m = mpmath.mpf(s)
        return float((m * mpmath.cos(m) - mpmath.sin(m)) / m**2)


@given(st.floats(min_value=-50, max_value=50, allow_nan=False))
def test_sinc_accurate(s):
    assert abs(sinc(s) - _ref_sinc(s)) <= 4e-16 * max(1e-300, abs(_ref_sinc(s))) + 1e-300


@given(
    st.one_of(
        st.floats(min_value=-50, max_value=50, allow_nan=False),
        st.floats(min_value=-1e-3, max_value=1e-3, allow_nan=False),
    )
)
def test_dsinc_accurate_near_and_far_from_zero(s):
    ref = _ref_dsinc(s)
    assert abs(dsinc(s) - ref) <= 2e-15 * abs(ref) + 1e-300


def test_values_at_zero_and_vectorized():
    assert sinc(0.0) == 1.0 and dsinc(0.0) == 0.0
    s = np.array([0.0, 1e-9, 0.3, 0.5, 2.0])
    np.testing.assert_allclose(dsinc(s), [_ref_dsinc(v) for v in s], rtol=2e-15, atol=0)
    np.testing.assert_allclose(sinc(s), [_ref_sinc(v) for v in s], rtol=4e-16, atol=0)
