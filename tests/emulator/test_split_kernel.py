"""The compiled cut of a host line into shape and numbers (src/umac_ctrl/_pmactext.c) gives
the Python reference's for every line: the slot letters with and without a number after
them, signs, points, digits in every position, characters beyond ASCII, more slots than the
kernel's first array holds, and a NUL of the line's own (no shape)."""

from __future__ import annotations

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from hil_sim.plans import python_split_slots, split_slots
from umac_ctrl.compiled import text_kernels

CYCLE = ("M139 M239 M339 M439 M539 M639 #1O12.3456#2O-0.5#3O.25#4O7.#5O0#6O-100.0000 "
         "P1000=12345 #1P#2P#3P#4P#5P#6P #1V#2V#3V#4V#5V#6V P1001 P1000")


def test_the_kernel_is_what_the_plans_cut_with():
    assert text_kernels is not None  # the README's install builds it
    assert split_slots is text_kernels.split_slots


@settings(max_examples=3000, deadline=None)
@given(st.text(alphabet="=Oo-.0123456789 #PMVx\u00e9\u0100\U0001f600", max_size=40)
       | st.text(max_size=20))
@example(CYCLE)
@example("#1O12.34.5 O. O-.5 O--5 =O5 o7 P1=- x=. O1.")
@example("")
@example("P1=5\x00P2=6")
@example("".join(f"P{i}={i}.5 #{i}O-{i} " for i in range(40)))
@example("\U0001f600P1=5 \u00e9O7.25")
def test_the_parts_are_the_reference_s(line: str) -> None:
    assert split_slots(line) == python_split_slots(line)


def test_the_shape_has_a_hole_for_each_number_and_none_for_a_nul_of_its_own() -> None:
    shape, values = split_slots(CYCLE)
    assert shape == ("M139 M239 M339 M439 M539 M639 #1O\x00#2O\x00#3O\x00#4O\x00#5O\x00#6O\x00 "
                     "P1000=\x00 #1P#2P#3P#4P#5P#6P #1V#2V#3V#4V#5V#6V P1001 P1000")
    assert values == ["12.3456", "-0.5", ".25", "7.", "0", "-100.0000", "12345"]
    assert split_slots("P1=5\x00") == (None, [])


@pytest.mark.parametrize("bad", [b"P1=5", None, 5])
def test_what_is_not_text_it_refuses(bad) -> None:
    with pytest.raises(TypeError):
        python_split_slots(bad)
    with pytest.raises(TypeError):
        split_slots(bad)
