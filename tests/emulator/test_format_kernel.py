"""The compiled number printing (src/umac_ctrl/_pmactext.c) gives the Python reference's text
for every float — integers, the 12-digit cut, exponents, small values in fixed point, signed
zeros, subnormals, NaN and the infinities — and refuses what it refuses."""

from __future__ import annotations

import sys

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hil_sim.framing import format_value, python_format_value
from umac_ctrl.compiled import text_kernels

EDGES = [0.0, -0.0, 1.0, -1.0, 0.5, -4.5, 1234.5678, 1e-4, 9.99e-5, 1e-5, 1.5e-5, 1e-7, 1e-12,
         4e-13, 5e-13, 6e-13, 1e-13, 5e-324, -5e-324, sys.float_info.min, 0.1 + 0.2,
         123456789012.345, 999999999999.5, 1e12, 1e15 - 1, 1e15 - 0.5, -(1e15 - 1), 1e15,
         -1e15, 1e15 + 0.5, 2.0**53, 1e300, -1e300, sys.float_info.max, float("inf"),
         float("-inf"), float("nan"), 4194304.0 * 29.79, -20.86 / 3]


def test_the_kernel_is_what_the_emulator_prints_with():
    assert text_kernels is not None  # the README's install builds it
    assert format_value is text_kernels.format_value


@pytest.mark.parametrize("value", EDGES)
def test_the_edges_print_as_in_python(value):
    assert format_value(value) == python_format_value(value)


@given(st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True))
def test_every_float_prints_as_in_python(value):
    assert format_value(value) == python_format_value(value)


@given(st.integers(min_value=-(10**18), max_value=10**18) | st.booleans())
def test_ints_print_as_in_python(value):
    assert format_value(value) == python_format_value(value)


@pytest.mark.parametrize("value", ["1", None, [1.0], 10**400])
def test_what_python_refuses_it_refuses_the_same_way(value):
    with pytest.raises((TypeError, OverflowError)) as python:
        python_format_value(value)
    with pytest.raises(python.type):
        format_value(value)
