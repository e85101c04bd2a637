"""The emulator's factory I-variables: the Turbo PMAC2 listing's, except the listed differences."""

from __future__ import annotations

import re

from factory_differences import FACTORY_DIFFERENCES, FACTORY_LISTING, listing_ivars

from hil_sim.state import default_ivars
from hil_sim.turbo_factory import HEX_IVARS, format_ivar


def test_factory_state_is_the_listing_except_the_documented_differences(cfg):
    assert cfg.plant.servo_hz == 2258.6  # FACTORY_DIFFERENCES' I10
    want = listing_ivars(FACTORY_LISTING)
    assert set(want) == set(range(8192))
    want.update(FACTORY_DIFFERENCES)
    got = default_ivars(cfg.plant.servo_hz)
    assert {n: got.get(n, 0.0) for n in range(8192)} == want


def test_address_type_ivariables_are_the_listings_hex_ones():
    listed = set(map(int, re.findall(r"^;?I(\d+)=\$", FACTORY_LISTING.read_text(), re.M)))
    assert listed == HEX_IVARS
    assert len(listed) == 838
    assert format_ivar(124, 0x40001) == "$40001"
    assert format_ivar(20, 0) == "$0"
    assert format_ivar(130, 2000) is None  # Kp prints in decimal


def test_factory_reset_answers_the_factory_values(emu):
    emu.command("I124=$20001 I130=1 $$$***")
    emu.command("I3=2")
    assert emu.command("I124 I102 I20 I130 I10 I68 I5") == (
        b"$1\r$78202\r$0\r2000\r3714074\r15\r0\r\x06"
    )


def test_writes_take_either_form_and_read_back_in_hex(emu):
    for write in ("I124=$20001", "I124=131073"):
        assert emu.command(write) == b"\x06"
        assert emu.command("I124") == b"$20001\r\x06"
    assert emu.command("I130=$10 I130") == b"16\r\x06"  # hex writes to a decimal variable
