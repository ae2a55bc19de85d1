"""The two arithmetic backends agree: one copy of each equation must give the same numbers on
floats (one env) and on (N,) arrays (a batch)."""

import math

import numpy as np
import pytest

from smc_gym.backend import ARRAY, SCALAR, sig

VALUES = [-3.7, -1.0, -1e-300, -0.0, 0.0, 1e-300, 0.25, 1.0, 2.5, 1e6]
EXPONENTS = [0.0, 0.3, 0.5, 0.75, 1.0, 1.7, 2.0, 5 / 3]


@pytest.mark.parametrize("a", EXPONENTS)
def test_sig_floats_equal_arrays_bitwise(a):
    arr = sig(np.array(VALUES), a, ARRAY)
    for x, y in zip(VALUES, arr):
        s = sig(x, a, SCALAR)
        assert isinstance(s, float)
        assert s == y and math.copysign(1.0, s) * math.copysign(1.0, y) > 0 or s == y == 0.0, (x, a, s, y)


@pytest.mark.parametrize("a", EXPONENTS)
def test_sig_definition(a):
    for x in VALUES:
        want = 0.0 if x == 0.0 else math.copysign(abs(x) ** a, x)
        assert sig(x, a, SCALAR) == want
    assert sig(0.0, a, SCALAR) == 0.0  # sign(0) = 0, also for a = 0


@pytest.mark.parametrize("a", EXPONENTS)
def test_sig_keeps_nan(a):
    assert math.isnan(sig(math.nan, a, SCALAR))
    assert np.isnan(sig(np.array([math.nan]), a, ARRAY)).all()
