"""`puppet scan`: list the servos on a serial port (ID, model, firmware, baud).

A scan needs a real port: there is nothing to discover on an emulated bus you started
yourself. Without ``--port`` the command does not guess (a broadcast PING on the wrong
device is at best useless); it stops with exit status 2 and lists the serial devices that
look like Dynamixel adapters, so the next command line is a copy and paste away.
"""

from __future__ import annotations

import argparse

from hardware.driver import scan
from hardware.driver.port import DYNAMIXEL_BAUDS, candidate_ports
from hardware.errors import HardwareError

NAME = "scan"
HELP = "find Dynamixel servos on a serial port by broadcast ping (ID, model, firmware, baud)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", metavar="DEV", help="serial device, e.g. /dev/ttyUSB0")
    parser.add_argument(
        "--baud",
        metavar="BPS",
        type=int,
        nargs="+",
        default=None,
        help="baud rates to try (default 1000000)",
    )
    parser.add_argument(
        "--all-bauds",
        action="store_true",
        help=f"try every rate X-series servos support: {', '.join(map(str, DYNAMIXEL_BAUDS))}",
    )


def run(args: argparse.Namespace) -> int:
    if not args.port:
        found = candidate_ports()
        hint = (
            f"candidates: {', '.join(found)}" if found else "no /dev/ttyUSB* or /dev/ttyACM* found"
        )
        raise HardwareError(f"--port is required (scan needs a real serial port); {hint}")
    bauds = list(DYNAMIXEL_BAUDS) if args.all_bauds else (args.baud or [1_000_000])
    servos = scan(args.port, bauds)
    if not servos:
        print(f"no servos answered on {args.port} at {', '.join(map(str, bauds))} baud")
        return 1
    print(f"{'ID':>3}  {'MODEL':<12} {'FIRMWARE':>8}  {'BAUD':>8}")
    for s in servos:
        print(f"{s.id:>3}  {s.model_name:<12} {s.firmware:>8}  {s.baud:>8}")
    return 0
