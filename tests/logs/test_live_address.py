"""``[HOST:]PORT`` for --live and logging.live: the forms accepted, loopback or not."""

from __future__ import annotations

import pytest

from umac_ctrl.logs.live_address import DEFAULT, LiveAddress, parse_live


@pytest.mark.parametrize(("value", "address"), [
    (True, LiveAddress("127.0.0.1", 8765)),
    (9000, LiveAddress("127.0.0.1", 9000)),
    ("0", LiveAddress("127.0.0.1", 0)),
    ("localhost:8765", LiveAddress("localhost", 8765)),
    ("10.0.0.5:1", LiveAddress("10.0.0.5", 1)),
    ("[::1]:65535", LiveAddress("::1", 65535)),
])
def test_accepted_forms(value, address):
    assert parse_live(value) == address
    assert parse_live(str(address)) == address  # what --live hands the config reads back


@pytest.mark.parametrize("value", [False, None, "", "host:", ":80", "a b:1", "65536", "-1",
                                   "::1:80", "x", 3.5, [8765], 70000])
def test_anything_else_names_the_expected_form(value):
    with pytest.raises(ValueError, match=r"expected \[HOST:\]PORT"):
        parse_live(value)


@pytest.mark.parametrize(("host", "loopback"), [
    ("127.0.0.1", True), ("127.1.2.3", True), ("::1", True), ("localhost", True),
    ("0.0.0.0", False), ("::", False), ("192.168.0.10", False), ("pc.example", False),
])
def test_loopback_is_127_8_or_v6_loopback_or_localhost(host, loopback):
    assert LiveAddress(host, 1).loopback is loopback
    assert DEFAULT.loopback
