"""The memory map M-variables point into: motor registers, the DPRAM block, user memory.

Motor n's registers sit at the Turbo addresses of the Software Reference's suggested
M-variables, motor blocks $80 apart (motor 1 shown):

=============  ===========================================  =========================
address        register                                     units
=============  ===========================================  =========================
D:$000088      commanded position (M161)                    1/(Ixx08·32) count
D:$00008B      actual position (M162)                       1/(Ixx08·32) count
X:$00009D      actual velocity (M166, 24-bit signed)        1/(Ixx09·32) count/cycle
X:$0000BF      filter output in bits 8..23 (M168, 16-bit S) 16-bit DAC units
D:$0000D3      following error (emulator choice)            1/(Ixx08·32) count
X:$0000B0      motor status word 1 (M130–M139 bits)         —
Y:$0000C0      motor status word 2 (M140–M145 bits)         —
=============  ===========================================  =========================

Mxx68 is the Turbo Software Reference's suggested "filter output (16-bit DAC bits)",
X:$0000BF,8,16,S for motor 1 (docs/emulator-factory-state.md names the sources); $0000B9 is
Mxx75, the actual quadrature current, which the emulator does not model. Motors 9–32 have no
servo: their registers read zero (hil_sim.state.ControllerState.motor).

Coordinate system n's first status word is X:$002040+$100·(n−1) (bit 0: a program runs,
bit 3: feed hold — the emulator's choice of bits), the first word of ``&n??``.
PLC n's control word is Y:$003100+n; bit 22 is set while the PLC is disabled (not running).

Motor and PLC registers are read-only here: writes to them are ignored, as the servo owns them.
The DPRAM block ($060000 onwards) is shared with GETMEM/SETMEM: ``Y:`` is the low 16 bits of
the 32-bit host word at byte offset 4·(address − $060000), ``X:`` the high 16, ``DP:`` all 32
(little-endian). Any other address is plain user memory that starts at zero.
"""

from __future__ import annotations

from hil_sim.dpram import Dpram
from hil_sim.state import (
    MAX_MOTORS,
    N_CS,
    N_PLC,
    ST1_ACTIVATED,
    ST1_AMP_ENABLED,
    ST1_DESIRED_VEL_ZERO,
    ST1_MOVE_TIMER,
    ST1_OPEN_LOOP,
    ST2_CS_ASSIGNED,
    ST2_FATAL_FE,
    ST2_HOME_COMPLETE,
    ST2_IN_POSITION,
    ControllerState,
    MDef,
    Motor,
    MotorMode,
)

MOTOR_BLOCK = 0x80
REG_CMD_POS = 0x08
REG_ACT_POS = 0x0B
REG_ACT_VEL = 0x1D
REG_STATUS1 = 0x30
REG_DAC = 0x3F
REG_STATUS2 = 0x40
REG_FOLLOW_ERR = 0x53
CS_STATUS_BASE = 0x002040
CS_BLOCK = 0x100
CS_RUNNING = 1 << 0
CS_HELD = 1 << 3
PLC_CONTROL_BASE = 0x003100
PLC_DISABLED = 1 << 22

_WORD = (1 << 24) - 1
_DWORD = (1 << 48) - 1


def status_words(state: ControllerState, m: Motor) -> tuple[int, int]:
    """The two 24-bit status words of motor ``m`` (bits in hil_sim.state); all zero for the
    unservoed motors 9–32, whose status the controller never updates."""
    if m.n not in state.motors:
        return 0, 0
    w1 = 0
    if state.ivar(100 * m.n) != 0:
        w1 |= ST1_ACTIVATED
    if m.mode is not MotorMode.CLOSED_LOOP:
        w1 |= ST1_OPEN_LOOP
    if m.mode is not MotorMode.KILLED:
        w1 |= ST1_AMP_ENABLED
    if m.cmd_vel == 0.0:
        w1 |= ST1_DESIRED_VEL_ZERO
    cs = state.motor_cs(m.n)
    if m.jogging or (cs is not None and cs.running):
        w1 |= ST1_MOVE_TIMER
    w2 = 0
    if cs is not None:
        w2 |= ST2_CS_ASSIGNED | ((cs.n - 1) << 20)
    if m.home_complete:
        w2 |= ST2_HOME_COMPLETE
    if m.fatal_fe:
        w2 |= ST2_FATAL_FE
    in_pos_band = state.ivar(100 * m.n + 28) / 16.0 or 10.0
    if (
        m.mode is MotorMode.CLOSED_LOOP
        and not w1 & ST1_MOVE_TIMER
        and abs(m.following_error) <= in_pos_band
    ):
        w2 |= ST2_IN_POSITION
    return w1, w2


def cs_status_word(state: ControllerState, n: int) -> int:
    """The first status word of coordinate system ``n``."""
    cs = state.cs[n]
    return (CS_RUNNING if cs.running else 0) | (CS_HELD if cs.held else 0)


def register(state: ControllerState, space: str, address: int) -> int | None:
    """The raw value of a motor or PLC register (48-bit for D:, 24-bit words otherwise), or None."""
    if space == "Y" and PLC_CONTROL_BASE <= address < PLC_CONTROL_BASE + N_PLC:
        return 0 if address - PLC_CONTROL_BASE in state.plc_enabled else PLC_DISABLED
    k, r = divmod(address - CS_STATUS_BASE, CS_BLOCK)
    if space == "X" and r == 0 and 0 <= k < N_CS:
        return cs_status_word(state, k + 1)
    n, reg = divmod(address, MOTOR_BLOCK)
    if not 1 <= n <= MAX_MOTORS:
        return None
    m = state.motor(n)
    pos_scale = state.ivar(100 * n + 8) * 32.0
    if reg in (REG_CMD_POS, REG_ACT_POS, REG_FOLLOW_ERR):
        value = {REG_CMD_POS: m.cmd_pos, REG_ACT_POS: m.actual, REG_FOLLOW_ERR: m.following_error}[
            reg
        ]
        raw = round(value * pos_scale) & _DWORD
        if space == "D":
            return raw
        return (raw >> 24) & _WORD if space == "X" else raw & _WORD
    if space == "X" and reg == REG_ACT_VEL:
        return round(m.velocity * state.ivar(100 * n + 9) * 32.0) & _WORD
    if space == "X" and reg == REG_DAC:
        dac = round(m.output_pct / 100.0 * state.ivar(100 * n + 69))
        return (dac & 0xFFFF) << 8
    if space == "X" and reg == REG_STATUS1:
        return status_words(state, m)[0]
    if space == "Y" and reg == REG_STATUS2:
        return status_words(state, m)[1]
    return None


def _signed(value: int, bits: int) -> int:
    return value - (1 << bits) if value & (1 << (bits - 1)) else value


def read_raw(state: ControllerState, dpram: Dpram, space: str, address: int) -> int:
    """The unsigned word at ``space:address`` (48 bits for D:, 24 for X:/Y:) — ``RH`` reads."""
    if dpram.contains(address):
        return dpram.read_word(address, space)
    raw = register(state, space, address)
    if raw is not None:
        return raw
    if space == "D":
        hi = state.memory.get(("X", address), 0)
        return (hi << 24) | state.memory.get(("Y", address), 0)
    return state.memory.get((space, address), 0)


def read_m(state: ControllerState, dpram: Dpram, d: MDef) -> float:
    """The value of an M-variable with definition ``d``."""
    if d.space in ("L", "F"):
        return float(state.memory.get((d.space, d.address), 0))
    word = read_raw(state, dpram, d.space, d.address)
    if d.space in ("DP", "D"):
        return float(_signed(word, 32 if dpram.contains(d.address) else 48))
    field_ = (word >> d.offset) & ((1 << d.width) - 1)
    return float(_signed(field_, d.width) if d.signed else field_)


def write_m(state: ControllerState, dpram: Dpram, d: MDef, value: float) -> None:
    """Store ``value`` through M-variable definition ``d`` (motor registers are read-only)."""
    if d.space in ("L", "F"):
        state.memory[(d.space, d.address)] = value
        return
    if dpram.contains(d.address):
        if d.space in ("DP", "D"):
            dpram.write_word(d.address, "DP", int(value) & 0xFFFFFFFF)
            return
        word = dpram.read_word(d.address, d.space)
        dpram.write_word(d.address, d.space, _insert(word, d, value) & 0xFFFF)
        return
    if register(state, d.space, d.address) is not None:
        return
    if d.space == "D":
        raw = int(value) & _DWORD
        state.memory[("X", d.address)] = raw >> 24
        state.memory[("Y", d.address)] = raw & _WORD
        return
    word = state.memory.get((d.space, d.address), 0)
    state.memory[(d.space, d.address)] = _insert(word, d, value) & _WORD


def _insert(word: int, d: MDef, value: float) -> int:
    mask = ((1 << d.width) - 1) << d.offset
    return (word & ~mask) | ((int(value) << d.offset) & mask)
