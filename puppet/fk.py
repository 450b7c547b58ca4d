"""Forward kinematics: joint angles -> the puppet's joint and end points (puppet frame).

The puppet frame is the one the mapper places targets in: metres, x forward, y left, z up,
origin on the floor under the pelvis centre; the pelvis sits on its stand at
``pelvis_height``. Vectorised over frames: ``angles`` is (J,) or (F, J) and every point comes
back as (3,) or (F, 3).

Rotation conventions (see docs/puppet-format.md): a joint turns its child segment by
``axis_sign * angle`` about its axis, right-handed, composed from the pelvis outwards:

- leg:  R = Rz(yaw) Rx(roll) Ry(pitch); knee at hip + R (0, 0, -thigh);
        R2 = R Ry(knee); ankle ("foot") at knee + R2 (0, 0, -shin);
        R3 = R2 Ry(ankle); toe at ankle + R3 (foot, 0, 0).
- arm:  R = Rx(roll) Ry(pitch); elbow at shoulder + R (0, 0, -upper_arm);
        R2 = R Ry(elbow); hand at elbow + R2 (0, 0, -forearm).
"""

from __future__ import annotations

import numpy as np

from puppet.description import Description, Limb


def rotation(axis: str, angle: np.ndarray) -> np.ndarray:
    """Right-handed rotation matrices (..., 3, 3) about a principal axis."""
    c, s = np.cos(angle), np.sin(angle)
    o, z = np.ones_like(c), np.zeros_like(c)
    if axis == "x":
        rows = ((o, z, z), (z, c, -s), (z, s, c))
    elif axis == "y":
        rows = ((c, z, s), (z, o, z), (-s, z, c))
    else:
        rows = ((c, -s, z), (s, c, z), (z, z, o))
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def _apply(r: np.ndarray, v: tuple[float, float, float]) -> np.ndarray:
    return r @ np.asarray(v, dtype=np.float64)


def side_suffix(limb: Limb) -> str:
    return "_l" if limb.side > 0 else "_r"


def limb_root(description: Description, limb: Limb) -> np.ndarray:
    """Where a limb's first joint sits on the (fixed) pelvis/torso, puppet frame."""
    lengths = limb.lengths
    if limb.kind == "leg":
        return np.array([0.0, limb.side * lengths["root"], description.pelvis_height])
    return np.array([0.0, limb.side * lengths["root"], description.pelvis_height + lengths["base"]])


def fk(description: Description, angles: np.ndarray) -> dict[str, np.ndarray]:
    """Joint and end points for one pose (J,) or a trajectory (F, J).

    Keys: ``pelvis``, ``chest`` (shoulder line centre, if the puppet has arms), ``head``
    (if a ``head`` segment exists), each limb's three landmarks (e.g. ``hip_l``, ``knee_l``,
    ``foot_l``; ``foot`` is the ankle point) and, for legs, the toe (``toe_l``).
    """
    q = np.asarray(angles, dtype=np.float64)
    single = q.ndim == 1
    if single:
        q = q[None, :]
    if q.shape[-1] != len(description.joints):
        raise ValueError(
            f"angles have {q.shape[-1]} joints; the puppet has {len(description.joints)}"
        )
    frames = q.shape[0]
    index = description.index
    sign = {j.name: j.axis_sign for j in description.joints}
    pelvis = np.array([0.0, 0.0, description.pelvis_height])
    points: dict[str, np.ndarray] = {"pelvis": np.broadcast_to(pelvis, (frames, 3)).copy()}

    def a(name: str) -> np.ndarray:
        return sign[name] * q[:, index[name]]

    for limb in description.limbs:
        j = limb.joints
        root = np.broadcast_to(limb_root(description, limb), (frames, 3))
        lengths = limb.lengths
        if limb.kind == "leg":
            r1 = rotation("z", a(j[0])) @ rotation("x", a(j[1])) @ rotation("y", a(j[2]))
            knee = root + _apply(r1, (0.0, 0.0, -lengths["upper"]))
            r2 = r1 @ rotation("y", a(j[3]))
            ankle = knee + _apply(r2, (0.0, 0.0, -lengths["lower"]))
            r3 = r2 @ rotation("y", a(j[4]))
            toe = ankle + _apply(r3, (lengths["end"], 0.0, 0.0))
            ends = (root.copy(), knee, ankle)
            points["toe" + side_suffix(limb)] = toe
        else:
            r1 = rotation("x", a(j[0])) @ rotation("y", a(j[1]))
            elbow = root + _apply(r1, (0.0, 0.0, -lengths["upper"]))
            r2 = r1 @ rotation("y", a(j[2]))
            hand = elbow + _apply(r2, (0.0, 0.0, -lengths["lower"]))
            ends = (root.copy(), elbow, hand)
            points["chest"] = np.broadcast_to(
                pelvis + np.array([0.0, 0.0, lengths["base"]]), (frames, 3)
            ).copy()
        for name, p in zip(limb.landmarks, ends, strict=True):
            points[name] = p
    if "chest" in points and "head" in description.segments:
        points["head"] = points["chest"] + np.array([0.0, 0.0, description.segments["head"]])
    if single:
        return {k: v[0] for k, v in points.items()}
    return points
