"""Wire-time math for Protocol 2.0 on a half-duplex 8N1 line: bytes and seconds per packet.

Everything that decides a timeout or a budget starts here, so the figures the benchmark
quotes as the "ceiling" and the timeouts the driver arms come from the same formulas.
Byte counts are before byte stuffing (stuffing only adds bytes when a payload happens to
contain FF FF FD, which goal positions in 0..4095 never do).
"""

from __future__ import annotations

from dataclasses import dataclass

BITS_PER_BYTE = 10  # start + 8 data + stop

HEADER_BYTES = 7  # FF FF FD 00 ID LEN_L LEN_H
CRC_BYTES = 2


def byte_time_s(baud: int) -> float:
    return BITS_PER_BYTE / float(baud)


def sync_write_bytes(n: int, data_len: int = 4) -> int:
    """SYNC_WRITE: header, INST, address(2), length(2), n x (ID + data), CRC."""
    return HEADER_BYTES + 1 + 4 + n * (1 + data_len) + CRC_BYTES


def sync_read_request_bytes(n: int) -> int:
    """SYNC_READ / FAST_SYNC_READ instruction: header, INST, address(2), length(2), IDs, CRC."""
    return HEADER_BYTES + 1 + 4 + n + CRC_BYTES


def status_bytes(data_len: int) -> int:
    """One status packet: header, INST 0x55, ERROR, data, CRC."""
    return HEADER_BYTES + 1 + 1 + data_len + CRC_BYTES


def sync_read_reply_bytes(n: int, data_len: int = 4) -> int:
    return n * status_bytes(data_len)


def fast_sync_read_reply_bytes(n: int, data_len: int = 4) -> int:
    """FAST_SYNC_READ: one packet; per servo ERROR, ID, data, CRC (the last CRC ends it)."""
    return HEADER_BYTES + 1 + n * (2 + data_len + CRC_BYTES)


def read_request_bytes() -> int:
    return HEADER_BYTES + 1 + 4 + CRC_BYTES


def write_request_bytes(data_len: int) -> int:
    return HEADER_BYTES + 1 + 2 + data_len + CRC_BYTES


def ping_bytes() -> tuple[int, int]:
    """(instruction, status) bytes of a PING."""
    return HEADER_BYTES + 1 + CRC_BYTES, status_bytes(3)


@dataclass(frozen=True)
class CycleWire:
    """Wire time of one write + read cycle for n servos (seconds), and its ceiling rate."""

    n: int
    baud: int
    fast: bool
    return_delay_s: float
    write_s: float
    read_s: float

    @property
    def total_s(self) -> float:
        return self.write_s + self.read_s

    @property
    def ceiling_hz(self) -> float:
        return 1.0 / self.total_s


def cycle_wire(
    n: int, baud: int, *, fast: bool = True, return_delay_s: float = 0.0, data_len: int = 4
) -> CycleWire:
    """The computed ceiling: bytes on the wire plus each reply's Return Delay Time.

    Servo processing time and USB latency are not included; a fast sync read pays the
    return delay once (the reply is one packet), a plain sync read once per servo.
    """
    bt = byte_time_s(baud)
    write_s = sync_write_bytes(n, data_len) * bt
    request = sync_read_request_bytes(n) * bt
    if fast:
        read_s = request + fast_sync_read_reply_bytes(n, data_len) * bt + return_delay_s
    else:
        read_s = request + sync_read_reply_bytes(n, data_len) * bt + n * return_delay_s
    return CycleWire(n, baud, fast, return_delay_s, write_s, read_s)
