"""Inverse kinematics: particle landmarks -> joint angles for a described puppet.

Two steps, vectorised over frames (`puppet.ik_frame` restates them on floats for one live frame):

1. Placement (`Placement`): a model's coordinates are not the puppet's. Each landmark is
   taken in the model's own pelvis frame (origin: the pelvis particle, else the hips'
   midpoint, else the feet's midpoint on the floor; orientation: yaw and roll of the line
   between the two hip particles), its
   displacement from the model's first frame is scaled to the puppet (``scale``: puppet leg
   length / model leg length, or ``--scale``) and added to the puppet's rest-pose point for
   that landmark, relative to the limb's root (foot relative to hip, hand relative to
   shoulder). The puppet's pelvis is clamped to its stand, so what the model's pelvis does
   shows up in the limbs: a model pelvis that turns by +psi leaves the feet where they were,
   which, seen from the puppet's fixed pelvis, is a leg yaw of -psi (the "default forward"
   that orients a leg without a knee particle turns the same way).
2. Solving each limb analytically, projected onto the puppet's real segment lengths:
   - leg: the knee particle chooses the plane of the bend (the component of hip->knee
     perpendicular to hip->foot); that plane's normal gives hip yaw and roll; the hip-foot
     distance gives the knee angle (law of cosines); the direction to the foot in the plane
     gives hip pitch; the ankle keeps the foot's pitch what it is at rest (level).
   - arm: the direction shoulder->elbow gives shoulder roll and pitch; the shoulder-hand
     distance gives the elbow angle.
   Every clamp (a joint limit, or a target out of reach) is counted per joint.

A leg without its foot stays at rest, and so does an arm without its elbow (its shoulder
has nothing to follow); an arm without its hand keeps its elbow at rest; a missing knee
uses the default forward for the bend plane; a missing hip or shoulder uses the model's
pelvis origin. docs/puppet-format.md has the same rules with the reasons.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from puppet.description import LANDMARKS as _LANDMARKS
from puppet.description import Description, Limb, load_description
from puppet.errors import PuppetError
from puppet.fk import fk, limb_root

# Below this (m) the knee's offset from the hip-foot line cannot orient the leg; the
# default forward takes over continuously.
PLANE_TOL = 1e-7
_TWO_PI = 2.0 * np.pi
_sum = np.add.reduce  # the ufunc method: a few microseconds less per call than np.sum
_EPS = 1e-12


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return _sum(np.multiply(a, b), axis=-1)


def _norm(a: np.ndarray) -> np.ndarray:
    return np.sqrt(_dot(a, a))


def _perp(v: np.ndarray, d: np.ndarray, dd: np.ndarray) -> np.ndarray:
    """The part of v perpendicular to d (dd = d . d)."""
    return v - (_dot(v, d) / dd)[..., None] * d


def _to_local_zx(d: np.ndarray, yaw: np.ndarray, roll: np.ndarray) -> tuple:
    """(Rz(yaw) Rx(roll))^T d: x and z components (y is out of the leg's plane)."""
    cy, sy = np.cos(yaw), np.sin(yaw)
    cr, sr = np.cos(roll), np.sin(roll)
    x1 = cy * d[..., 0] + sy * d[..., 1]
    y1 = -sy * d[..., 0] + cy * d[..., 1]
    z2 = -sr * y1 + cr * d[..., 2]
    return x1, z2


def _clip(x: np.ndarray, lo, hi) -> np.ndarray:
    return np.minimum(np.maximum(x, lo), hi)


def _bend_from_distance(dist, upper, lower, lo, hi):
    """Bend magnitude in [lo, hi] (0 = straight) for a root-end distance, and where it clamped."""
    cos_k = (dist * dist - upper * upper - lower * lower) / (2.0 * upper * lower)
    bend = np.arccos(_clip(cos_k, -1.0, 1.0))
    out = _clip(bend, lo, hi)
    clamped = (np.abs(cos_k) > 1.0 + 1e-12) | (np.abs(out - bend) > 1e-12)
    return out, clamped


class _LimbGroup:
    """All limbs of one kind as arrays (n limbs), so both legs (or arms) solve in one pass."""

    def __init__(
        self, description: Description, limbs: list[Limb], rest_points: dict[str, np.ndarray]
    ):
        self.limbs = limbs
        self.kind = limbs[0].kind
        index = description.index
        self.cols = np.array([[index[n] for n in limb.joints] for limb in limbs])
        joints = [[description.joint(n) for n in limb.joints] for limb in limbs]
        self.sign = np.array([[j.axis_sign for j in js] for js in joints])
        self.lo = np.array([[j.min_rad for j in js] for js in joints])
        self.hi = np.array([[j.max_rad for j in js] for js in joints])
        self.rest = np.array([[j.rest for j in js] for js in joints])
        self.root = np.array([limb_root(description, limb) for limb in limbs])
        self.upper = np.array([limb.lengths["upper"] for limb in limbs])
        self.lower = np.array([limb.lengths["lower"] for limb in limbs])
        # The bend joint's range in internal (axis-signed) angles, as a magnitude and a side.
        k = 3 if self.kind == "leg" else 2
        ends = np.sort(self.sign[:, k : k + 1] * np.stack((self.lo[:, k], self.hi[:, k]), 1), 1)
        self.bend_sign = np.where(ends[:, 1] > 0, 1.0, -1.0)
        same_side = ends[:, 0] * ends[:, 1] >= 0
        self.bend_lo = np.where(same_side, np.abs(ends).min(1), 0.0)
        self.bend_hi = np.minimum(np.abs(ends).max(1), np.pi)
        self.sign_k = [self.sign[:, k].copy() for k in range(self.sign.shape[1])]
        self.lo_k = [self.lo[:, k].copy() for k in range(self.lo.shape[1])]
        self.hi_k = [self.hi[:, k].copy() for k in range(self.hi.shape[1])]
        self.unit_sign = [bool(np.all(sk == 1.0)) for sk in self.sign_k]
        self.fixed_side = same_side  # a one-sided bend range: the hand's side is moot
        self.one_sided = bool(same_side.all())
        self.cols_flat = self.cols.ravel()
        # Joints solved from a direction (atan2), wrapped around the middle of their
        # unreachable arc; the bend joint comes from a distance and the ankle from a sum.
        self.wrapped = (0, 1, 2) if self.kind == "leg" else (0, 1)
        self.cut_k = [
            (self.hi[:, k] + self.lo[:, k]) / 2.0 + np.pi - 2.0 * np.pi
            for k in range(self.lo.shape[1])
        ]
        self.rest_mid = np.array([rest_points[limb.landmarks[1]] for limb in limbs]) - self.root
        self.rest_end = np.array([rest_points[limb.landmarks[2]] for limb in limbs]) - self.root
        # The foot's pitch at rest (yaw and roll do not tilt the foot line): the ankle keeps it.
        self.rest_foot_pitch = (
            np.sum(self.sign[:, 2:5] * self.rest[:, 2:5], 1) if self.kind == "leg" else None
        )

    def _limit(self, internal: np.ndarray, k: int, raw: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Joint k's angle from its internal value, clipped to its limits (clamps are found
        afterwards by comparing ``out`` with ``raw``). Angles are first wrapped so that the
        cut of the circle lies in the middle of the unreachable arc: a target that leaves the
        range is held at the nearer limit, not thrown to the other one."""
        a = internal if self.unit_sign[k] else self.sign_k[k] * internal
        if k in self.wrapped:
            cut = self.cut_k[k]
            a = np.remainder(a - cut, _TWO_PI) + cut
        raw[..., k] = a
        clipped = np.minimum(np.maximum(a, self.lo_k[k]), self.hi_k[k])
        out[..., k] = clipped
        return clipped

    def solve_leg(self, foot, knee, forward, has_knee):
        """Angles (F, n, 5) and clamp flags for foot/knee targets (F, n, 3) relative to the hip."""
        raw = np.empty((*foot.shape[:2], 5))
        out = np.empty_like(raw)
        d = foot
        dd = np.maximum(_dot(d, d), _EPS)
        # Bend plane: the knee's offset from the hip-foot line, else the default forward
        # (and straight up if the foot lies along the default forward), blended continuously.
        f0 = None if has_knee.all() else self._default_plane(forward, d, dd)
        f = f0
        if has_knee.any():
            f = _perp(knee, d, dd)
            # The puppet's knee bends forward only (|hip yaw| < 90 degrees: the plane normal
            # keeps pointing left): a model knee behind the hip-foot line is mirrored in front
            # of it, which stays continuous as the knee circles the line. "In front" is along
            # d x y = (-dz, 0, dx), the sagittal forward perpendicular to the hip-foot line.
            ahead = f[..., 2] * d[..., 0] - f[..., 0] * d[..., 2]
            if ahead.min() < 0.0:
                sagittal = d[..., 0] ** 2 + d[..., 2] ** 2
                k = 2.0 * np.minimum(ahead, 0.0) / np.maximum(sagittal, _EPS)
                f = f.copy()
                f[..., 0] += k * d[..., 2]
                f[..., 2] -= k * d[..., 0]
            fn = _norm(f)
            if fn.min() < PLANE_TOL:
                if f0 is None:
                    f0 = self._default_plane(forward, d, dd)
                f = f + f0 * np.maximum(PLANE_TOL - fn, 0.0)[..., None]
            if f0 is not None:
                f = np.where(has_knee[:, None], f, f0)
        # The plane's normal (f x d) is the pitch axis after yaw and roll: Rz(yaw) Rx(roll) y.
        nx = f[..., 1] * d[..., 2] - f[..., 2] * d[..., 1]
        ny = f[..., 2] * d[..., 0] - f[..., 0] * d[..., 2]
        nz = f[..., 0] * d[..., 1] - f[..., 1] * d[..., 0]
        yaw = self._limit(np.arctan2(-nx, ny), 0, raw, out)
        roll = self._limit(np.arctan2(nz, np.hypot(nx, ny)), 1, raw, out)
        # In the leg's plane (after the clipped yaw and roll): knee from the distance, pitch
        # from the direction, both on the puppet's real thigh and shin.
        x, z = _to_local_zx(d, self.sign_k[0] * yaw, self.sign_k[1] * roll)
        bend, reach = _bend_from_distance(
            np.hypot(x, z), self.upper, self.lower, self.bend_lo, self.bend_hi
        )
        knee_i = self.bend_sign * bend
        beta = np.arctan2(self.lower * np.sin(knee_i), self.upper + self.lower * np.cos(knee_i))
        pitch_i = np.arctan2(-x, -z) - beta
        pitch = self._limit(pitch_i, 2, raw, out)
        knee_a = self._limit(knee_i, 3, raw, out)
        ankle_i = self.rest_foot_pitch - self.sign_k[2] * pitch - self.sign_k[3] * knee_a
        self._limit(ankle_i, 4, raw, out)
        clamped = np.abs(out - raw) > 1e-12
        clamped[..., 3] |= reach
        return out, clamped

    @staticmethod
    def _default_plane(forward, d, dd):
        """Unit bend direction from the default forward (straight up where they coincide)."""
        f0 = _perp(forward[:, None, :], d, dd)
        f0n = _norm(f0)
        if f0n.min() < PLANE_TOL:  # the foot lies along the default forward
            up = _perp(np.array([0.0, 0.0, 1.0]), d, dd)
            f0 = f0 + up * (np.maximum(PLANE_TOL - f0n, 0.0) / PLANE_TOL)[..., None]
            f0n = _norm(f0)
        return f0 / np.maximum(f0n, _EPS)[..., None]

    def solve_arm(self, elbow, hand, has_hand):
        """Angles (F, n, 3) and clamp flags for elbow/hand targets relative to the shoulder."""
        raw = np.empty((*elbow.shape[:2], 3))
        out = np.empty_like(raw)
        ex, ey, ez = elbow[..., 0], elbow[..., 1], elbow[..., 2]
        # Upper arm along Rx(roll) Ry(pitch) (0, 0, -1) = (-sin p, sin r cos p, -cos r cos p).
        r = self.sign_k[0] * self._limit(np.arctan2(ey, -ez), 0, raw, out)
        p = self.sign_k[1] * self._limit(np.arctan2(-ex, np.hypot(ey, ez)), 1, raw, out)
        bend, reach = _bend_from_distance(
            _norm(hand), self.upper, self.lower, self.bend_lo, self.bend_hi
        )
        # Which side of the upper arm the hand lies on in the elbow's plane (matters only
        # for an elbow that bends both ways): the forearm turns by -bend about the elbow
        # axis to reach forward of the upper arm, whose forward is Rx(r) Ry(p) x.
        if self.one_sided:
            side = self.bend_sign
        else:
            cp, sp, cr, sr = np.cos(p), np.sin(p), np.cos(r), np.sin(r)
            w = hand - self.upper[:, None] * np.stack((-sp, sr * cp, -cr * cp), axis=-1)
            ahead = w[..., 0] * cp + (w[..., 1] * sr - w[..., 2] * cr) * sp
            side = np.where(ahead >= 0.0, -1.0, 1.0)
            side = np.where(self.fixed_side | (bend < 1e-9), self.bend_sign, side)
        self._limit(side * bend, 2, raw, out)
        clamped = np.abs(out - raw) > 1e-12
        clamped[..., 2] |= reach
        if not has_hand.all():
            out[..., 2] = np.where(has_hand, out[..., 2], self.rest[:, 2])
            clamped[..., 2] &= has_hand
        return out, clamped


def pelvis_frames(marks: Mapping[str, np.ndarray], n_frames: int):
    """Origin (F, 3) and rotation (F, 3, 3) of the model's pelvis, from its particles."""
    names = tuple(marks)
    stacked = np.stack([np.asarray(marks[k], dtype=np.float64) for k in names], axis=1)
    return _frames_of(stacked, {k: i for i, k in enumerate(names)}, n_frames)


def _frames_of(stacked: np.ndarray, slot: Mapping[str, int], n_frames: int):
    """`pelvis_frames` on landmarks stacked (F, L, 3) in ``slot`` order."""
    if "pelvis" in slot:
        origin = stacked[:, slot["pelvis"]]
    elif "hip_l" in slot and "hip_r" in slot:
        origin = 0.5 * (stacked[:, slot["hip_l"]] + stacked[:, slot["hip_r"]])
    elif "foot_l" in slot and "foot_r" in slot:
        # No pelvis or hips: the body is taken to travel over its feet (horizontally), so a
        # walk that moves away shows as legs alternating around the stand.
        origin = 0.5 * (stacked[:, slot["foot_l"]] + stacked[:, slot["foot_r"]])
        origin[:, 2] = 0.0
    else:
        origin = np.zeros((n_frames, 3))
    if "hip_l" in slot and "hip_r" in slot:
        h = stacked[:, slot["hip_l"]] - stacked[:, slot["hip_r"]]
        hxy = np.maximum(np.hypot(h[:, 0], h[:, 1]), _EPS)
        hn = np.maximum(np.hypot(hxy, h[:, 2]), _EPS)
        # yaw = atan2(-hx, hy), roll = atan2(hz, |hxy|), without the trigonometry.
        cy, sy, cr, sr = h[:, 1] / hxy, -h[:, 0] / hxy, hxy / hn, h[:, 2] / hn
        rot = np.empty((n_frames, 3, 3))
        # Rz(yaw) Rx(roll): its columns are the pelvis's forward, left and up axes.
        rot[:, 0, 0], rot[:, 0, 1], rot[:, 0, 2] = cy, -sy * cr, sy * sr
        rot[:, 1, 0], rot[:, 1, 1], rot[:, 1, 2] = sy, cy * cr, -cy * sr
        rot[:, 2, 0], rot[:, 2, 1], rot[:, 2, 2] = 0.0, sr, cr
    else:
        rot = np.broadcast_to(np.eye(3), (n_frames, 3, 3))
    return origin, rot


class Placement:
    """The model's start: where its landmarks were, in its own pelvis frame, and the scale.

    ``names`` fixes the order of the landmarks this placement knows; frames come in and
    displacements go out as (F, L, 3) arrays in that order.
    """

    def __init__(
        self,
        first: Mapping[str, np.ndarray],
        scale: float | None,
        reference_leg: float,
        puppet_leg: float,
    ):
        marks = {k: np.asarray(v, dtype=np.float64).reshape(3) for k, v in first.items()}
        self.names = tuple(marks)
        self.slot = {k: i for i, k in enumerate(self.names)}
        stacked = np.stack([marks[k] for k in self.names])[None] if marks else np.zeros((1, 0, 3))
        origin, rot = _frames_of(stacked, self.slot, 1)
        self.rot0 = rot[0].copy()
        self.start = (stacked[0] - origin[0]) @ rot[0]
        if scale is None:
            legs = []
            for side in ("_l", "_r"):
                root = marks.get("hip" + side, marks.get("pelvis"))
                foot = marks.get("foot" + side)
                if root is not None and foot is not None:
                    legs.append(float(np.linalg.norm(root - foot)))
            model_leg = float(np.mean(legs)) if legs and np.mean(legs) > 1e-6 else reference_leg
            scale = puppet_leg / model_leg
        if not (np.isfinite(scale) and scale > 0):
            raise PuppetError(f"--scale must be a positive number, got {scale!r}")
        self.scale = float(scale)
        # Landmarks the mapper adds itself (planted feet): constant, after the model's own.
        self.real_names = self.names
        self.planted: dict[str, np.ndarray] = {}

    def stack(self, marks: Mapping[str, np.ndarray]) -> np.ndarray:
        """Frames (F, 3) per landmark -> (F, L, 3) in this placement's order."""
        if self.planted:
            n_frames = marks[self.real_names[0]].shape[0]
            marks = {
                **marks,
                **{k: np.broadcast_to(v, (n_frames, 3)) for k, v in self.planted.items()},
            }
        try:
            return np.stack([marks[k] for k in self.names], axis=1)
        except KeyError as exc:
            raise missing_landmark(exc.args[0]) from None

    def displacements(self, stacked: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Scaled displacements from the start (F, L, 3) in the model's pelvis frame, and the
        model's starting forward as seen from its pelvis now (F, 3): R(t)^T R(0) x."""
        n_frames = stacked.shape[0]
        origin, rot = _frames_of(stacked, self.slot, n_frames)
        local = np.matmul(stacked - origin[:, None, :], rot)  # rows: R^T (p - o)
        forward = rot.transpose(0, 2, 1) @ self.rot0[:, 0]
        return self.scale * (local - self.start), forward


class IKMapper:
    """Landmark trajectories or live frames -> joint angles (rad) in description order."""

    def __init__(self, description: Description | str = "dancer", scale: float | None = None):
        if not isinstance(description, Description):
            description = load_description(description)
        self.description = description
        self.scale_override = scale
        self.rest = description.rest
        self._rest_points = fk(description, self.rest)
        self._groups = [
            _LimbGroup(
                description, [lb for lb in description.limbs if lb.kind == kind], self._rest_points
            )
            for kind in ("leg", "arm")
            if any(lb.kind == kind for lb in description.limbs)
        ]
        legs = [g for g in self._groups if g.kind == "leg"]
        self.puppet_leg = (
            float(np.mean(_norm(legs[0].rest_end))) if legs else description.reference_leg_length
        )
        self._clamp_counts = np.zeros(len(description.joints), dtype=np.int64)
        self._placement: Placement | None = None
        self._live = None  # the `reset` placement's FrameSolver, for map_frame
        self._plans: dict[tuple[str, ...], list] = {}

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.description.joint_names

    @property
    def clamps(self) -> dict[str, int]:
        """Frames clamped per joint (a limit, or a target out of reach) since construction."""
        return {n: int(c) for n, c in zip(self.joint_names, self._clamp_counts, strict=True)}

    def reset_clamps(self) -> None:
        self._clamp_counts[:] = 0

    @property
    def scale(self) -> float | None:
        """The scale in use since the last `reset` (None before)."""
        return None if self._placement is None else self._placement.scale

    def _placement_for(self, first: Mapping[str, np.ndarray]) -> Placement:
        d = self.description
        placement = Placement(first, self.scale_override, d.reference_leg_length, self.puppet_leg)
        has_root = "pelvis" in first or ("hip_l" in first and "hip_r" in first)
        if d.missing_feet != "planted" or not has_root:
            return placement
        # Plant each missing foot where the puppet's rest foot is, seen from the model's
        # starting pelvis: constant in the world, so the pelvis moves over it.
        marks = {k: np.asarray(v, dtype=np.float64).reshape(1, 3) for k, v in first.items()}
        origin, rot = pelvis_frames(marks, 1)
        planted = {}
        for limb in d.limbs:
            foot = limb.landmarks[2]
            if limb.kind == "leg" and foot not in first:
                local = (self._rest_points[foot] - self._rest_points["pelvis"]) / placement.scale
                planted[foot] = origin[0] + rot[0] @ local
        if not planted:
            return placement
        augmented = Placement(
            {**first, **planted}, placement.scale, d.reference_leg_length, self.puppet_leg
        )
        augmented.real_names = placement.names
        augmented.planted = planted
        return augmented

    def reset(self, first_landmarks: Mapping[str, np.ndarray]) -> None:
        """Start a live mapping: the model's first frame is the puppet's rest pose."""
        # Imported here: the live path is built from this module's groups and placement.
        from puppet.ik_frame import FrameSolver

        self._placement = self._placement_for(known_landmarks(first_landmarks))
        self._live = FrameSolver(self._placement, self._plan(self._placement), self.rest)

    def map_frame(self, landmarks: Mapping[str, np.ndarray]) -> np.ndarray:
        """One live frame -> (J,) angles, same rules as `map_trajectory` after `reset`.

        Runs `puppet.ik_frame` (the batch formulas on Python floats): on one frame NumPy's
        per-call overhead would cost several times the arithmetic."""
        if self._live is None:
            self.reset(landmarks)
        return self._live.solve(landmarks, self._clamp_counts)

    def map_trajectory(self, landmarks: Mapping[str, np.ndarray]) -> np.ndarray:
        """(F, 3) per landmark -> (F, J) angles; the first frame is the placement start.

        A `sim.trajectory.Trajectory` works too (its ``landmark_positions()`` are used)."""
        if hasattr(landmarks, "landmark_positions"):
            landmarks = landmarks.landmark_positions()
        marks = {k: np.asarray(v, dtype=np.float64) for k, v in known_landmarks(landmarks).items()}
        if not marks:
            return np.broadcast_to(self.rest, (_frames(landmarks), len(self.rest))).copy()
        n_frames = {v.shape[0] for v in marks.values()}
        if len(n_frames) != 1:
            raise PuppetError(f"landmark trajectories differ in length: {sorted(n_frames)}")
        if n_frames.pop() == 0:
            return np.empty((0, len(self.joint_names)))
        placement = self._placement_for({k: v[0] for k, v in marks.items()})
        return self._solve(placement, placement.stack(marks))

    def _plan(self, placement: Placement) -> list:
        """Per limb group: which landmark slots feed it and which limbs are active."""
        key = placement.names
        if key not in self._plans:
            plan = []
            for g in self._groups:
                slots, present = [], []
                for limb in g.limbs:
                    row = [placement.slot.get(m, -1) for m in limb.landmarks]
                    slots.append(row)
                    present.append([s >= 0 for s in row])
                present = np.array(present)
                # A leg follows its foot; an arm follows its elbow (the hand bends it).
                active = present[:, 2] if g.kind == "leg" else present[:, 1]
                plan.append((g, np.array(slots), present, active, bool(active.all())))
            self._plans[key] = plan
        return self._plans[key]

    def _solve(self, placement: Placement, stacked: np.ndarray) -> np.ndarray:
        n = stacked.shape[0]
        if not placement.names:
            return np.broadcast_to(self.rest, (n, len(self.rest))).copy()
        disp, forward = placement.displacements(stacked)
        # A zero row for landmarks the model lacks (slot -1 picks it).
        disp = np.concatenate((disp, np.zeros((n, 1, 3))), axis=1)
        angles = np.empty((n, len(self.rest)))
        angles[:] = self.rest
        for g, slots, present, active, all_active in self._plan(placement):
            picked = disp[:, slots]  # (F, n, 3 landmarks, 3)
            root_d = picked[:, :, 0]
            mid = g.rest_mid + (picked[:, :, 1] - root_d)
            end = g.rest_end + (picked[:, :, 2] - root_d)
            if g.kind == "leg":
                out, clamped = g.solve_leg(end, mid, forward, present[:, 1])
            else:
                out, clamped = g.solve_arm(mid, end, present[:, 2])
            if not all_active:
                out = np.where(active[:, None], out, g.rest)
                clamped = clamped & active[:, None]
            angles[:, g.cols_flat] = out.reshape(n, -1)
            if clamped.any():
                self._clamp_counts[g.cols_flat] += _sum(clamped, axis=0).ravel()
        return angles


def missing_landmark(name: str) -> PuppetError:
    """The refusal for a landmark that was in the first frame and is gone (both paths)."""
    return PuppetError(
        f"landmark {name!r} was in the first frame but is missing now; "
        "a model's landmarks cannot change while it runs"
    )


def _frames(landmarks: Mapping[str, np.ndarray]) -> int:
    for v in landmarks.values():
        return int(np.asarray(v).shape[0])
    return 0


def known_landmarks(landmarks: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Only the body landmarks the mapper knows (a model may carry other particles)."""
    return {k: v for k, v in landmarks.items() if k in _LANDMARKS}
