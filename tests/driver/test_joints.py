"""Joint radians <-> ticks, clamping and the step limit: the arithmetic every goal passes."""

import math

import numpy as np
import pytest

from hardware.errors import HardwareError
from hardware.joints import TICKS_PER_RAD, JointServo, JointTable


def joint(name="knee_l", sid=3, zero=2048, direction=1, lo=-1.0, hi=1.0, **kw):
    return JointServo(name, sid, "XL330-M288", zero, direction, lo, hi, **kw)


def test_ticks_round_trip_both_directions():
    for d in (1, -1):
        j = joint(direction=d)
        assert j.to_ticks(0.0) == 2048
        assert j.to_ticks(math.pi / 2) == 2048 + d * 1024
        for ticks in (0, 1000, 2048, 4095):
            assert j.to_ticks(j.to_rad(ticks)) == ticks


def test_limit_ticks_sorted_for_reversed_joint():
    j = joint(direction=-1, lo=-0.5, hi=1.0)
    low, high = j.limit_ticks
    assert low == round(2048 - 1.0 * TICKS_PER_RAD)
    assert high == round(2048 + 0.5 * TICKS_PER_RAD)


@pytest.mark.parametrize(
    "kw, words",
    [
        ({"direction": 0}, "direction"),
        ({"lo": 1.0, "hi": 0.5}, "min_rad"),
        ({"sid": 253}, "servo id"),
        ({"lo": float("nan")}, "finite"),
        ({"max_speed_rad_s": 0.0}, "max_speed"),
    ],
)
def test_bad_joint_is_one_clear_line(kw, words):
    with pytest.raises(HardwareError) as err:
        joint(**kw)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_position_mode_range_check_names_joint():
    j = joint(zero=100, lo=-1.0, hi=1.0)  # -1 rad is 100 - 652 ticks: below 0
    with pytest.raises(HardwareError, match=r"knee_l.*outside 0\.\.4095"):
        j.check_position_mode()
    joint().check_position_mode()  # 2048 +- 652 fits


def test_table_duplicates_rejected():
    with pytest.raises(HardwareError, match="servo id 3"):
        JointTable([joint("a", 3), joint("b", 3)])
    with pytest.raises(HardwareError, match="joint name 'a'"):
        JointTable([joint("a", 3), joint("a", 4)])


def test_table_vectorised_matches_scalar():
    joints = [joint("a", 1, 1000, 1), joint("b", 2, 3000, -1), joint("c", 3, 2048, 1)]
    table = JointTable(joints)
    rad = np.array([0.3, -0.7, 0.99])
    ticks = table.to_ticks(rad)
    assert ticks.dtype.kind == "i"
    assert list(ticks) == [j.to_ticks(r) for j, r in zip(joints, rad, strict=True)]
    np.testing.assert_allclose(table.to_rad(ticks), rad, atol=1 / TICKS_PER_RAD)


def test_clamp_counts_only_moved_goals():
    table = JointTable([joint("a", 1), joint("b", 2, lo=-0.2, hi=0.2)])
    clamped, mask = table.clamp(np.array([0.5, 0.5]))
    assert list(clamped) == [0.5, 0.2]
    assert list(mask) == [False, True]
    with pytest.raises(HardwareError, match="shape"):
        table.clamp(np.zeros(3))


def test_step_limit_moves_toward_target_at_max_speed():
    table = JointTable([joint("a", 1, max_speed_rad_s=2.0), joint("b", 2, max_speed_rad_s=2.0)])
    prev = np.array([0.0, 0.0])
    out, mask = table.step_limit(np.array([0.5, 0.01]), prev, 0.01)  # max step 0.02 rad
    np.testing.assert_allclose(out, [0.02, 0.01])
    assert list(mask) == [True, False]
    # a jump keeps being refused cycle after cycle until the joint has caught up
    goal = np.array([0.5, 0.01])
    for _ in range(30):
        prev, mask = table.step_limit(goal, prev, 0.01)
    np.testing.assert_allclose(prev, goal)
    assert not mask.any()
    out, mask = table.step_limit(goal, np.array([np.nan, 0.0]), 0.01)  # unknown previous
    assert out[0] == 0.5 and not mask[0]
