"""The Dynamixel driver layer on dynamixel-sdk: port, wire math, bus policy, scan.

from hardware.driver import ServoBus, CycleResult, scan
"""

from hardware.driver.bus import CycleResult, ServoBus
from hardware.driver.scan import FoundServo, scan

__all__ = ["CycleResult", "FoundServo", "ServoBus", "scan"]
