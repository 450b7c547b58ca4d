"""The Dynamixel driver layer on dynamixel-sdk: port, wire math, bus policy, scan.

    from hardware.driver import ServoBus, CycleResult, scan

One job per module:

- `port`: opening the serial port with actionable errors (no such device, permission
  denied, busy, unsupported baud), the Linux USB latency-timer check, and
  `TimedPortHandler` (wire-math packet timeouts on a monotonic clock, reads that sleep in
  select() instead of spinning);
- `wire`: bytes and seconds per packet, the cycle ceiling;
- `groupread`: group reads that keep each servo's ERROR byte, survive missing servos and
  late replies, and `find_silent`;
- `faults`: status error numbers and Hardware Error Status in words;
- `telemetry`: the slow status block and its scheduling;
- `bus`: `ServoBus`, the policy: its state, small transactions and the per-cycle path
  (one SYNC_WRITE, one fast read, retries, silent-servo finder, alerts, telemetry);
- `setup`: `BusSetup`, the half of `ServoBus` outside the cycle (verify, configure, torque
  context and stop sequence, hardware errors, recovery), patient and retried;
- `scan`: broadcast-ping discovery at one or more bauds.
"""

from hardware.driver.bus import CycleResult, ServoBus
from hardware.driver.scan import FoundServo, scan

__all__ = ["CycleResult", "FoundServo", "ServoBus", "scan"]
