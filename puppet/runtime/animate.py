"""``--animate``: what the servos actually did, beside the reference, as a GIF.

Both poses go through the puppet's forward kinematics (`puppet.stick.segments`): the
reference is the goal the loop sent each cycle, the servos' pose is the Present Position
read back in the same cycle. The two stick figures side by side show lag, clamps and faults
at a glance.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from puppet.errors import PuppetError

FPS = 20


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


def _figure(description: Any, angles: np.ndarray) -> np.ndarray:
    """(S, 2, 2) projected stick segments of one pose (`puppet.stick.segments`)."""
    from puppet.stick import segments

    segs = np.array([[a, b] for a, b in segments(description, angles)])
    u, v = _project(segs)
    return np.stack([u, v], axis=-1)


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
    from matplotlib.collections import LineCollection

    order = [joint_names.index(n) for n in description.joint_names]
    frames = [
        (_figure(description, r[order]), _figure(description, s[order]))
        for r, s in zip(reference, servos, strict=True)
    ]
    every = np.concatenate([np.concatenate(pair) for pair in frames]).reshape(-1, 2)
    pad = 0.05
    fig, axes = plt.subplots(1, 2, figsize=(6.4, 3.6), dpi=80)
    collections = []
    for ax, title, colour in (
        (axes[0], "reference (goal)", "tab:blue"),
        (axes[1], "servos (present)", "tab:orange"),
    ):
        ax.set_title(title, fontsize=9)
        ax.set_xlim(every[:, 0].min() - pad, every[:, 0].max() + pad)
        ax.set_ylim(min(0.0, every[:, 1].min()) - pad, every[:, 1].max() + pad)
        ax.set_aspect("equal")
        ax.axhline(0.0, color="0.7", lw=0.8)
        ax.set_xticks([])
        ax.set_yticks([])
        lines = LineCollection([], colors=colour, linewidths=2)
        ax.add_collection(lines)
        collections.append(lines)
    fig.tight_layout()

    def draw(k: int):
        for lines, segs in zip(collections, frames[k], strict=True):
            lines.set_segments(list(segs))
        return collections

    anim = FuncAnimation(fig, draw, frames=len(frames), blit=True)
    out = Path(path)
    tmp = out.with_name(out.stem + ".tmp" + out.suffix)
    anim.save(tmp, writer=PillowWriter(fps=fps))
    plt.close(fig)
    tmp.replace(out)
    return out
