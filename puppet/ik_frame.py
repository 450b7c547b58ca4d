"""The live IK path: one frame of landmarks -> joint angles, on Python floats.

Why a second path: the live dance loop maps one frame per cycle at 100-300 Hz, and on a
single frame the batch solver in `puppet.ik` spends nearly all its time in NumPy's per-call
overhead (about a microsecond per ufunc on a 3-vector, well over a hundred calls a frame).
The same formulas on Python floats with `math` cost a fraction of that.

What keeps the two paths from drifting apart:

- every constant (limits, axis signs, wrap cuts, bend ranges, rest points, segment lengths,
  tolerances, the placement's start, scale and planted feet) is read from the batch
  solver's own `_LimbGroup`, `Placement` and module constants, never recomputed here;
- each function below restates one batch function (`_frames_of`, `_LimbGroup.solve_leg`,
  `solve_arm`, `_default_plane`, `_limit`, `_bend_from_distance`) in the same order of
  operations and with the same names: change one, change the other;
- tests/puppet/test_ik_live.py compares the paths angle by angle (1e-9 rad) and clamp
  count by clamp count over random reachable and unreachable poses (hypothesis), missing
  landmarks, planted feet and every built-in verb's trajectory.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from puppet import ik
from puppet.errors import PuppetError

Vec = tuple[float, float, float]
_TWO_PI = ik._TWO_PI
_EPS = ik._EPS
_CLAMP_TOL = 1e-12  # |clipped - raw| above this is a clamp, as in the batch
_ZERO: Vec = (0.0, 0.0, 0.0)


def _floats(values: object) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(values, dtype=np.float64).ravel())


def _clip(x: float, lo: float, hi: float) -> float:
    """np.minimum(np.maximum(x, lo), hi) for lo <= hi; NaN passes through as it does there."""
    return lo if x < lo else hi if x > hi else x


def _bend_from_distance(
    dist: float, upper: float, lower: float, lo: float, hi: float
) -> tuple[float, bool]:
    """`ik._bend_from_distance`: bend magnitude in [lo, hi] and whether it clamped."""
    cos_k = (dist * dist - upper * upper - lower * lower) / (2.0 * upper * lower)
    bend = math.acos(_clip(cos_k, -1.0, 1.0))
    out = _clip(bend, lo, hi)
    return out, abs(cos_k) > 1.0 + 1e-12 or abs(out - bend) > 1e-12


def _default_plane(forward: Vec, d: Vec, dd: float) -> Vec:
    """`_LimbGroup._default_plane`: unit bend direction from the default forward."""
    dx, dy, dz = d
    gx, gy, gz = forward
    t = (gx * dx + gy * dy + gz * dz) / dd
    fx, fy, fz = gx - t * dx, gy - t * dy, gz - t * dz
    fn = math.sqrt(fx * fx + fy * fy + fz * fz)
    if fn < ik.PLANE_TOL:  # the foot lies along the default forward: blend in straight up
        t = dz / dd
        w = (ik.PLANE_TOL - fn) / ik.PLANE_TOL
        fx, fy, fz = fx + (0.0 - t * dx) * w, fy + (0.0 - t * dy) * w, fz + (1.0 - t * dz) * w
        fn = math.sqrt(fx * fx + fy * fy + fz * fz)
    fn = max(fn, _EPS)
    return fx / fn, fy / fn, fz / fn


def _pair(slot: Mapping[str, int], a: str, b: str) -> tuple[int, int] | None:
    return (slot[a], slot[b]) if a in slot and b in slot else None


class FrameLimb:
    """One followed limb: row ``i`` of its batch group as floats, and where its landmarks are."""

    __slots__ = (
        "bend_hi",
        "bend_lo",
        "bend_sign",
        "cols",
        "cut",
        "fixed_side",
        "has_end",
        "has_mid",
        "hi",
        "kind",
        "lo",
        "lower",
        "rest",
        "rest_end",
        "rest_foot_pitch",
        "rest_mid",
        "sign",
        "slots",
        "upper",
    )

    def __init__(
        self, group: ik._LimbGroup, i: int, slots: Sequence[int], present: Sequence[bool]
    ) -> None:
        self.kind = group.kind
        self.cols = tuple(int(c) for c in group.cols[i])
        self.sign = _floats(group.sign[i])
        self.lo = _floats(group.lo[i])
        self.hi = _floats(group.hi[i])
        # Only the joints the batch wraps have a cut; None leaves the angle as it is.
        self.cut = tuple(
            float(group.cut_k[k][i]) if k in group.wrapped else None for k in range(len(self.cols))
        )
        self.rest = _floats(group.rest[i])
        self.upper = float(group.upper[i])
        self.lower = float(group.lower[i])
        self.bend_sign = float(group.bend_sign[i])
        self.bend_lo = float(group.bend_lo[i])
        self.bend_hi = float(group.bend_hi[i])
        self.fixed_side = bool(group.fixed_side[i])
        self.rest_mid = _floats(group.rest_mid[i])
        self.rest_end = _floats(group.rest_end[i])
        foot_pitch = group.rest_foot_pitch
        self.rest_foot_pitch = 0.0 if foot_pitch is None else float(foot_pitch[i])
        self.slots = tuple(int(s) for s in slots)  # root, mid, end; -1: the model lacks it
        self.has_mid = bool(present[1])
        self.has_end = bool(present[2])

    def _limit(self, k: int, internal: float, raw: list[float], out: list[float]) -> float:
        """`_LimbGroup._limit`: joint k's angle, wrapped around its unreachable arc, clipped."""
        a = self.sign[k] * internal  # the sign is +-1.0, so this is exact like the batch's
        cut = self.cut[k]
        if cut is not None:
            a = (a - cut) % _TWO_PI + cut  # Python's float % is np.remainder's floor modulo
        raw[k] = a
        clipped = _clip(a, self.lo[k], self.hi[k])
        out[k] = clipped
        return clipped

    def solve(self, disp: list[Vec], forward: Vec) -> tuple[list[float], list[bool]]:
        """This limb's angles and clamp flags from the frame's scaled displacements."""
        root_slot, mid_slot, end_slot = self.slots
        rx, ry, rz = _ZERO if root_slot < 0 else disp[root_slot]
        mx, my, mz = _ZERO if mid_slot < 0 else disp[mid_slot]
        ex, ey, ez = _ZERO if end_slot < 0 else disp[end_slot]
        a, b, c = self.rest_mid
        mid = (a + (mx - rx), b + (my - ry), c + (mz - rz))
        a, b, c = self.rest_end
        end = (a + (ex - rx), b + (ey - ry), c + (ez - rz))
        if self.kind == "leg":
            return self.solve_leg(end, mid, forward)
        return self.solve_arm(mid, end)

    def solve_leg(self, foot: Vec, knee: Vec, forward: Vec) -> tuple[list[float], list[bool]]:
        """`_LimbGroup.solve_leg` for one leg (targets relative to the hip)."""
        raw = [0.0] * 5
        out = [0.0] * 5
        dx, dy, dz = foot
        dd = max(dx * dx + dy * dy + dz * dz, _EPS)
        if self.has_mid:  # the knee chooses the bend plane
            kx, ky, kz = knee
            t = (kx * dx + ky * dy + kz * dz) / dd
            fx, fy, fz = kx - t * dx, ky - t * dy, kz - t * dz
            ahead = fz * dx - fx * dz  # a knee behind the hip-foot line is mirrored ahead
            if ahead < 0.0:
                k = 2.0 * ahead / max(dx * dx + dz * dz, _EPS)
                fx += k * dz
                fz -= k * dx
            fn = math.sqrt(fx * fx + fy * fy + fz * fz)
            if fn < ik.PLANE_TOL:
                gx, gy, gz = _default_plane(forward, foot, dd)
                w = ik.PLANE_TOL - fn
                fx, fy, fz = fx + gx * w, fy + gy * w, fz + gz * w
        else:
            fx, fy, fz = _default_plane(forward, foot, dd)
        nx = fy * dz - fz * dy
        ny = fz * dx - fx * dz
        nz = fx * dy - fy * dx
        yaw = self._limit(0, math.atan2(-nx, ny), raw, out)
        roll = self._limit(1, math.atan2(nz, math.hypot(nx, ny)), raw, out)
        # `_to_local_zx`: (Rz(yaw) Rx(roll))^T d, its x and z.
        yaw_i, roll_i = self.sign[0] * yaw, self.sign[1] * roll
        cy, sy = math.cos(yaw_i), math.sin(yaw_i)
        cr, sr = math.cos(roll_i), math.sin(roll_i)
        x = cy * dx + sy * dy
        y1 = -sy * dx + cy * dy
        z = -sr * y1 + cr * dz
        upper, lower = self.upper, self.lower
        bend, reach = _bend_from_distance(
            math.hypot(x, z), upper, lower, self.bend_lo, self.bend_hi
        )
        knee_i = self.bend_sign * bend
        beta = math.atan2(lower * math.sin(knee_i), upper + lower * math.cos(knee_i))
        pitch = self._limit(2, math.atan2(-x, -z) - beta, raw, out)
        knee_a = self._limit(3, knee_i, raw, out)
        self._limit(
            4, self.rest_foot_pitch - self.sign[2] * pitch - self.sign[3] * knee_a, raw, out
        )
        clamped = [abs(o - r) > _CLAMP_TOL for o, r in zip(out, raw, strict=True)]
        clamped[3] = clamped[3] or reach
        return out, clamped

    def solve_arm(self, elbow: Vec, hand: Vec) -> tuple[list[float], list[bool]]:
        """`_LimbGroup.solve_arm` for one arm (targets relative to the shoulder)."""
        raw = [0.0] * 3
        out = [0.0] * 3
        ex, ey, ez = elbow
        r = self.sign[0] * self._limit(0, math.atan2(ey, -ez), raw, out)
        p = self.sign[1] * self._limit(1, math.atan2(-ex, math.hypot(ey, ez)), raw, out)
        if self.has_end:
            hx, hy, hz = hand
            bend, reach = _bend_from_distance(
                math.sqrt(hx * hx + hy * hy + hz * hz),
                self.upper,
                self.lower,
                self.bend_lo,
                self.bend_hi,
            )
            # Which side of the upper arm the hand is on (an elbow that bends both ways).
            if self.fixed_side or bend < 1e-9:
                side = self.bend_sign
            else:
                cp, sp, cr, sr = math.cos(p), math.sin(p), math.cos(r), math.sin(r)
                u = self.upper
                wx, wy, wz = hx - u * -sp, hy - u * (sr * cp), hz - u * (-cr * cp)
                ahead = wx * cp + (wy * sr - wz * cr) * sp
                side = -1.0 if ahead >= 0.0 else 1.0
            self._limit(2, side * bend, raw, out)
        else:  # no hand: the elbow stays at rest and nothing about it is clamped
            out[2] = raw[2] = self.rest[2]
            reach = False
        clamped = [abs(o - r_) > _CLAMP_TOL for o, r_ in zip(out, raw, strict=True)]
        clamped[2] = clamped[2] or reach
        return out, clamped


class FrameSolver:
    """A placement and its limbs as floats: what `IKMapper.map_frame` runs after `reset`."""

    def __init__(self, placement: ik.Placement, plan: list, rest: np.ndarray) -> None:
        self.names = placement.real_names
        slot = placement.slot
        self.planted: list[Vec] = [_floats(v) for v in placement.planted.values()]
        self.start: list[Vec] = [_floats(row) for row in placement.start]
        self.scale = placement.scale
        self.forward0: Vec = _floats(placement.rot0[:, 0])
        # `_frames_of`'s choice of origin and orientation, by slot (-1 / None: not there).
        self.pelvis = slot.get("pelvis", -1)
        self.hips = _pair(slot, "hip_l", "hip_r")
        self.feet = _pair(slot, "foot_l", "foot_r")
        self.rest = [float(v) for v in rest]
        self.limbs = [
            FrameLimb(g, i, slots[i], present[i])
            for g, slots, present, active, _ in plan
            for i in range(len(g.limbs))
            if active[i]
        ]

    def points(self, landmarks: Mapping[str, object]) -> list[Vec]:
        """This frame's landmark positions in placement order (planted feet last)."""
        points: list[Vec] = []
        for name in self.names:
            try:
                v = landmarks[name]
            except KeyError:
                raise ik.missing_landmark(name) from None
            try:
                x, y, z = v.tolist() if isinstance(v, np.ndarray) else v
            except (TypeError, ValueError):
                raise PuppetError(
                    f"landmark {name!r} must be a position (x, y, z) in metres, got {v!r}"
                ) from None
            points.append((float(x), float(y), float(z)))
        points += self.planted
        return points

    def displacements(self, points: list[Vec]) -> tuple[list[Vec], Vec]:
        """`Placement.displacements` for one frame: scaled displacements from the start in
        the model's pelvis frame, and the starting forward seen from the pelvis now."""
        if self.pelvis >= 0:
            ox, oy, oz = points[self.pelvis]
        elif self.hips is not None:
            (ax, ay, az), (bx, by, bz) = points[self.hips[0]], points[self.hips[1]]
            ox, oy, oz = 0.5 * (ax + bx), 0.5 * (ay + by), 0.5 * (az + bz)
        elif self.feet is not None:
            (ax, ay, az), (bx, by, bz) = points[self.feet[0]], points[self.feet[1]]
            ox, oy, oz = 0.5 * (ax + bx), 0.5 * (ay + by), 0.0
        else:
            ox = oy = oz = 0.0
        if self.hips is not None:
            (ax, ay, az), (bx, by, bz) = points[self.hips[0]], points[self.hips[1]]
            hx, hy, hz = ax - bx, ay - by, az - bz
            hxy = max(math.hypot(hx, hy), _EPS)
            hn = max(math.hypot(hxy, hz), _EPS)
            cy, sy, cr, sr = hy / hxy, -hx / hxy, hxy / hn, hz / hn
            # The columns of Rz(yaw) Rx(roll): the pelvis's forward, left and up axes.
            c0, c1, c2 = (cy, sy, 0.0), (-sy * cr, cy * cr, sr), (sy * sr, -cy * sr, cr)
        else:
            c0, c1, c2 = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
        scale = self.scale
        disp: list[Vec] = []
        for (px, py, pz), (sx, sy0, sz) in zip(points, self.start, strict=True):
            qx, qy, qz = px - ox, py - oy, pz - oz
            disp.append(
                (
                    scale * (qx * c0[0] + qy * c0[1] + qz * c0[2] - sx),
                    scale * (qx * c1[0] + qy * c1[1] + qz * c1[2] - sy0),
                    scale * (qx * c2[0] + qy * c2[1] + qz * c2[2] - sz),
                )
            )
        fx, fy, fz = self.forward0
        forward = (
            c0[0] * fx + c0[1] * fy + c0[2] * fz,
            c1[0] * fx + c1[1] * fy + c1[2] * fz,
            c2[0] * fx + c2[1] * fy + c2[2] * fz,
        )
        return disp, forward

    def solve(self, landmarks: Mapping[str, object], counts: np.ndarray) -> np.ndarray:
        """(J,) angles for one frame; each clamped joint adds one to ``counts``."""
        angles = self.rest.copy()
        if not self.names:
            return np.array(angles)
        disp, forward = self.displacements(self.points(landmarks))
        for limb in self.limbs:
            out, clamped = limb.solve(disp, forward)
            for col, value, hit in zip(limb.cols, out, clamped, strict=True):
                angles[col] = value
                if hit:
                    counts[col] += 1
        return np.array(angles)
