"""Parameter validation: bad values raise ValueError naming the parameter and range."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fmu_controller.params import EXAMPLE1, ControllerParams, obstacle_names, public_name

POSITIVE = [
    "lam",
    "k_rho",
    "k_alpha",
    "k_z",
    "k_omega",
    "nu",
    "mu",
    "H_v",
    "H_omega",
    "alpha_B",
    "rho_min",
]


@pytest.mark.parametrize("name", POSITIVE)
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_non_positive_refused(name, value):
    with pytest.raises(ValueError, match=rf"parameter {public_name(name)} \(.*\) must be > 0"):
        EXAMPLE1.replace(**{name: value})


@pytest.mark.parametrize("name", ["m", "gamma"])
def test_below_one_refused(name):
    with pytest.raises(ValueError, match=rf"{name}\b.*>= 1"):
        EXAMPLE1.replace(**{name: 0.999})
    EXAMPLE1.replace(**{name: 1.0})  # the bound itself is allowed


@pytest.mark.parametrize("value", [0.0, -0.1, 1.0, 2.0])
def test_eps_outside_zero_mu_refused(value):
    with pytest.raises(ValueError, match=r"eps.*\(0, mu\)"):
        EXAMPLE1.replace(eps=value)


@given(
    st.sampled_from([f for f in ControllerParams.__dataclass_fields__ if f != "obstacles"]),
    st.sampled_from([math.nan, math.inf, -math.inf]),
)
def test_non_finite_refused(name, value):
    with pytest.raises(ValueError, match=rf"parameter {public_name(name)} must be finite"):
        EXAMPLE1.replace(**{name: value})


def test_unknown_and_non_numeric_refused():
    with pytest.raises(ValueError, match="unknown controller parameter.*kp"):
        EXAMPLE1.replace(kp=1.0)
    with pytest.raises(ValueError, match="k_rho must be a real number"):
        EXAMPLE1.replace(k_rho="2")
    with pytest.raises(ValueError, match="nu must be a real number"):
        EXAMPLE1.replace(nu=True)


def test_h_of_examples():
    assert EXAMPLE1.h(7.0, 0.63) == pytest.approx(1 + 7 - 8 * 0.63**2)


def test_lambda_is_the_one_public_name_and_lam_is_refused_naming_it():
    assert EXAMPLE1.as_public_dict()["lambda"] == EXAMPLE1.lam
    assert "lam" not in EXAMPLE1.as_public_dict()
    assert EXAMPLE1.with_public({"lambda": 2.5}).lam == 2.5
    with pytest.raises(ValueError, match="parameter 'lam' is called 'lambda'"):
        EXAMPLE1.with_public({"lam": 2.5})
    with pytest.raises(ValueError, match="unknown controller parameter 'k_roh'"):
        EXAMPLE1.with_public({"k_roh": 1.0})


def test_obstacles_limits_and_their_public_names():
    disc = dict(zip(obstacle_names(2), (4.0, 0.0, 0.0, -1.0, 0.0, -1.0), strict=True))
    two = EXAMPLE1.with_public({"n_obstacles": 2, **disc})
    assert two.n_obstacles == 2 and two.obstacles[1] == (4.0, 0.0, 0.0, -1.0, 0.0, -1.0)
    x, y = np.array([0.0, 3.0]), np.array([0.0, 0.0])
    np.testing.assert_array_equal(two.h(x, y), np.minimum(EXAMPLE1.h(x, y), 4.0 - x**2))
    public = two.as_public_dict()
    assert public["n_obstacles"] == 2 and public["h2_c0"] == 4.0 and public["h1_cyy"] == -8.0
    assert EXAMPLE1.with_public(public) == two  # the public names round-trip
    assert EXAMPLE1.with_public({"h_c0": 2.0}).obstacles[0][0] == 2.0  # the one-obstacle form
    assert EXAMPLE1.with_public({"h1_c0": 2.0}) == EXAMPLE1.with_public({"h_c0": 2.0})
    with pytest.raises(ValueError, match="h3_c0 belongs to obstacle 3 but n_obstacles = 2"):
        two.with_public({"h3_c0": 1.0})
    with pytest.raises(ValueError, match="obstacle 2 of n_obstacles = 2 has no h2_c0"):
        EXAMPLE1.with_public({"n_obstacles": 2})
    with pytest.raises(ValueError, match=r"n_obstacles .* must be in 1\.\.8, got 9"):
        EXAMPLE1.replace(obstacles=((1.0,) * 6,) * 9)
    with pytest.raises(ValueError, match=r"n_obstacles .* must be in 1\.\.8, got 0"):
        EXAMPLE1.replace(obstacles=())
    with pytest.raises(ValueError, match="parameter h2_cx must be finite"):
        EXAMPLE1.replace(obstacles=(*EXAMPLE1.obstacles, (1.0, math.nan, 0.0, 0.0, 0.0, 0.0)))
    with pytest.raises(ValueError, match=r"u1_max .* must be >= 0"):
        EXAMPLE1.replace(u1_max=-1.0)
    assert not EXAMPLE1.has_limits and EXAMPLE1.replace(u2_max=50.0).has_limits
