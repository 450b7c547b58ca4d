"""Wire math against the figures in the reference (ROBOTIS packet formats, 10 bits a byte)."""

import pytest

from hardware.driver import wire


def test_packet_sizes_match_protocol_formulas():
    assert wire.sync_write_bytes(12) == 74
    assert wire.sync_read_request_bytes(12) == 26
    assert wire.status_bytes(4) == 15
    assert wire.fast_sync_read_reply_bytes(12) == 8 + 8 * 12
    assert wire.ping_bytes() == (10, 14)


@pytest.mark.parametrize(
    "baud, delay, fast, ms",
    [
        (1_000_000, 0.0, False, 2.8),
        (1_000_000, 0.0, True, 2.04),
        (4_000_000, 0.0, False, 0.7),
        (4_000_000, 0.0, True, 0.51),
        (1_000_000, 500e-6, False, 8.8),
    ],
)
def test_ceilings_match_reference_table(baud, delay, fast, ms):
    c = wire.cycle_wire(12, baud, fast=fast, return_delay_s=delay)
    assert c.total_s * 1e3 == pytest.approx(ms, rel=0.03)
    assert c.ceiling_hz == pytest.approx(1.0 / c.total_s)


def test_fast_read_wins_from_two_servos():
    def t(n, fast):
        return wire.cycle_wire(n, 1_000_000, fast=fast).total_s

    assert t(1, True) > t(1, False)  # one servo: the fast reply is one byte longer
    for n in (2, 6, 12, 16, 253):
        assert t(n, True) < t(n, False)
