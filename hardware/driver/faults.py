"""What the servos' error bytes mean, in words a person at the puppet can act on.

Two different things come back from a servo:

- the ERROR byte of every status packet: bit 7 is the Alert (a hardware error is latched,
  read Hardware Error Status), bits 0-6 are an error *number* about the instruction;
- Hardware Error Status (register 70): flags for what the servo shut down for. Only a
  REBOOT clears them, and the driver never reboots on its own (see `ServoBus.recover`).
"""

from __future__ import annotations

ALERT_BIT = 0x80

# Hardware Error Status / Shutdown bits (e-Manual, X-series).
HARDWARE_ERROR_BITS: dict[int, str] = {
    0: "voltage",
    2: "overheating",
    3: "encoder",
    4: "electrical_shock",
    5: "overload",
}

HARDWARE_ERROR_MEANING: dict[str, str] = {
    "voltage": "input voltage out of the servo's range: check the supply",
    "overheating": "internal temperature above the limit: let it cool, reduce the load",
    "encoder": "motor encoder malfunction",
    "electrical_shock": "electrical shock or insufficient power to the motor",
    "overload": "sustained load above the servo's rating: free the joint, reduce the load",
}

STATUS_ERRORS: dict[int, str] = {
    1: "result fail",
    2: "instruction error",
    3: "CRC error",
    4: "data range error",
    5: "data length error",
    6: "data limit error",
    7: "access error",
}


def decode_hardware_error(status: int) -> list[str]:
    """Hardware Error Status flags -> names, e.g. 0b100000 -> ["overload"]."""
    names = [name for bit, name in HARDWARE_ERROR_BITS.items() if status & (1 << bit)]
    unknown = status & ~sum(1 << b for b in HARDWARE_ERROR_BITS) & 0xFF
    if unknown:
        names.append(f"unknown bits 0x{unknown:02x}")
    return names


def has_alert(error_byte: int) -> bool:
    return bool(error_byte & ALERT_BIT)


def status_error(error_byte: int) -> str | None:
    """The instruction error a status packet carries (None when it has none)."""
    number = error_byte & 0x7F
    if number == 0:
        return None
    return STATUS_ERRORS.get(number, f"error number {number}")


def describe(label: str, errors: list[str]) -> str:
    """'servo 5 (knee_l): overload (sustained load ...); run recovery to reboot it'."""
    parts = [
        f"{e} ({HARDWARE_ERROR_MEANING[e]})" if e in HARDWARE_ERROR_MEANING else e for e in errors
    ]
    return f"{label}: {', '.join(parts)}; torque is off, recover() reboots it"
