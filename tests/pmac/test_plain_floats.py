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

# Plain characters, their neighbours in float()'s grammar (exponents, whitespace, "_",
# unicode digits, CR) and spellings float() reads that NUMBER does not.
lines = st.lists(st.one_of(
    st.text(alphabet="0123456789+-.", max_size=12),
    st.text(alphabet="0123456789+-.eE_ \r\t\n\u0661\u00e9x", max_size=8),
    st.from_regex(r"[+-]?[0-9]{0,330}\.?[0-9]{0,5}", fullmatch=True),
    st.sampled_from(["nan", "inf", "1e5", "1_0", " 1", "", ".", "-", "+.5", "7.", "-0", "1-2"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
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


def test_a_tuple_reads_as_a_list_does():
    assert plain_floats(("1", "-2.5")) == python_plain_floats(("1", "-2.5")) == [1.0, -2.5]


@pytest.mark.parametrize("bad", [["1", 2], ["\u00e9", None], [b"1"], 5, None])
def test_what_python_refuses_it_refuses_the_same_way(bad) -> None:
    with pytest.raises(TypeError):
        python_plain_floats(bad)
    with pytest.raises(TypeError):
        plain_floats(bad)
