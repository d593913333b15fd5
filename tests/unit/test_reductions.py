"""The compiled one-pass reductions (sphfsi.core.reductions) give the numpy expressions they replace, to the bit,
including NaN, infinities, empty and non-contiguous arrays."""
import numpy as np
import pytest

from sphfsi.core.reductions import all_finite, any_outside, largest_norm


def _numpy_largest_norm(a):
    return float(np.sqrt((a ** 2).sum(axis=1)).max()) if len(a) else 0.0


@pytest.mark.parametrize("seed", range(5))
def test_largest_norm_is_numpys_to_the_bit(seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(3200, 2)) * 10.0 ** rng.uniform(-8, 3)
    assert largest_norm(a) == _numpy_largest_norm(a)
    strided = a[::3]                        # a view, not contiguous
    assert largest_norm(strided) == _numpy_largest_norm(strided)


def test_largest_norm_of_special_values():
    assert largest_norm(np.zeros((0, 2))) == 0.0
    assert largest_norm(np.zeros((4, 2))) == 0.0
    a = np.ones((5, 2))
    a[3, 1] = np.inf
    assert largest_norm(a) == np.inf
    a[1, 0] = np.nan                        # a NaN anywhere, as numpy's max says
    assert np.isnan(largest_norm(a)) and np.isnan(_numpy_largest_norm(a))


@pytest.mark.parametrize("shape", [(0,), (7,), (40, 2), (3, 2, 2)])
def test_all_finite_is_numpys(shape):
    a = np.arange(float(np.prod(shape))).reshape(shape)
    assert all_finite(a) and bool(np.isfinite(a).all())
    if a.size:
        for bad in (np.nan, np.inf, -np.inf):
            b = a.copy()
            b.reshape(-1)[-1] = bad
            assert not all_finite(b)
            assert not all_finite(b.T)      # any layout
    assert all_finite(np.arange(5))         # integers are finite


def test_any_outside_is_numpys():
    rng = np.random.default_rng(1)
    lo, hi = np.array([0.0, -1.0]), np.array([1.0, 2.0])
    for _ in range(50):
        a = rng.uniform(-0.05, 1.05, size=(20, 2)) * [1.0, 3.0] + [0.0, -1.0]
        assert any_outside(a, lo, hi) == bool(((a < lo) | (a > hi)).any())
    assert not any_outside(np.array([[0.0, -1.0], [1.0, 2.0]]), lo, hi)   # the box's own corners are inside
    assert not any_outside(np.array([[np.nan, 0.0]]), lo, hi)              # as the comparisons have it
    assert not any_outside(np.zeros((0, 2)), lo, hi)
