"""Error bytes and Hardware Error Status decoded into words."""

from hardware.driver import faults


def test_hardware_error_bits():
    assert faults.decode_hardware_error(0) == []
    assert faults.decode_hardware_error(1 << 5) == ["overload"]
    assert faults.decode_hardware_error(0b110101) == [
        "voltage",
        "overheating",
        "electrical_shock",
        "overload",
    ]
    assert faults.decode_hardware_error(1 << 1) == ["unknown bits 0x02"]


def test_status_error_is_a_number_not_flags():
    assert faults.status_error(0x00) is None
    assert faults.status_error(0x80) is None and faults.has_alert(0x80)
    assert faults.status_error(0x83) == "CRC error" and faults.has_alert(0x83)
    assert faults.status_error(0x07) == "access error"
    assert faults.status_error(0x06) == "data limit error"  # 6 is not bits 1|2


def test_describe_names_joint_and_remedy():
    line = faults.describe("servo 5 (knee_l)", ["overload"])
    assert line.startswith("servo 5 (knee_l): overload") and "recover" in line
