"""The compiled reading of plain decimals (src/umac_ctrl/_pmactext.c) gives the Python
reference's values bit for bit, declines (None) exactly where it declines, and refuses what it
refuses: the loop's decode takes every cycle reply through it."""

from __future__ import annotations

import struct

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from umac_ctrl.compiled import text_kernels
from umac_ctrl.pmac.codec import plain_floats, python_plain_floats


@st.composite
def short_decimals(draw: st.DrawFn) -> str:
    """Decimals about the kernel's one-division path: up to 21 digits, leading zeros among
    them, integers about 2**53, the point anywhere."""
    whole = draw(st.one_of(st.integers(0, 10**20), st.integers(2**53 - 3, 2**53 + 3)))
    digits = str(whole).zfill(draw(st.integers(1, 21)))
    cut = draw(st.integers(0, len(digits)))
    sign = draw(st.sampled_from(["", "-", "+"]))
    return f"{sign}{digits[:cut]}.{digits[cut:]}" if draw(st.booleans()) else sign + digits


# Plain characters, their neighbours in float()'s grammar (exponents, whitespace, "_",
# unicode digits, CR) and spellings float() reads that NUMBER does not.
lines = st.lists(st.one_of(
    st.text(alphabet="0123456789+-.", max_size=12),
    st.text(alphabet="0123456789+-.eE_ \r\t\n\u0661\u00e9x", max_size=8),
    st.from_regex(r"[+-]?[0-9]{0,330}\.?[0-9]{0,5}", fullmatch=True),
    st.sampled_from(["nan", "inf", "1e5", "1_0", " 1", "", ".", "-", "+.5", "7.", "-0", "1-2"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    short_decimals(),
), max_size=20)


def same(a: list[float] | None, b: list[float] | None) -> bool:
    if a is None or b is None:
        return a is b
    return struct.pack(f"{len(a)}d", *a) == struct.pack(f"{len(b)}d", *b)


def test_the_kernel_is_what_the_loop_decodes_with():
    assert text_kernels is not None  # the README's install builds it
    assert plain_floats is text_kernels.plain_floats


@settings(max_examples=2000, deadline=None)
@given(lines)
@example([])
@example(["1"] * 20)
@example(["9" * 400, "1"])  # overflows to inf in both; decode refuses it later
@example(["1", "\r"])
def test_the_values_and_the_declines_are_the_reference_s(text: list[str]) -> None:
    assert same(plain_floats(text), python_plain_floats(text))


@pytest.mark.parametrize("text", [
    "9007199254740992", "9007199254740993", "-9007199254740993", "0.9007199254740993",
    "1234567890123456789", "12345678901234567890", "0.1", "-0", "-0.0", "+.5", "7.",
    "0000000000000000000.1", "0.000000000000000001", "0.0000000000000000001", "1." + "0" * 18,
    "0.3" + "3" * 18, "-." + "9" * 19,
    str(2**64 + 5), "1844674407370955.1621"])  # 20 digits that wrap a 64-bit integer to 5
def test_the_edges_of_the_one_division_path(text: str) -> None:
    assert same(plain_floats([text]), [float(text)])


def test_a_tuple_reads_as_a_list_does():
    assert plain_floats(("1", "-2.5")) == python_plain_floats(("1", "-2.5")) == [1.0, -2.5]


@pytest.mark.parametrize("bad", [["1", 2], ["\u00e9", None], [b"1"], 5, None])
def test_what_python_refuses_it_refuses_the_same_way(bad) -> None:
    with pytest.raises(TypeError):
        python_plain_floats(bad)
    with pytest.raises(TypeError):
        plain_floats(bad)
