"""A bus-sniffer trace: every instruction and status packet, timestamped and decoded.

The format is picked by suffix, python-can style: ``.jsonl`` writes one JSON object a line
(for machines), anything else a fixed-column text line (for people)::

    0.012345 rx  FE SYNC_WRITE     addr=116 len=4 1:2048 2:2100        ff ff fd 00 fe ...
    0.012401 tx  01 STATUS         err=0 data=00 08 00 00              ff ff fd 00 01 ...

Timestamps are seconds on the emulator's monotonic clock since the bus started.
"""

from __future__ import annotations

import json
import os
from typing import IO

from hardware.protocol import Instruction, Packet

_NAMES = {int(i): i.name for i in Instruction}


def _le(data: bytes) -> int:
    return int.from_bytes(data, "little", signed=len(data) == 4)


def describe(packet: Packet) -> str:
    """One-line human decoding of a packet's params."""
    p = packet.params
    inst = packet.instruction
    try:
        if inst == Instruction.STATUS:
            return f"err={p[0]} data={p[1:].hex(' ')}" if len(p) > 1 else f"err={p[0]}"
        if inst in (Instruction.READ,):
            return f"addr={_le(p[0:2])} len={_le(p[2:4])}"
        if inst in (Instruction.WRITE, Instruction.REG_WRITE):
            return f"addr={_le(p[0:2])} value={_le(p[2:])} ({p[2:].hex(' ')})"
        if inst in (Instruction.SYNC_READ, Instruction.FAST_SYNC_READ):
            return f"addr={_le(p[0:2])} len={_le(p[2:4])} ids={list(p[4:])}"
        if inst == Instruction.SYNC_WRITE:
            addr, n = _le(p[0:2]), _le(p[2:4])
            items = [f"{p[i]}:{_le(p[i + 1 : i + 1 + n])}" for i in range(4, len(p), n + 1)]
            return f"addr={addr} len={n} " + " ".join(items)
        if inst in (Instruction.BULK_READ, Instruction.FAST_BULK_READ):
            items = [
                f"{p[i]}@{_le(p[i + 1 : i + 3])}/{_le(p[i + 3 : i + 5])}"
                for i in range(0, len(p), 5)
            ]
            return " ".join(items)
        if inst == Instruction.BULK_WRITE:
            out, i = [], 0
            while i + 5 <= len(p):
                n = _le(p[i + 3 : i + 5])
                out.append(f"{p[i]}@{_le(p[i + 1 : i + 3])}={_le(p[i + 5 : i + 5 + n])}")
                i += 5 + n
            return " ".join(out)
    except (IndexError, ValueError):
        pass
    return p.hex(" ")


class TraceWriter:
    """Appends decoded packets to a file; flushes each line so a crash loses nothing."""

    def __init__(self, path: str | os.PathLike, t0: float):
        self.path = os.fspath(path)
        self.t0 = t0
        self.json = self.path.endswith(".jsonl")
        self._f: IO[str] = open(self.path, "w", buffering=1)  # noqa: SIM115 - closed in close()

    def packet(
        self, now: float, direction: str, packet: Packet, raw: bytes, note: str = ""
    ) -> None:
        t = now - self.t0
        name = "FAST_STATUS" if packet.instruction == 0x55 and packet.id == 0xFE else None
        name = name or _NAMES.get(packet.instruction, f"0x{packet.instruction:02X}")
        if self.json:
            record = {
                "t": round(t, 6),
                "dir": direction,
                "id": packet.id,
                "inst": name,
                "decoded": describe(packet),
                "raw": raw.hex(),
            }
            if note:
                record["note"] = note
            self._f.write(json.dumps(record) + "\n")
        else:
            text = f"{t:.6f} {direction:3} {packet.id:02X} {name:15} {describe(packet):40}"
            self._f.write(f"{text} {raw.hex(' ')}{'  # ' + note if note else ''}\n")

    def event(self, now: float, text: str) -> None:
        t = now - self.t0
        if self.json:
            self._f.write(json.dumps({"t": round(t, 6), "event": text}) + "\n")
        else:
            self._f.write(f"{t:.6f} --- {text}\n")

    def close(self) -> None:
        self._f.close()
