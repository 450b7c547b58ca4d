"""Minimum-jerk ramps: endpoints, smoothness, and no step above the speed cap."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from puppet.runtime.ramp import min_jerk, min_jerk_ramp, ramp_duration


def test_profile_endpoints_and_symmetry() -> None:
    u = np.linspace(0, 1, 101)
    s = min_jerk(u)
    assert s[0] == 0 and s[-1] == 1
    assert np.allclose(s + s[::-1], 1.0)
    assert np.all(np.diff(s) >= 0)


@settings(max_examples=60, deadline=None)
@given(
    start=st.lists(st.floats(-2.5, 2.5), min_size=3, max_size=3),
    end=st.lists(st.floats(-2.5, 2.5), min_size=3, max_size=3),
    cap=st.floats(0.2, 6.0),
    rate=st.sampled_from([50.0, 100.0, 250.0]),
)
def test_no_step_exceeds_the_cap(start, end, cap, rate) -> None:
    a, b = np.array(start), np.array(end)
    frames = min_jerk_ramp(a, b, cap, rate)
    path = np.vstack([a, frames])
    steps = np.abs(np.diff(path, axis=0))
    assert steps.max() <= cap / rate + 1e-12
    assert np.array_equal(frames[-1], b)


def test_duration_from_the_farthest_joint() -> None:
    a = np.zeros(3)
    b = np.array([0.1, -0.8, 0.3])
    assert ramp_duration(a, b, 1.0) == 1.875 * 0.8
    frames = min_jerk_ramp(a, b, 1.0, 100.0)
    assert len(frames) == 150
    # starts and ends at rest: first and last steps are tiny compared with the peak
    steps = np.abs(np.diff(np.vstack([a, frames]), axis=0))[:, 1]
    assert steps[0] < 0.02 * steps.max() and steps[-1] < 0.02 * steps.max()
    assert steps.max() > 0.9 * 1.0 / 100.0  # peak speed actually reaches the cap


def test_zero_distance_is_one_frame_unless_a_minimum_duration() -> None:
    a = np.array([0.2, 0.3])
    assert min_jerk_ramp(a, a, 1.0, 100.0).shape == (1, 2)
    assert min_jerk_ramp(a, a, 1.0, 100.0, min_duration_s=0.5).shape == (50, 2)
