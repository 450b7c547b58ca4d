"""The SDK's Protocol 2.0 packet handler with its two per-packet hot spots made cheaper.

`dynamixel_sdk.Protocol2PacketHandler.updateCRC` rebuilds its 256-entry table on every
call, and `addStuffing` allocates a 1024-entry list for every packet even when nothing
needs stuffing (goal positions 0..4095 never contain FF FF FD). Both run two to four
times per control cycle. This subclass keeps the SDK's packet logic and results exactly,
with a module-level table and a fast path for packets that need no stuffing; the tests
in tests/driver compare both against the SDK's own on random packets.
"""

from __future__ import annotations

from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler

PKT_LENGTH_L, PKT_LENGTH_H, PKT_INSTRUCTION = 5, 6, 7


def _table() -> tuple[int, ...]:
    out = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        out.append(crc & 0xFFFF)
    return tuple(out)


CRC_TABLE = _table()


class FastPacketHandler(Protocol2PacketHandler):
    """`Protocol2PacketHandler` with a precomputed CRC table and a no-stuffing fast path."""

    def updateCRC(self, crc_accum, data_blk_ptr, data_blk_size):
        table = CRC_TABLE
        for b in data_blk_ptr[:data_blk_size]:
            crc_accum = ((crc_accum << 8) ^ table[((crc_accum >> 8) ^ b) & 0xFF]) & 0xFFFF
        return crc_accum

    def addStuffing(self, packet):
        length = packet[PKT_LENGTH_L] | (packet[PKT_LENGTH_H] << 8)
        end = PKT_INSTRUCTION + length - 2  # instruction .. last parameter
        # FF FF FD can only form inside INST..params, or straddle from the header's tail
        body = bytes(packet[PKT_INSTRUCTION - 2 : end])
        if b"\xff\xff\xfd" not in body:
            return packet
        return super().addStuffing(packet)
