"""Checksums used by the Unitree wire formats.

Hand-written (a few lines each) rather than a dependency: both are table-driven textbook CRCs,
and their exact word order and bit order are the part that matters; the tests pin them to
byte-exact frames checked against the vendor library.
"""

from __future__ import annotations

import array
import binascii
import struct


def _table_crc32_msb(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        c = byte << 24
        for _ in range(8):
            c = ((c << 1) ^ poly) if c & 0x80000000 else (c << 1)
        table.append(c & 0xFFFFFFFF)
    return tuple(table)


_CRC32_TABLE = _table_crc32_msb(0x04C11DB7)


_BITREV_BYTE = bytes(int(f"{b:08b}"[::-1], 2) for b in range(256))


def _bitrev32(x: int) -> int:
    # Reverse the byte order and the bits in each byte: the 32 bits reversed.
    return int.from_bytes(x.to_bytes(4, "little").translate(_BITREV_BYTE), "big")


def unitree_crc32(data: bytes) -> int:
    """Unitree legged-SDK CRC over `data` (length a multiple of 4).

    The frame is read as little-endian 32-bit words, each fed most-significant bit first into
    CRC-32 poly 0x04C11DB7, init 0xFFFFFFFF, no reflection, no final XOR; i.e. CRC-32/MPEG-2 over
    the bytes with each 4-byte group reversed.

    Computed with zlib's reflected CRC-32 (C speed): a non-reflected CRC equals the bit-reversed
    reflected CRC of the bit-reversed input. `unitree_crc32_reference` is the plain definition.
    """
    words = array.array("I", data[: len(data) // 4 * 4])
    if words.itemsize != 4:  # pragma: no cover - exotic platforms
        return unitree_crc32_reference(data)
    words.byteswap()
    reflected = binascii.crc32(words.tobytes().translate(_BITREV_BYTE), 0) ^ 0xFFFFFFFF
    return _bitrev32(reflected)


class LastCrc:
    """`unitree_crc32` that remembers its last input and answer; one per frame type.

    In lock-step simulation the stand-in computes a frame's CRC to send it and the driver
    computes it again over the same bytes a few microseconds later to check it: comparing two
    1 kB byte strings is a `memcmp` (tens of ns), the CRC several microseconds. Sound because
    the CRC is a pure function of the bytes; only `bytes` are remembered (a bytearray could
    change after the call), and the slot is swapped as one tuple, so concurrent callers at
    worst miss it. Over UDP the two sides live in different processes and it simply misses.
    """

    def __init__(self) -> None:
        self._slot: tuple[bytes, int] = (b"", unitree_crc32(b""))

    def __call__(self, data: bytes) -> int:
        last, crc = self._slot
        if data == last:
            return crc
        crc = unitree_crc32(data)
        if type(data) is bytes:
            self._slot = (data, crc)
        return crc


def unitree_crc32_reference(data: bytes) -> int:
    """The textbook bitwise-table form of `unitree_crc32` (slow; the tests compare both)."""
    n = len(data) // 4
    words = struct.unpack_from(f"<{n}I", data)
    crc = 0xFFFFFFFF
    table = _CRC32_TABLE
    for w in words:
        for shift in (24, 16, 8, 0):
            crc = ((crc << 8) & 0xFFFFFFFF) ^ table[((crc >> 24) ^ (w >> shift)) & 0xFF]
    return crc


def unitree_crc32_encrypted(crc: int) -> int:
    """The "encrypted" CRC form the vendor receiver also accepts: ROR32(crc ^ 0xEDCAB9DE, 8)."""
    x = (crc ^ 0xEDCAB9DE) & 0xFFFFFFFF
    return ((x >> 8) | (x << 24)) & 0xFFFFFFFF


def _table_crc16_reflected(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        c = byte
        for _ in range(8):
            c = (c >> 1) ^ poly if c & 1 else c >> 1
        table.append(c)
    return tuple(table)


_KERMIT_TABLE = _table_crc16_reflected(0x8408)


def crc16_kermit(data: bytes) -> int:
    """CRC-16/KERMIT: reflected poly 0x8408 (0x1021), init 0, no final XOR. Check "123456789" -> 0x2189."""
    crc = 0
    table = _KERMIT_TABLE
    for b in data:
        crc = (crc >> 8) ^ table[(crc ^ b) & 0xFF]
    return crc
