"""`c_view` against numpy's reshape (values, strides, memory, refusals); `c_fill`, `c_copy`."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit
from numba.core.errors import TypingError

from battery_adv_env.control.qp.views import c_copy, c_fill, c_flat, c_view


@njit
def _view2(buf, lo, a, b):
    return c_view(buf[lo : lo + a * b], (a, b))


@njit
def _view3(buf, lo, a, b, c):
    return c_view(buf[lo : lo + a * b * c], (a, b, c))


@njit
def _write_through(buf, a, b):
    v = c_view(buf[1 : 1 + a * b], (a, b))
    v[a - 1, b - 1] = -1.0
    return buf


@njit
def _flat(arr):
    return c_flat(arr)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 5), st.integers(1, 6), st.integers(1, 6), st.integers(1, 4))
def test_views_equal_numpy_reshape(lo, a, b, c):
    buf = np.arange(200.0)
    ref2 = buf[lo : lo + a * b].reshape(a, b)
    got2 = _view2(buf, lo, a, b)
    np.testing.assert_array_equal(got2, ref2)
    assert got2.strides == ref2.strides
    assert got2.flags.c_contiguous
    assert np.shares_memory(got2, buf)
    ref3 = buf[lo : lo + a * b * c].reshape(a, b, c)
    got3 = _view3(buf, lo, a, b, c)
    np.testing.assert_array_equal(got3, ref3)
    assert got3.strides == ref3.strides
    np.testing.assert_array_equal(_flat(ref3), ref3.ravel())


def test_a_view_writes_into_its_array_and_keeps_it_alive():
    buf = _write_through(np.zeros(10), 3, 2)
    assert buf[6] == -1.0
    assert np.count_nonzero(buf) == 1
    view = _view2(np.arange(12.0), 0, 3, 4)
    assert view[2, 3] == 11.0  # the temporary array is owned by the view


def test_a_shape_of_another_size_raises():
    with pytest.raises(ValueError, match="does not match"):
        _view2(np.arange(5.0), 0, 2, 3)  # the slice holds 5 entries, the shape 6


def test_a_strided_array_is_refused_at_compile_time():
    @njit
    def strided(buf):
        return c_view(buf[::2], (2, 2))

    with pytest.raises(TypingError, match="C-contiguous"):
        strided(np.arange(8.0))


@njit
def _fill(a, v):
    c_fill(a, v)


@njit
def _copy(dst, src):
    c_copy(dst, src)


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 5), st.integers(1, 5), st.floats(-1e3, 1e3), st.integers(0, 2**31))
def test_fill_and_copy_equal_numpy_assignment(a, b, v, seed):
    rng = np.random.default_rng(seed)
    arr = rng.normal(size=(a, b))
    ref = arr.copy()
    ref[...] = v
    _fill(arr, v)
    np.testing.assert_array_equal(arr, ref)
    src = rng.normal(size=(a, b))
    dst = rng.normal(size=(a, b))
    _copy(dst, src)
    np.testing.assert_array_equal(dst, src)
    assert not np.shares_memory(dst, src)


def test_copy_refuses_arrays_of_different_sizes():
    with pytest.raises(ValueError, match="sizes differ"):
        _copy(np.zeros((2, 3)), np.zeros((3, 3)))
