"""The shared argument checks of `battery_adv_env._validation`."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pandas as pd
import pytest

from battery_adv_env._validation import (
    as_finite_array,
    as_matrix,
    as_real_array,
    as_time_major,
    check_nonnegative,
    check_real,
    check_seed,
    check_seed_or_generator,
)

NON_REAL = [
    (True, "bool"),
    (np.bool_(False), "bool"),
    ([True, False], "bool"),
    (np.array([1, 0], dtype=bool), "bool"),
    (pd.Series([True, False]), "bool"),
    (1 + 0j, "complex"),
    (np.complex128(2.0), "complex"),
    ([1.0, 2j], "complex"),
    (np.array([1.0, 2.0], dtype=complex), "complex"),
    ("1.5", "str"),
    (["1", "2"], "str"),
    (np.array([b"1"]), "bytes"),
]


@pytest.mark.parametrize(("value", "kind"), NON_REAL)
def test_as_finite_array_rejects_bool_complex_and_str(value, kind):
    match = rf"`forecast` must be numeric \(real, not {kind}\)"
    with pytest.raises(TypeError, match=match):
        as_finite_array(value, "forecast")
    with pytest.raises(TypeError, match=match):
        as_real_array(value, "forecast")


def test_object_arrays_are_checked_item_by_item():
    with pytest.raises(TypeError, match=r"`x0` must be numeric \(real, not bool\)"):
        as_finite_array(np.array([1.0, True], dtype=object), "x0")
    with pytest.raises(TypeError, match=r"`x0` must be numeric \(real, not complex\)"):
        as_finite_array(np.array([1.0, 1j], dtype=object), "x0")
    # exact rationals are real numbers: converted, not refused
    assert as_finite_array([Fraction(1, 4), 2], "x0").tolist() == [0.25, 2.0]


@pytest.mark.parametrize(
    "value",
    [3, np.int8(-2), np.uint16(7), [1, 2, 3], np.arange(4, dtype=np.int64), np.float32(0.5)],
)
def test_integers_and_floats_are_accepted_as_new_float_arrays(value):
    out = as_finite_array(value, "x")
    assert out.dtype == np.float64
    np.testing.assert_array_equal(out, np.asarray(value, dtype=np.float64))
    if isinstance(value, np.ndarray):
        assert not np.shares_memory(out, value)


def test_as_real_array_keeps_inf_and_nan_as_finite_array_rejects_them():
    arr = as_real_array([-np.inf, 1.0, np.nan], "u_min")
    assert np.isneginf(arr[0])
    assert np.isnan(arr[2])
    with pytest.raises(ValueError, match=r"`u_min` must be finite \(no NaN or inf\)"):
        as_finite_array([-np.inf, 1.0], "u_min")


@pytest.mark.parametrize("value", [[[1.0], [1.0, 2.0]], object(), {"a": 1}, None])
def test_non_numeric_input_is_a_type_error_naming_the_argument(value):
    with pytest.raises(TypeError, match=r"`S` must be numeric"):
        as_finite_array(value, "S")


@pytest.mark.parametrize(
    ("func", "args"),
    [
        (as_matrix, ("A",)),
        (as_time_major, ("S", None, 1)),
    ],
)
@pytest.mark.parametrize("value", [[[True]], [[1 + 1j]]])
def test_matrix_and_series_helpers_reject_bool_and_complex(func, args, value):
    with pytest.raises(TypeError, match=rf"`{args[0]}` must be numeric \(real, not"):
        func(value, *args)


@pytest.mark.parametrize(
    "value",
    [True, np.bool_(True), 1 + 0j, np.complex64(1.0), "0.5", b"1", np.array([0.5]), [0.5], None],
)
def test_check_real_and_nonnegative_reject_non_real_scalars(value):
    with pytest.raises(TypeError, match=r"`delta` must be a real number"):
        check_real(value, "delta")
    with pytest.raises(TypeError, match=r"`delta` must be a real number"):
        check_nonnegative(value, "delta")


@pytest.mark.parametrize(
    ("value", "expected"), [(0, 0.0), (np.int32(3), 3.0), (0.25, 0.25), (np.array(2.0), 2.0)]
)
def test_check_nonnegative_accepts_real_scalars(value, expected):
    out = check_nonnegative(value, "delta")
    assert type(out) is float
    assert out == expected


@pytest.mark.parametrize(
    ("value", "error", "match"),
    [
        (-0.1, ValueError, r"`delta` must be >= 0, got -0.1"),
        (np.nan, ValueError, r"`delta` must be finite, got nan"),
        (np.inf, ValueError, r"`delta` must be finite, got inf"),
    ],
)
def test_check_nonnegative_bad_values(value, error, match):
    with pytest.raises(error, match=match):
        check_nonnegative(value, "delta")


@pytest.mark.parametrize(
    ("value", "error", "match"),
    [
        (-1, ValueError, r"`seed` must be >= 0, got -1"),
        (np.int64(-5), ValueError, r"`seed` must be >= 0"),
        (1.5, TypeError, r"`seed` must be an int"),
        (True, TypeError, r"`seed` must be an int"),
        ("3", TypeError, r"`seed` must be an int"),
    ],
)
def test_seed_checks_name_the_seed(value, error, match):
    with pytest.raises(error, match=match):
        check_seed_or_generator(value)
    with pytest.raises(error, match=r"`seed` must be"):
        check_seed(value)


def test_seed_or_generator_passes_generators_and_none_through():
    rng = np.random.default_rng(0)
    assert check_seed_or_generator(rng) is rng
    assert check_seed_or_generator(None) is None
    assert check_seed_or_generator(np.uint8(7)) == 7
