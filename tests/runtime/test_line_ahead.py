"""The request line of cycle k is written right after cycle k-1's control (service
``_line_ahead``), so that the exchange at the deadline begins with the send. What the emulator
receives at each cycle must still be exactly that cycle's heartbeat with the outputs of the last
control before it, also after cycles skipped for a late reply. Checked in virtual time."""

from __future__ import annotations

import re

import pytest

from umac_ctrl.config import default_config_path, load_config
from umac_ctrl.logs.reader import read_log
from umac_ctrl.runtime.stepped import SteppedLink, make_emulator, stepped_run

_OUTPUT = re.compile(r"#\d+O(-?[0-9.]+)")


@pytest.fixture(scope="module")
def cfg():
    return load_config(default_config_path())


def test_each_line_carries_its_heartbeat_and_the_outputs_of_the_control_before(cfg, tmp_path):
    emu = make_emulator(cfg)
    link = SteppedLink(emu, heartbeat_var=cfg.safety.heartbeat_var)
    heartbeat = re.compile(rf"P{cfg.safety.heartbeat_var}=(\d+)")
    sent: list[tuple[int, list[str]]] = []
    handle = emu.handle_request

    def recording(packet: bytes) -> bytes:
        text = packet[8:].decode("latin-1")
        if (hb := heartbeat.search(text)) is not None and "O" in text:
            sent.append((int(hb.group(1)), _OUTPUT.findall(text)))
        return handle(packet)

    emu.handle_request = recording
    # One reply 2.5 periods late: the loop skips the deadlines it passed.
    link.at_cycle(100, lambda lk: setattr(lk.faults, "delay_ms", 2.5))
    link.at_cycle(101, lambda lk: setattr(lk.faults, "delay_ms", 0.0))
    log_path = tmp_path / "run.mcap"
    result = stepped_run(cfg, link=link, duration=0.3, log_path=log_path)
    assert result.completed and result.loop["comm_failures"] == 0
    assert result.loop["missed"] >= 1
    log = read_log(log_path)
    cycles = log.control["cycle"].astype(int).tolist()
    outputs = {k: [f"{v:.4f}" for v in row]
               for k, row in zip(cycles, log.control["out_pct"], strict=True)}
    heartbeats = [hb for hb, _pct in sent]
    assert heartbeats == sorted(set(heartbeats)) and set(cycles) <= set(heartbeats)
    skipped = 0
    for hb, pct in sent[1:]:
        before = max(k for k in cycles if k < hb)
        skipped += before != hb - 1
        assert pct == outputs[before], hb
    assert skipped >= 1  # a line rewritten for a later heartbeat than it was written for


def test_outputs_the_guard_refuses_are_not_written_ahead():
    """The line is then written at the deadline, where the guard refuses it before anything is
    sent (``Pmac.exchange``), as before lines were written ahead."""
    from umac_ctrl.pmac import CycleExchange
    from umac_ctrl.pmac.errors import GuardError
    from umac_ctrl.runtime.service import _line_ahead

    xch = CycleExchange([1, 2, 3, 4, 5, 6], 1000, 1001)
    good = [1.5, -2.0, 0.0, 100.0, -100.0, 0.25]
    assert _line_ahead(xch, good, 7) == xch.encode(good, 7)
    for bad in ([150.0, *good[1:]], [float("nan"), *good[1:]], good[:5]):
        assert _line_ahead(xch, bad, 8) is None
        with pytest.raises(GuardError):
            xch.encode(bad, 8)
