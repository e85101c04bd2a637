"""The cycle reply's fast path (plain decimals, no regex) against its strict parse: for any
lines, the fast path either declines or gives bit for bit the strict parse's values, and it
never accepts what the strict parse refuses (so decode's errors are the strict parse's)."""

from __future__ import annotations

import struct

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from umac_ctrl.pmac import CycleExchange, PmacCommError
from umac_ctrl.pmac.codec import plain_floats

MOTORS = [1, 2, 3]
EXPECT = 3 * len(MOTORS) + 2

# Lines near the boundary of both grammars: signs, points, exponents, whitespace (CR among
# it), "_", unicode digits, nan/inf spellings and mantissas long enough to overflow.
line_text = st.one_of(
    st.text(alphabet="0123456789+-.", max_size=12),
    st.text(alphabet="0123456789+-.eE_ \r\t\n\u0661x", max_size=12),
    st.from_regex(r"[+-]?[0-9]{0,330}\.?[0-9]{0,5}", fullmatch=True),
    st.sampled_from(["nan", "inf", "-Infinity", "1e5", "1e500", "1_0", " 1", "1 ", "\r1"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)
replies = st.lists(line_text, min_size=EXPECT, max_size=EXPECT)


def bits(values: list[float]) -> bytes:
    return struct.pack(f"{len(values)}d", *values)


@settings(max_examples=1000, deadline=None)
@given(replies)
@example(["1"] * EXPECT)
@example(["-0"] * EXPECT)
@example(["1\r2"] + ["1"] * (EXPECT - 1))  # a CR inside a line: the join has one too many
@example(["\r5"] + ["1"] * (EXPECT - 1))  # float() strips the CR, NUMBER does not
@example(["."] + ["1"] * (EXPECT - 1))
@example(["1" * 400] + ["1"] * (EXPECT - 1))
def test_fast_path_declines_or_agrees_bit_for_bit(lines: list[str]) -> None:
    xch = CycleExchange(MOTORS, 1000, 1001)
    fast = plain_floats(lines)
    try:
        strict = xch._strict_values(lines)
    except PmacCommError:
        assert fast is None
        return
    assert fast is None or bits(fast) == bits(strict)


@pytest.mark.parametrize("line", ["1e5", "1.5E-03", "+.5", "7."])  # strict, strict, fast, fast
def test_exponents_and_plain_forms_decode_alike(line: str) -> None:
    xch = CycleExchange(MOTORS, 1000, 1001)
    lines = ["1"] * 3 + [line] * 6 + ["4", "5"]
    reading = xch.decode(lines, 5)
    assert reading.pos_counts == [float(line)] * 3
    assert reading.vel_counts == [float(line)] * 3 and reading.echo == 4


@pytest.mark.parametrize("amps", [["1", "1", "1"], ["1.0", "1", "+1"], ["0", "1", "1"],
                                  ["1e0", "1", "0"], ["0", "0", "0"]])
def test_amplifier_bits_in_any_spelling(amps: list[str]) -> None:
    xch = CycleExchange(MOTORS, 1000, 1001)
    xch.decode(["0"] * 3 + ["2"] * 8, 2)  # a reading with every amplifier off first
    reading = xch.decode([*amps, "7", "8", "9", "0", "0", "0", "4", "5"], 5)
    assert reading.amp_enabled == [float(a) == 1.0 for a in amps]
    assert reading.pos_counts == [7.0, 8.0, 9.0] and reading.echo == 4


@pytest.mark.parametrize("amps", [["2", "1", "1"], ["1", "1", "0.5"]])
def test_a_bad_amplifier_bit_leaves_the_reading(amps: list[str]) -> None:
    xch = CycleExchange(MOTORS, 1000, 1001)
    xch.decode(["1"] * 3 + ["2"] * 8, 2)
    with pytest.raises(PmacCommError, match="neither 0 nor 1"):
        xch.decode([*amps, "7", "8", "9", "0", "0", "0", "4", "5"], 5)
    assert all(xch.reading.amp_enabled) and xch.reading.pos_counts == [2.0] * 3
