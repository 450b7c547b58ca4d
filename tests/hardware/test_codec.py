"""Protocol 2.0 codec, control tables and spec parsing: no emulator process needed."""

from __future__ import annotations

import pytest
from dynamixel_sdk import protocol2_packet_handler as sdk_ph
from hypothesis import given
from hypothesis import strategies as st

from hardware.control_table import load_table, model_numbers, table_for_model_number
from hardware.emulator import FaultSpec, parse_faults, parse_servos
from hardware.emulator.motion import Profile, plan, trapezoid_time
from hardware.errors import HardwareError
from hardware.protocol import (
    NEED_MORE,
    build_fast_status,
    build_packet,
    build_status,
    crc16,
    decode,
    decode_all,
    stuff,
    unstuff,
)

# Packets printed in the ROBOTIS e-Manual (Protocol 2.0 examples), CRC bytes included.
EMANUAL = [
    (1, 0x01, b"", "ff ff fd 00 01 03 00 01 19 4e"),  # PING ID 1
    (1, 0x02, bytes([0x84, 0, 4, 0]), "ff ff fd 00 01 07 00 02 84 00 04 00 1d 15"),  # READ 132/4
    (1, 0x03, bytes([0x74, 0, 0, 2, 0, 0]), "ff ff fd 00 01 09 00 03 74 00 00 02 00 00 ca 89"),
    (
        0xFE,
        0x83,
        bytes([0x74, 0, 4, 0, 1, 0x96, 0, 0, 0, 2, 0xAA, 0, 0, 0]),
        "ff ff fd 00 fe 11 00 83 74 00 04 00 01 96 00 00 00 02 aa 00 00 00 82 87",
    ),
]


@pytest.mark.parametrize(("pid", "inst", "params", "wire"), EMANUAL)
def test_instruction_packets_match_the_emanual(pid, inst, params, wire):
    assert build_packet(pid, inst, params).hex(" ") == wire


def test_status_packet_matches_the_emanual():
    # PING reply of an XM430 (model 1030, firmware 0x26)
    assert build_status(1, 0, bytes([0x06, 0x04, 0x26])).hex(" ") == (
        "ff ff fd 00 01 07 00 55 00 06 04 26 65 5d"
    )


@given(st.binary(max_size=300))
def test_crc_agrees_with_the_sdk(data):
    assert crc16(data) == sdk_ph.Protocol2PacketHandler().updateCRC(0, list(data), len(data))


def test_crc_chains():
    assert crc16(b"world", crc16(b"hello ")) == crc16(b"hello world")


def test_stuffing_inserts_fd_after_each_header_lookalike():
    body = bytes([0x03, 0x74, 0x00, 0xFF, 0xFF, 0xFD, 0xFF, 0xFF, 0xFF, 0xFD])
    stuffed = stuff(body)
    assert stuffed == bytes(
        [0x03, 0x74, 0x00, 0xFF, 0xFF, 0xFD, 0xFD, 0xFF, 0xFF, 0xFF, 0xFD, 0xFD]
    )
    assert unstuff(stuffed) == body


def test_stuffed_packet_matches_the_sdk_and_decodes():
    # Goal Position -131073 = FF FF FD FF little-endian: the classic stuffing case.
    params = bytes([0x74, 0x00]) + (-131073 & 0xFFFFFFFF).to_bytes(4, "little")
    ours = build_packet(1, 0x03, params)
    sdk = sdk_ph.Protocol2PacketHandler()
    tx = [0] * 20
    tx[4], tx[5], tx[6], tx[7] = 1, 9, 0, 0x03
    tx[8:14] = list(params)
    tx = sdk.addStuffing(tx)
    length = tx[5] + 7
    tx[0:4] = [0xFF, 0xFF, 0xFD, 0]
    crc = sdk.updateCRC(0, tx, length - 2)
    tx[length - 2], tx[length - 1] = crc & 0xFF, crc >> 8
    assert ours == bytes(tx[:length])
    assert b"\xff\xff\xfd\xfd" in ours[7:]
    step = decode(ours)
    assert step.error is None and step.consumed == len(ours)
    assert step.packet.params == params


@given(
    st.integers(0, 0xFD),
    st.integers(0, 0xFF),
    st.binary(max_size=200),
    st.binary(max_size=20),
)
def test_round_trip_through_garbage(pid, inst, params, garbage):
    pkt = build_packet(pid, inst, params)
    packets, _ = decode_all(garbage + pkt + garbage[:2])
    assert packets[-1].id == pid
    assert packets[-1].instruction == inst
    assert packets[-1].params == params


def test_decoder_waits_for_more_and_reports_consumed_bytes():
    pkt = build_packet(3, 0x02, bytes([132, 0, 4, 0]))
    assert decode(pkt[:5]) == NEED_MORE
    assert decode(pkt[:-1]) == NEED_MORE
    garbage = decode(b"\x00\x12" + pkt)
    assert garbage.packet is None and garbage.consumed == 2 and garbage.error == "garbage"
    # A partial header at the end of garbage is kept, not thrown away.
    tail = decode(b"\x00\x01\x02\xff\xff")
    assert tail.consumed == 3


def test_crc_error_is_reported_with_the_packet():
    pkt = bytearray(build_packet(7, 0x01))
    pkt[-1] ^= 0xFF
    step = decode(bytes(pkt))
    assert step.error == "crc" and step.packet.id == 7 and step.consumed == len(pkt)


def test_impossible_length_resyncs_one_byte_at_a_time():
    bad = b"\xff\xff\xfd\x00\x01\xff\xff"  # LEN 65535
    step = decode(bad + build_packet(1, 1))
    assert step.error == "length" and step.consumed == 1
    packets, _ = decode_all(bad + build_packet(1, 1))
    assert [p.id for p in packets] == [1]


def test_fast_status_layout_is_what_the_sdk_parses():
    segs = [(0, 1, b"\x01\x02\x03\x04"), (0x80, 2, b"\x05\x06\x07\x08")]
    pkt = build_fast_status(segs)
    assert len(pkt) == 8 + 8 * 2
    assert pkt[4] == 0xFE and pkt[7] == 0x55
    assert pkt[8:14] == b"\x00\x01\x01\x02\x03\x04"
    assert pkt[16:22] == b"\x80\x02\x05\x06\x07\x08"
    # The last segment's CRC is the packet CRC.
    assert crc16(pkt[:-2]) == pkt[-2] | (pkt[-1] << 8)
    assert decode(pkt).error is None


def test_control_tables_have_the_documented_addresses():
    for model, number in (("XL330-M288", 1200), ("XL430-W250", 1060), ("XM430-W350", 1020)):
        t = load_table(model)
        assert t.model_number.default == number
        assert (t.goal_position.address, t.goal_position.size) == (116, 4)
        assert (t.present_position.address, t.present_position.size) == (132, 4)
        assert (t.bus_watchdog.address, t.homing_offset.address, t.shutdown.address) == (98, 20, 63)
        assert t.torque_enable.address == 64 and not t.torque_enable.eeprom
        assert t.max_position_limit.eeprom and t.present_position.access == "R"
    assert "present_load" in load_table("XL430-W250")
    assert "current_limit" not in load_table("XL430-W250")
    assert load_table("XM430-W350").present_current.scale == pytest.approx(0.00269)
    assert model_numbers()[1200] == "XL330-M288"
    assert table_for_model_number(1020).name == "XM430-W350"
    with pytest.raises(HardwareError, match="unknown servo model"):
        load_table("AX-12")


def test_register_encoding_and_units():
    t = load_table("XL330-M288")
    assert t.goal_position.encode(-131073) == b"\xff\xff\xfd\xff"
    assert t.goal_position.decode(b"\xff\xff\xfd\xff") == -131073
    assert t.goal_position.to_si(2048) == pytest.approx(3.14159, rel=1e-4)
    assert t.profile_velocity.to_si(1) == pytest.approx(0.229 * 2 * 3.14159265 / 60, rel=1e-4)


def test_parse_servos():
    specs = parse_servos("1-3:XL330-M288,17:XM430-W350, 20")
    assert [(s.id, s.model) for s in specs] == [
        (1, "XL330-M288"),
        (2, "XL330-M288"),
        (3, "XL330-M288"),
        (17, "XM430-W350"),
        (20, "XL330-M288"),
    ]
    for bad in ("", "x:XL330-M288", "3-1", "1,1", "1:NOPE", "300"):
        with pytest.raises(HardwareError):
            parse_servos(bad)


def test_parse_faults():
    spec = parse_faults("drop=0.02,corrupt=0.01,latency=0.001,3:overload@2.5,5:unplug@1,5:replug@3")
    assert (spec.drop, spec.corrupt, spec.latency_s) == (0.02, 0.01, 0.001)
    assert [(e.servo_id, e.event, e.at_s) for e in spec.events] == [
        (3, "overload", 2.5),
        (5, "unplug", 1.0),
        (5, "replug", 3.0),
    ]
    assert parse_faults(None) == FaultSpec()
    assert FaultSpec.from_json(spec.to_json()) == spec
    for bad in ("drop=2", "drop=x", "3:explode@1", "banana", "latency=-1"):
        with pytest.raises(HardwareError):
            parse_faults(bad)


def test_profile_plan_reaches_target_in_predicted_time():
    vmax, amax = 3000.0, 10000.0
    prof = Profile(plan(0.0, 0.0, 0.0, 1500.0, vmax, amax), 1500.0, 3)
    assert prof.end_time == pytest.approx(trapezoid_time(1500, vmax, amax))
    assert prof.end_time == pytest.approx(1500 / vmax + vmax / amax)  # cruise: d/v + v/a
    assert trapezoid_time(400, vmax, amax) == pytest.approx(2 * (400 / amax) ** 0.5)  # triangle
    p_mid, v_mid, done = prof.at(prof.end_time / 2)
    assert p_mid == pytest.approx(750.0) and v_mid == pytest.approx(vmax) and not done
    assert prof.at(prof.end_time) == (1500.0, 0.0, True)
    # Re-planning mid-flight toward a point behind: brakes, reverses, arrives at rest.
    again = Profile(plan(0.1, 200.0, 3000.0, 0.0, vmax, amax), 0.0, 3)
    p, v, _ = again.at(again.end_time - 1e-9)
    assert p == pytest.approx(0.0, abs=1e-3) and v == pytest.approx(0.0, abs=0.1)
    positions = [again.at(0.1 + k * 0.01)[0] for k in range(200)]
    assert max(positions) == pytest.approx(200 + 3000**2 / (2 * amax), rel=1e-6)
