"""Joint radians <-> ticks, clamping and the step limit: the arithmetic every goal passes."""

import itertools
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
    # rounded inward: 2048 - 651.9 -> 1397 (not the nearest 1396), 2048 + 325.9 -> 2373
    assert low == math.ceil(2048 - 1.0 * TICKS_PER_RAD) == 1397
    assert high == math.floor(2048 + 0.5 * TICKS_PER_RAD) == 2373


def test_limit_ticks_never_lie_outside_the_calibrated_limits():
    for d in (1, -1):
        for lo, hi in ((-0.5, 0.9), (-1.2, 1.0), (0.3, 2.2), (-0.3, 2.8)):
            j = joint(direction=d, lo=lo, hi=hi)
            low, high = j.limit_ticks
            angles = sorted((j.to_rad(low), j.to_rad(high)))
            assert lo <= angles[0] and angles[1] <= hi
            assert angles[0] - lo < 1 / TICKS_PER_RAD and hi - angles[1] < 1 / TICKS_PER_RAD
    # a limit on a whole tick keeps that tick
    j = joint(lo=joint().to_rad(1500), hi=joint().to_rad(2600))
    assert j.limit_ticks == (1500, 2600)


def test_goals_read_back_from_limit_ticks_are_not_counted_as_clamps():
    """A take's goals are what was sent: on a limit tick, a fraction of a tick past the
    limit in radians (older takes). Replaying them sends the same ticks: no clamp."""
    table = JointTable([joint("a", 1, lo=-0.5, hi=0.9)])
    nearest = table.joints[0].to_rad(round(2048 - 0.5 * TICKS_PER_RAD))  # -0.500078 rad
    assert nearest < -0.5
    clamped, mask = table.clamp(np.array([nearest]))
    assert clamped[0] == -0.5 and not mask[0]
    clamped, mask = table.clamp(np.array([-0.5 - 1.0 / TICKS_PER_RAD]))  # a whole tick out
    assert clamped[0] == -0.5 and mask[0]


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


def test_a_replayed_max_speed_move_is_not_counted_as_step_limited():
    """Goals that moved at max speed, sent as ticks and read back (a take), overshoot the
    step by rounding; they are still cut to the step, but not counted as limited."""
    table = JointTable([joint("a", 1, max_speed_rad_s=2.0)])
    step = 2.0 * 0.01
    sent = table.to_rad(table.to_ticks(np.arange(40) * step))  # rounded to ticks
    assert (np.abs(np.diff(sent)) > step).any()  # rounding makes some steps too long
    for prev, goal in itertools.pairwise(sent):
        out, mask = table.step_limit(np.array([goal]), np.array([prev]), 0.01)
        assert not mask[0] and abs(out[0] - prev) <= step + 1e-12
    out, mask = table.step_limit(np.array([step + 2 / TICKS_PER_RAD]), np.array([0.0]), 0.01)
    assert mask[0] and out[0] == step  # two ticks over the step: a real cut, counted


def test_fused_limit_gives_what_clamp_then_step_limit_give():
    """The per-cycle fast path (one clip) against the two documented steps, on random goals:
    inside everything, beyond a limit, beyond the speed, NaN previous goals, both at once."""
    rng = np.random.default_rng(7)
    table = JointTable(
        [joint(f"j{i}", i, direction=(1, -1)[i % 2], max_speed_rad_s=3.0) for i in range(1, 9)]
    )
    fast_paths = 0
    for k in range(2000):
        previous = rng.uniform(-1.0, 1.0, 8)
        if k % 7 == 0:
            previous[rng.integers(8)] = np.nan  # a joint whose torque just came on
        spread = (0.005, 0.05, 0.5, 2.0)[k % 4]
        goal = previous + rng.normal(0.0, spread, 8)
        goal = np.where(np.isnan(goal), rng.uniform(-1.5, 1.5, 8), goal)
        period = rng.uniform(0.002, 0.03)
        out, clamped, stepped = table.limit(goal, previous, period)
        ref, ref_clamped = table.clamp(goal)
        ref, ref_stepped = table.step_limit(ref, previous, period)
        np.testing.assert_array_equal(out, ref)
        np.testing.assert_array_equal(clamped, ref_clamped)
        np.testing.assert_array_equal(stepped, ref_stepped)
        fast_paths += bool(np.array_equal(out, goal))
    assert 200 < fast_paths < 1800  # both paths were taken often
