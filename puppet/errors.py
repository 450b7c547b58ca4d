"""Errors about puppet descriptions, calibrations, takes and command-line input."""


class PuppetError(ValueError):
    """Bad user input for the puppet layer, with a one-line message naming file and key."""
