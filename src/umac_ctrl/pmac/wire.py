"""Turbo PMAC Ethernet and serial wire constants (docs/PMAC.md), shared with the emulator.

Only constants live here, so that ``hil_sim`` may import them without importing any of the
client's behaviour.
"""

from __future__ import annotations

import struct
from enum import IntEnum

DEFAULT_PORT = 1025

# 8-byte request header: RequestType u8, Request u8, wValue u16, wIndex u16, wLength u16,
# all multi-byte fields big-endian.
HEADER = struct.Struct(">BBHHH")
HEADER_SIZE = HEADER.size
MAX_REQUEST_DATA = 1492
MAX_REPLY_PACKET = 1400
MAX_WRITEBUFFER_DATA = 1024
GETBUFFER_ASK = 2048

VR_DOWNLOAD = 0x40  # host -> PMAC
VR_UPLOAD = 0xC0  # PMAC -> host


class Request(IntEnum):
    """Request codes of the Ethernet protocol."""

    SENDLINE = 0xB0
    GETLINE = 0xB1
    FLUSH = 0xB3
    GETMEM = 0xB4
    SETMEM = 0xB5
    SETBIT = 0xBA
    SETBITS = 0xBB
    PORT = 0xBE
    GETRESPONSE = 0xBF
    READREADY = 0xC2
    CTRL_RESPONSE = 0xC4
    GETBUFFER = 0xC5
    WRITEBUFFER = 0xC6
    FWDOWNLOAD = 0xCB
    IPADDRESS = 0xE0


# Framing bytes.
NUL = 0x00
STX = 0x02
ACK = 0x06
BEL = 0x07
LF = 0x0A
CR = 0x0D
FLUSH_ACK = 0x40  # '@', what real controllers answer to FLUSH


class Ctrl(IntEnum):
    """Control characters of the command language (sent without CR)."""

    ABORT_ALL = 0x01  # ^A
    STATUS = 0x02  # ^B
    DISABLE_PLCS = 0x04  # ^D
    FOLLOWING_ERRORS = 0x06  # ^F
    KILL_ALL = 0x0B  # ^K
    FEED_HOLD = 0x0F  # ^O
    POSITIONS = 0x10  # ^P
    VELOCITIES = 0x16  # ^V
    CANCEL = 0x18  # ^X
    SERIAL_PORT = 0x1A  # ^Z


# WRITEBUFFER reply: 4 bytes; byte 3 status (0x00 OK, 0x80 error), byte 2 ERR number,
# bytes 1..0 line number, most significant first.
WRITEBUFFER_OK = 0x00
WRITEBUFFER_ERROR = 0x80
# Unpacks the 4 reply bytes as (line, err, status): bytes 1..0 hold the line number with
# byte 1 the most significant [unconfirmed byte order], byte 2 the ERR number, byte 3 the status.
# The line number is the 1-based index of the failing line within that packet [unconfirmed].
WRITEBUFFER_STATUS = struct.Struct("<HBB")
# Lines in a WRITEBUFFER packet are each terminated by one NUL [unconfirmed: "NUL-separated"];
# a reader should split on NUL and ignore empty pieces, which accepts both readings.
WRITEBUFFER_LINE_END = b"\x00"

# Turbo memory map facts used by the client [unconfirmed, Turbo Software Reference / vendor
# forum]: PLC n's control word is Y:$003100+n; bit 22 set means the PLC is disabled.
PLC_CONTROL_BASE = 0x003100
PLC_DISABLED_BIT = 22
# Coordinate system n's status block starts at X:$002040 + $100*(n-1); bit 0 of the first
# word of the `&n??` reply is "program running" [unconfirmed].
CS_STATUS_RUNNING_BIT = 0
# Motor n's register block starts at $80*n; its first status word is X:$80*n + $30
# (X:$0000B0 for motor 1), bit 19 "amplifier enabled", read through Mn39 as in
# firmware_programs/mvars.pmc [unconfirmed: Turbo Software Reference's suggested M-variables].
MOTOR_BLOCK = 0x80
MOTOR_STATUS1_REG = 0x30
AMP_ENABLED_BIT = 19
AMP_ENABLED_MVAR = 39  # motor n's M-variable is 100*n + 39

# Servo clock (docs/PMAC.md "Clocks and scaling"): I10 = 8388608 / servo-kHz.
DEFAULT_SERVO_HZ = 2258.6
I10_NUMERATOR = 8388608
COUNTS_PER_TURN_22BIT = 1 << 22

ERROR_MEANINGS: dict[int, str] = {
    1: "command not allowed while a program is running",
    2: "password error",
    3: "data error or unrecognised command",
    4: "illegal character, parity or framing error",
    5: "command not allowed unless a buffer is open",
    6: "no room in buffer for command",
    7: "buffer already in use",
    8: "MACRO auxiliary communications error",
    9: "program structural error",
    10: "both overtravel limits set for a motor in the coordinate system",
    11: "previous move not completed",
    12: "a motor in the coordinate system is open-loop",
    13: "a motor in the coordinate system is not activated",
    14: "no motors in the coordinate system",
    15: "not pointing to a valid program buffer",
    16: "running an improperly structured program",
    17: "trying to resume after H or Q with motors out of stopped position",
    18: "attempt to perform a phase reference without a phase clock",
    19: "illegal position-change command while moves stored in CCBUFFER",
}
