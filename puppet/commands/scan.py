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
from hardware.driver.setup import mismatch_report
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
        "--expect",
        metavar="SPEC",
        help="check the chain: IDs and models that must answer, e.g. 1-12:XL330-M288,13:XL430-W250;"
        " any missing, wrong or unexpected servo is an error (exit status 2)",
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
    expected = parse_expect(args.expect) if args.expect else None
    bauds = list(DYNAMIXEL_BAUDS) if args.all_bauds else (args.baud or [1_000_000])
    servos = scan(args.port, bauds)
    if servos:
        print(f"{'ID':>3}  {'MODEL':<12} {'FIRMWARE':>8}  {'BAUD':>8}")
        for s in servos:
            print(f"{s.id:>3}  {s.model_name:<12} {s.firmware:>8}  {s.baud:>8}")
    else:
        hint = "" if args.all_bauds else "; try --all-bauds (servos at another baud rate)"
        print(f"no servos answered on {args.port} at {', '.join(map(str, bauds))} baud{hint}")
    if expected is not None:
        problems = mismatch_report(expected, {s.id: s.model_name for s in servos})
        if problems:
            raise HardwareError(problems)
        print(f"all {len(expected)} expected servos answer with the expected models")
    return 0 if servos else 1


def parse_expect(text: str) -> dict[int, tuple[str, str]]:
    """ "1-12:XL330-M288,13:XL430-W250" -> {ID: ("", model)} (model defaults to XL330-M288)."""
    out: dict[int, tuple[str, str]] = {}
    for item in filter(None, (p.strip() for p in text.split(","))):
        ids, _, model = item.partition(":")
        lo, dash, hi = ids.partition("-")
        try:
            first, last = int(lo), int(hi) if dash else int(lo)
        except ValueError:
            raise HardwareError(
                f"--expect item {item!r}: use ID or FIRST-LAST with an optional :MODEL"
            ) from None
        for sid in range(first, last + 1):
            out[sid] = ("", model.strip() or "XL330-M288")
    if not out:
        raise HardwareError("--expect is empty: give e.g. 1-12:XL330-M288")
    return out
