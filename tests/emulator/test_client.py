"""umac_ctrl.pmac (the protocol engineer's client) against the emulator, for every builder and
every transport: in-process (sim://), TCP, UDP and serial over the pseudo-terminal."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from umac_ctrl.pmac import CycleExchange, Pmac, PmacError, commands, open_transport
from umac_ctrl.pmac.programs import PvtSpec, pvt_program, watchdog_defines

FIRMWARE = Path(__file__).resolve().parents[2] / "firmware_programs"
MOTORS = (1, 2, 3, 4, 5, 6)


@pytest.fixture(params=["sim", "tcp", "udp", "serial"])
def pmac(request, emu):
    if request.param == "sim":
        transport = open_transport("sim://", timeout_s=1.0, sim_peer=emu)
        server = None
    else:
        from hil_sim.servers import EmulatorServer

        server = EmulatorServer(emu, tcp=("127.0.0.1", 0), udp=("127.0.0.1", 0), pty=True)
        ends = server.start()
        url = {"tcp": f"tcp://{ends['tcp']}", "udp": f"udp://{ends['udp']}",
               "serial": f"serial://{ends['pty']}?baud=38400"}[request.param]  # fmt: skip
        transport = open_transport(url, timeout_s=2.0)
    p = Pmac(transport)
    yield p
    p.close()
    if server is not None:
        server.stop()


def test_identify(pmac):
    ident = pmac.identify()
    assert ident.version == "1.947" or ident.version.startswith("1.947")
    assert "EMULATED" in ident.type


def test_variables(pmac, emu):
    pmac.set_var("P", 100, 12.5)
    assert pmac.get_var("P", 100) == 12.5
    assert pmac.get_vars("P", 100, 102) == [12.5, 0.0, 0.0]
    pmac.set_var("I", 5, 2)
    assert emu.get_var("I", 5) == 2.0


def test_motor_commands(pmac, emu):
    pmac.command(commands.enable(1))
    assert emu.motor(1)["mode"] == "closed_loop"
    pmac.command(commands.open_loop(2, -5.5))
    assert emu.motor(2)["mode"] == "open_loop"
    emu.advance_ticks(1)
    assert emu.motor(2)["output_pct"] == -5.5
    pmac.command(commands.kill(2))
    assert emu.motor(2)["killed"]
    pos = pmac.query(commands.positions(MOTORS)).lines
    assert [float(x) for x in pos] == [emu.motor(n)["counts"] for n in MOTORS]
    assert len(pmac.query(commands.velocities(MOTORS)).lines) == 6
    assert len(pmac.query(commands.following_errors(MOTORS)).lines) == 6
    status = pmac.query(commands.statuses([1])).lines[0]
    assert int(status, 16) >> 24 & (1 << 19)  # amplifier enabled (closed loop)


def test_m_variables(pmac):
    pmac.command(commands.define_m(162, "D", 0x8B))
    assert pmac.command(commands.m_definition(162)) == "D:$00008B"
    pmac.command(commands.define_m(131, "X", 0xB0, 21, 1))
    assert pmac.command(commands.m_definition(131)) == "X:$0000B0,21,1"
    assert pmac.get_var("M", 131) == 0.0


def test_control_characters(pmac, emu):
    pmac.command(commands.enable(1))
    pmac.abort_all()
    pmac.kill_all()
    assert all(emu.motor(n)["killed"] for n in range(1, 9))
    for ch in commands.CONTROL_READS:
        assert len(pmac.query(commands.control(ch)).lines) == 1


def test_cycle_exchange(pmac, emu):
    xch = CycleExchange(MOTORS, 1000, 1001)
    for cmd in xch.setup_commands():
        pmac.command(cmd)
    emu.set_var("P", 1001, 41)
    out = np.array([1.5, -2.0, 0.0, 0.25, 0.0, -0.5])
    reading = pmac.exchange(xch, out, 42)
    assert not any(reading.amp_enabled)  # read before this line's #nO: all still killed
    assert emu.get_var("P", 1000) == 42
    assert reading.echo == 41
    assert list(reading.pos_counts) == [emu.motor(n)["counts"] for n in MOTORS]
    emu.advance_ticks(1)
    assert [emu.motor(n)["output_pct"] for n in MOTORS] == pytest.approx(out.tolist())
    assert all(pmac.exchange(xch, out, 43).amp_enabled)
    emu.command("#2K")  # a kill on the controller's side between two cycles
    assert pmac.exchange(xch, out, 44).amp_enabled == [n != 2 for n in MOTORS]


def test_download_and_verify_the_firmware_programs(pmac, emu):
    summary = pmac.download_file(FIRMWARE / "watchdog.pmc", defines=watchdog_defines(
        plc=1, heartbeat_var=1000, echo_var=1001, timeout_ms=50.0))  # fmt: skip
    assert summary.buffers == ("PLC 1",)
    pmac.download_file(FIRMWARE / "mvars.pmc")
    assert emu.command("M162->") == b"D:$00008B\r\x06"
    pmac.download_file(FIRMWARE / "pvt_template.pmc")
    assert emu.command("&1#6->") == b"1W\r\x06"
    pmac.set_var("I", 5, 2)
    assert not pmac.plc_enabled(1)
    pmac.enable_plc(1)
    assert pmac.plc_enabled(1)
    pmac.disable_plc(1)
    assert not pmac.plc_enabled(1)


def test_download_error_names_the_line(pmac):
    from umac_ctrl.pmac import DownloadError

    with pytest.raises(DownloadError) as info:
        pmac.download("OPEN PLC 7 CLEAR\nP1=1\nIF (P1 =\nCLOSE\n", source="bad.pmc")
    assert info.value.code == 3 and "bad.pmc:3" in str(info.value)
    pmac.unsafe("CLOSE", reason="test clean-up after a failed download")


def test_pvt_program_runs(pmac, emu):
    for n in MOTORS:
        pmac.command(commands.enable(n))
    emu.advance(0.3)
    start = np.array([emu.core.state.motors[n].cmd_pos for n in MOTORS])
    cpu = tuple(1.0 for _ in MOTORS)  # positions already in counts
    rows = np.array([start + k * 100.0 for k in (1, 2, 3)])
    text = pvt_program(2, PvtSpec(MOTORS, cpu), 100, rows, np.zeros_like(rows))
    pmac.download(text)
    pmac.run_program(1, 2)
    assert pmac.program_running(1)
    emu.advance(0.5)
    assert not pmac.program_running(1)
    assert [emu.core.state.motors[n].cmd_pos for n in MOTORS] == pytest.approx(start + 300.0)


def test_error_replies_raise(pmac):
    with pytest.raises(PmacError) as info:
        pmac.run_program(1, 99)
    assert info.value.code == 15
