"""Errors about ports, buses and servos that a user can act on."""


class HardwareError(RuntimeError):
    """A bus, port or servo problem with a one-line message saying what to do.

    The CLI prints the message and exits with status 2; no traceback.
    """
