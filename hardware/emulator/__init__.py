"""The emulated Dynamixel X-series bus: Protocol 2.0 servos behind a real pseudo-terminal.

Every test and dry run reaches "servos" through dynamixel-sdk on pyserial, exactly as on
hardware; this package is what sits at the other end of the pty.

- `EmulatedBus` (bus.py): context manager starting the emulator process; backdoor methods.
- `ServoSpec`, `parse_servos`, `FaultSpec`, `parse_faults` (specs.py): what to emulate.
- `BusServer` (server.py): the process's loop: pty, line speed, wire timing, faults, trace,
  control channel.
- `ServoChain` (chain.py): which servo hears a packet and what it answers (no I/O).
- `Servo` (servo.py): one servo's control table memory, access rules and motion model.
- motion.py: the trapezoidal profile in closed form; trace.py: the sniffer log.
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
