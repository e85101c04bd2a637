"""The emulated dual-ported RAM block that GETMEM/SETMEM/SETBIT(S) and ``DP:`` M-variables share."""

from __future__ import annotations

import struct

DPRAM_BASE = 0x060000  # PMAC address of the first DPRAM word
DPRAM_BYTES = 16384  # 16 KB: PMAC addresses $060000-$060FFF, four host bytes each

_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")


class DpramError(ValueError):
    """An access outside the DPRAM block."""


class Dpram:
    """A byte block; the host addresses bytes, PMAC addresses 32-bit words of it."""

    def __init__(self, size: int = DPRAM_BYTES) -> None:
        self.data = bytearray(size)

    def contains(self, address: int) -> bool:
        """Whether PMAC address ``address`` lies in the block."""
        return 0 <= (address - DPRAM_BASE) * 4 < len(self.data)

    def read(self, offset: int, length: int) -> bytes:
        """``length`` bytes from host byte ``offset`` (GETMEM)."""
        self._check(offset, length)
        return bytes(self.data[offset : offset + length])

    def write(self, offset: int, payload: bytes) -> None:
        """Store ``payload`` at host byte ``offset`` (SETMEM)."""
        self._check(offset, len(payload))
        self.data[offset : offset + len(payload)] = payload

    def update_bits(self, offset: int, set_mask: int, clear_mask: int) -> None:
        """Set then clear bits of the 32-bit word at byte ``offset`` (SETBIT/SETBITS).

        Which word SETBIT(S) address is not documented in docs/PMAC.md **[unconfirmed]**: the
        emulator applies it to the word at byte offset wValue.
        """
        self._check(offset, 4)
        (word,) = _U32.unpack_from(self.data, offset)
        _U32.pack_into(self.data, offset, (word | set_mask) & ~clear_mask & 0xFFFFFFFF)

    def read_word(self, address: int, space: str) -> int:
        """The ``X``/``Y`` (16-bit) or ``DP``/``D`` (32-bit) view of PMAC address ``address``."""
        offset = (address - DPRAM_BASE) * 4
        if space in ("DP", "D"):
            return _U32.unpack_from(self.data, offset)[0]
        return _U16.unpack_from(self.data, offset + (2 if space == "X" else 0))[0]

    def write_word(self, address: int, space: str, value: int) -> None:
        """Store a word through the same view as :meth:`read_word`."""
        offset = (address - DPRAM_BASE) * 4
        if space in ("DP", "D"):
            _U32.pack_into(self.data, offset, value & 0xFFFFFFFF)
        else:
            _U16.pack_into(self.data, offset + (2 if space == "X" else 0), value & 0xFFFF)

    def _check(self, offset: int, length: int) -> None:
        if offset < 0 or length < 0 or offset + length > len(self.data):
            raise DpramError(f"DPRAM access {offset}+{length} outside 0..{len(self.data)}")
