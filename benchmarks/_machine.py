"""The machine line every benchmark prints, so figures from different runs can be compared.

It names the CPU, core count, load average (this machine is shared: a high load explains a
slow figure), and the versions of Python, NumPy and dynamixel-sdk that were measured.
"""

from __future__ import annotations

import os
import platform
from importlib import metadata


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "absent"


def machine() -> str:
    try:
        load = "load {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    except OSError:
        load = "load ?"
    return (
        f"{platform.platform()} | {_cpu_model()} x{os.cpu_count()} | {load} | "
        f"Python {platform.python_version()} | NumPy {_version('numpy')} | "
        f"dynamixel-sdk {_version('dynamixel-sdk')}"
    )


if __name__ == "__main__":
    print(machine())
