"""The animation's box holds the particles and the overlay: a stick figure stands beside
the particles, never over them, and nothing is clipped."""

from __future__ import annotations

import numpy as np
import pytest

from sim import pictures
from sim.engine import Simulation
from sim.model import load_model


@pytest.fixture(scope="module")
def squat():
    return Simulation(load_model("squat-down")).run(0.6, 50)


def _overlay_points(box, view):
    h, v, _ = pictures.VIEWS[view]
    ends = [p for segs in box.overlay.values() for seg in segs for p in seg]
    return np.asarray(ends)[:, [h, v]] + box.shift


def _particle_points(traj, box, view):
    h, v, _ = pictures.VIEWS[view]
    return traj.positions[:, box.framed][:, :, [h, v]].reshape(-1, 2)


def test_a_figure_taller_than_the_particles_stands_beside_them_unclipped(squat):
    frames = list(range(0, len(squat), 2))

    def tall(k):  # a figure over the particles, twice as tall: it must move and fit
        z = 0.9 + 0.1 * np.sin(k / 5)
        return [((0.0, 0.2, 0.0), (0.0, 0.2, 2 * z)), ((0.0, 0.0, z), (0.0, 0.4, z))]

    box = pictures.framing(squat, "front", frames, tall)
    figure, particles = _overlay_points(box, "front"), _particle_points(squat, box, "front")
    assert figure[:, 0].min() >= particles[:, 0].max() + box.pad - 1e-12  # beside, with a gap
    for pts in (figure, particles):
        assert np.all(pts >= box.lo - 1e-12) and np.all(pts <= box.hi + 1e-12)  # not clipped
    top = max(2 * (0.9 + 0.1 * np.sin(k / 5)) for k in frames)
    assert box.hi[1] == pytest.approx(top)  # the figure's top, far above the hip
    assert box.shift[1] == 0.0  # same heights: the floor lines up
    assert sorted(box.overlay) == frames


def test_not_beside_the_overlay_stays_put_and_is_still_framed(squat):
    def far(k):
        return [((0.0, -1.0, 0.0), (0.0, -1.0, 1.5))]

    box = pictures.framing(squat, "front", [0, 5], far, beside=False)
    assert np.all(box.shift == 0.0)
    assert box.lo[0] <= -1.0 and box.hi[1] >= 1.5


def test_the_puppet_figure_is_beside_the_squat(squat):
    from puppet.stick import StickOverlay

    overlay = StickOverlay("dancer", squat.landmark_positions())
    box = pictures.framing(squat, "front", list(range(0, len(squat), 5)), overlay)
    figure, particles = _overlay_points(box, "front"), _particle_points(squat, box, "front")
    assert figure[:, 0].min() > particles[:, 0].max()
    assert np.all(figure >= box.lo - 1e-12) and np.all(figure <= box.hi + 1e-12)
