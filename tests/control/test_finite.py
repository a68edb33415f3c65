import numpy as np
import pytest

from haptwin.control.finite import all_finite


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_any_non_finite_entry_is_seen(bad):
    for i in range(7):
        v = np.zeros(7)
        v[i] = bad
        assert not all_finite(v)
        assert not all_finite(v.reshape(7, 1))


def test_finite_values_pass_even_huge_ones():
    assert all_finite(np.array([1e308, -1e308, 0.0, -0.0, 5e-324, 1.0, 2.0]))
    assert all_finite(np.zeros((0,)))
    assert all_finite(np.ones((2, 3)))
