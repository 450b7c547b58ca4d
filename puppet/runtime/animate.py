"""``--animate``: what the servos actually did, beside the reference, as a GIF.

Both poses go through the puppet's forward kinematics: the reference is the goal the loop
sent each cycle, the servos' pose is the Present Position read back in the same cycle. The
two stick figures side by side show lag, clamps and faults at a glance.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from puppet.errors import PuppetError

FPS = 20
CHAINS = (
    ("pelvis", "hip_l", "knee_l", "foot_l", "toe_l"),
    ("pelvis", "hip_r", "knee_r", "foot_r", "toe_r"),
    ("pelvis", "chest", "head"),
    ("chest", "shoulder_l", "elbow_l", "hand_l"),
    ("chest", "shoulder_r", "elbow_r", "hand_r"),
)


class Recorder:
    """Collects (goal, present) during the dance phase at about ``FPS`` frames a second."""

    def __init__(self, fps: float = FPS) -> None:
        self.fps = fps
        self.goals: list[np.ndarray] = []
        self.present: list[np.ndarray] = []
        self._next_t = 0.0

    def on_cycle(self, phase: str, tick: Any, result: Any) -> None:
        if phase != "dance" or tick.deadline_s + 1e-9 < self._next_t:
            return
        self._next_t = tick.deadline_s + 1.0 / self.fps
        self.goals.append(np.asarray(result.goal_ticks, dtype=float))
        self.present.append(np.asarray(result.present_rad, dtype=float))

    def render(self, path: str | Path, rig: Any, rate_hz: float) -> Path:
        from hardware.joints import JointTable

        if not self.goals:
            raise PuppetError(f"--animate {path}: nothing was danced, no picture written")
        table = JointTable(rig.joints)
        goals = table.to_rad(np.array(self.goals))
        present = np.array(self.present)
        present = np.where(np.isfinite(present), present, goals)  # unread: show the goal
        return render_pair(path, rig.description, rig.joint_names, goals, present, self.fps)


def _project(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Oblique view: y across, z up, x (forward) leaning into the picture."""
    return p[..., 1] + 0.35 * p[..., 0], p[..., 2] + 0.2 * p[..., 0]


def render_pair(
    path: str | Path,
    description: Any,
    joint_names: list[str],
    reference: np.ndarray,
    servos: np.ndarray,
    fps: float = FPS,
) -> Path:
    """Write a GIF of two stick figures (reference, servos) from (F, J) angle arrays."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    from puppet.fk import fk

    order = [joint_names.index(n) for n in description.joint_names]
    ref_pts = fk(description, reference[:, order])
    srv_pts = fk(description, servos[:, order])
    chains = [c for c in CHAINS if all(k in ref_pts for k in c)]
    all_pts = np.concatenate([np.stack(list(d.values()), 1) for d in (ref_pts, srv_pts)], 1)
    u, v = _project(all_pts)
    pad = 0.05
    fig, axes = plt.subplots(1, 2, figsize=(6.4, 3.6), dpi=80)
    lines = []
    for ax, title, colour in (
        (axes[0], "reference (goal)", "tab:blue"),
        (axes[1], "servos (present)", "tab:orange"),
    ):
        ax.set_title(title, fontsize=9)
        ax.set_xlim(u.min() - pad, u.max() + pad)
        ax.set_ylim(min(0.0, v.min()) - pad, v.max() + pad)
        ax.set_aspect("equal")
        ax.axhline(0.0, color="0.7", lw=0.8)
        ax.set_xticks([])
        ax.set_yticks([])
        lines.append([(ax.plot([], [], "-o", color=colour, lw=2, ms=3)[0], c) for c in chains])
    fig.tight_layout()
    n = reference.shape[0]

    def draw(k: int):
        artists = []
        for pts, group in ((ref_pts, lines[0]), (srv_pts, lines[1])):
            for line, chain in group:
                xs, ys = _project(np.stack([pts[name][k] for name in chain]))
                line.set_data(xs, ys)
                artists.append(line)
        return artists

    anim = FuncAnimation(fig, draw, frames=n, blit=True)
    out = Path(path)
    tmp = out.with_name(out.stem + ".tmp" + out.suffix)
    anim.save(tmp, writer=PillowWriter(fps=fps))
    plt.close(fig)
    tmp.replace(out)
    return out
