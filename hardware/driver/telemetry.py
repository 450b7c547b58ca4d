"""Slow telemetry: one servo's status block per slot, at a low rate, inside the cycle budget.

Temperature, input voltage, current (or the XL430's load) and moving status change slowly
compared with the 100 Hz position loop, so reading them for every servo every cycle would
waste most of the bus. Instead, every few cycles one servo (round robin) gets one READ of
the contiguous block Moving (122) .. Present Temperature (146), and only when the cycle has
the time left for it.
"""

from __future__ import annotations

from dataclasses import dataclass

from hardware.control_table import ControlTable
from hardware.driver import wire

BLOCK_START = 122  # Moving
BLOCK_END = 147  # one past Present Temperature
BLOCK_LEN = BLOCK_END - BLOCK_START


def read_cost_s(baud: int, data_len: int = BLOCK_LEN) -> float:
    """Wire time of one READ of ``data_len`` bytes (request + status)."""
    bt = wire.byte_time_s(baud)
    return (wire.read_request_bytes() + wire.status_bytes(data_len)) * bt


def decode_block(table: ControlTable, data: bytes) -> dict[str, float]:
    """The status block in SI: temperature_c, voltage_v, current_a or load_fraction, ..."""

    def value(name: str) -> float:
        reg = table[name]
        off = reg.address - BLOCK_START
        return reg.to_si(reg.decode(data[off : off + reg.size]))

    out = {
        "temperature_c": value("present_temperature"),
        "voltage_v": value("present_input_voltage"),
        "moving": value("moving"),
        "velocity_rad_s": value("present_velocity"),
        "pwm_fraction": value("present_pwm"),
    }
    load = table.info.load_register
    if load == "present_load":
        out["load_fraction"] = value("present_load")
    else:
        out["current_a"] = value("present_current")
    return out


@dataclass
class TelemetryScheduler:
    """Which servo (index) to read next, and whether this cycle has a telemetry slot."""

    n: int
    every: int  # cycles between slots
    _next: int = 0
    _countdown: int = 0

    @classmethod
    def for_rate(cls, n: int, rate_hz: float, telemetry_hz: float) -> TelemetryScheduler:
        every = max(1, round(rate_hz / telemetry_hz)) if telemetry_hz > 0 else 0
        return cls(n=n, every=every)

    def due(self) -> bool:
        if self.every <= 0:
            return False
        if self._countdown > 0:
            self._countdown -= 1
            return False
        return True

    def take(self) -> int:
        """The servo index for this slot; the next slot comes ``every`` cycles later."""
        i = self._next
        self._next = (self._next + 1) % self.n
        self._countdown = self.every - 1
        return i
