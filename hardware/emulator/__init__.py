"""The emulated Dynamixel X-series bus: Protocol 2.0 servos behind a real pseudo-terminal.

Every test and dry run reaches "servos" through dynamixel-sdk on pyserial, exactly as on
hardware; this package is what sits at the other end of the pty.

- `EmulatedBus` (bus.py): context manager starting the emulator process; backdoor methods.
- `ServoSpec`, `parse_servos`, `FaultSpec`, `parse_faults` (specs.py): what to emulate.
- `BusServer` (server.py): the process's loop, instruction handling, timing and faults.
- `Servo` (servo.py): one servo's control table memory, access rules and motion model.
"""

from hardware.emulator.bus import EmulatedBus, live_emulators
from hardware.emulator.specs import (
    EVENTS,
    FaultEvent,
    FaultSpec,
    ServoSpec,
    parse_faults,
    parse_servos,
)

__all__ = [
    "EVENTS",
    "EmulatedBus",
    "FaultEvent",
    "FaultSpec",
    "ServoSpec",
    "live_emulators",
    "parse_faults",
    "parse_servos",
]
