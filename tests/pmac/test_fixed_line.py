"""The compiled writing of the cycle line (src/umac_ctrl/_pmactext.c) gives the Python
reference's text for every float — exact ties, signed zeros, subnormals, values past its
exact path, NaN and the infinities — and refuses what it refuses: the loop's encode writes
every cycle's line through it."""

from __future__ import annotations

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from umac_ctrl.compiled import text_kernels
from umac_ctrl.pmac.codec import fixed_line, python_fixed_line

PARTS = ("M139 #1O", "#2O", " P1000=", " #1P")
TIES = [0.5, 1.5, 2.5, -0.5, -2.5, 0.125, 0.375, -0.625, 0.00005, 0.00015, 1.00005, 99.99995]
EDGES = [0.0, -0.0, 5e-324, -5e-324, 1e-300, 4.9999e-5, 5.0001e-5, -100.0, 100.0,
         12.3456, -3.2, 2.0**31 - 1, 2.0**31 - 0.00005, 2.0**31, -(2.0**31), 2.0**53, 1e22,
         1e300, float("inf"), float("-inf"), float("nan"), 0.1 + 0.2]


def test_the_kernel_is_what_the_loop_encodes_with():
    assert text_kernels is not None  # the README's install builds it
    assert fixed_line is text_kernels.fixed_line


@pytest.mark.parametrize("decimals", range(5))
@pytest.mark.parametrize("value", TIES + EDGES)
def test_ties_and_edges_are_written_as_in_python(value: float, decimals: int) -> None:
    assert fixed_line(PARTS, [value, -value], decimals, 7) == python_fixed_line(
        PARTS, [value, -value], decimals, 7)


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True),
                min_size=2, max_size=2),
       st.integers(0, 4), st.integers(-(2**70), 2**70))
@example([1.0, 2.0], 4, 2**35 - 1)
def test_every_float_and_int_is_written_as_in_python(values: list[float], decimals: int,
                                                      last: int) -> None:
    assert fixed_line(PARTS, values, decimals, last) == python_fixed_line(
        PARTS, values, decimals, last)


@given(st.floats(-100.0, 100.0), st.integers(0, 4))
def test_the_outputs_range_is_written_as_in_python(value: float, decimals: int) -> None:
    assert fixed_line(PARTS, [value, value / 3], decimals, 0) == python_fixed_line(
        PARTS, [value, value / 3], decimals, 0)


def test_an_int_subclass_and_int_values_are_written_as_in_python() -> None:
    assert fixed_line(PARTS, [1, True], 2, True) == python_fixed_line(PARTS, [1, True], 2, True)
    assert fixed_line(PARTS, [1, -2], 2, True) == "M139 #1O1.00#2O-2.00 P1000=1 #1P"


@pytest.mark.parametrize(("parts", "values", "last", "error"), [
    (PARTS, [1.0], 0, ValueError),            # a part too many
    (PARTS, [1.0, 2.0, 3.0], 0, ValueError),  # a value too many
    (PARTS, [1.0, 2.0], 1.0, ValueError),     # f"{1.0:d}"
    (PARTS, [1.0, "2"], 0, (TypeError, ValueError)),
    (PARTS, [1.0, None], 0, TypeError),
    (("a", 1, "b", "c"), [1.0, 2.0], 0, TypeError),
])
def test_what_python_refuses_it_refuses(parts, values, last, error) -> None:
    with pytest.raises(error):
        python_fixed_line(parts, values, 4, last)
    with pytest.raises(error):
        fixed_line(parts, values, 4, last)


@pytest.mark.parametrize("decimals", [-1, 5])
def test_the_kernel_takes_0_to_4_decimals(decimals: int) -> None:
    with pytest.raises(ValueError):
        fixed_line(PARTS, [1.0, 2.0], decimals, 0)


def test_a_line_longer_than_the_kernel_s_own_array_is_written_whole() -> None:
    parts = ("M" * 600, "#2O" * 200, " P1000=", " #1P" * 100)
    values = [1e300, -(2.0**60)]
    line = fixed_line(parts, values, 4, 10**30)
    assert line == python_fixed_line(parts, values, 4, 10**30)
    assert len(line) > 1500
