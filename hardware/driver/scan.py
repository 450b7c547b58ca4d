"""Finding servos on a port: broadcast PING at each baud asked for.

A broadcast PING is the one instruction every servo answers whatever its ID, with its
model number and firmware, so a scan needs no prior knowledge of the chain. Each baud
costs the SDK's full broadcast wait (about 0.8 s at 1 Mbps, longer at low rates), because
servos answer in ID order after a delay that grows with the ID.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from dynamixel_sdk import COMM_RX_TIMEOUT, COMM_SUCCESS, PacketHandler

from hardware.control_table import model_numbers
from hardware.driver.port import PortFactory, open_port
from hardware.errors import HardwareError


@dataclass(frozen=True)
class FoundServo:
    id: int
    model_number: int
    model_name: str
    firmware: int
    baud: int


def scan(
    port: str,
    bauds: Sequence[int] = (1_000_000,),
    *,
    port_factory: PortFactory | None = None,
) -> list[FoundServo]:
    """Every servo answering a broadcast PING on ``port`` at each of ``bauds``."""
    names = model_numbers()
    found: list[FoundServo] = []
    ph = PacketHandler(2.0)
    for baud in bauds:
        handler = open_port(port, int(baud), port_factory=port_factory)
        try:
            replies, result = ph.broadcastPing(handler)
        finally:
            handler.closePort()
        if result not in (COMM_SUCCESS, COMM_RX_TIMEOUT) and not replies:
            raise HardwareError(f"{port} at {baud} baud: scan failed: {ph.getTxRxResult(result)}")
        for sid, (number, firmware) in sorted(replies.items()):
            name = names.get(number, f"unknown ({number})")
            found.append(FoundServo(sid, number, name, firmware, int(baud)))
    return found
