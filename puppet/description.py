"""Puppet descriptions: what joints a puppet has, how long its limbs are, which servo is where.

A description is a TOML file people write (format in docs/puppet-format.md). Everything the
kinematics needs is checked here, once, so that the mapper and the calibration can trust it:
a bad file is refused with one line naming the file and the key (`PuppetError`).

The kinematics are fixed per limb kind rather than a free kinematic tree, because the IK is
analytic per kind:

- ``leg``: hip yaw (z), hip roll (x), hip pitch (y), knee (y), ankle (y), following the
  landmarks hip, knee, foot; segments hip offset, thigh, shin, foot.
- ``arm``: shoulder roll (x), shoulder pitch (y), elbow (y), following shoulder, elbow,
  hand; segments torso, shoulder offset, upper arm, forearm. Roll comes first so that the
  dance verbs' sideways arm raises (develop) pass above the horizontal without a gimbal
  flip; the singular direction is the arm pointing straight forward.

An axis may carry a sign ("-y") so that positive angles mean what the builder wants
(e.g. elbow flexion); the kinematics multiply by it.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from hardware.control_table import load_table
from hardware.errors import HardwareError
from puppet.errors import PuppetError

FORMAT_VERSION = 1
LANDMARKS = (
    "pelvis",
    "hip_l",
    "hip_r",
    "knee_l",
    "knee_r",
    "foot_l",
    "foot_r",
    "shoulder_l",
    "shoulder_r",
    "elbow_l",
    "elbow_r",
    "hand_l",
    "hand_r",
)
# Per limb kind: the axis line of each joint in chain order, and the segment roles.
KINDS: dict[str, dict[str, tuple[str, ...]]] = {
    "leg": {"axes": ("z", "x", "y", "y", "y"), "segments": ("root", "upper", "lower", "end")},
    "arm": {"axes": ("x", "y", "y"), "segments": ("base", "root", "upper", "lower")},
}
AXES = {"x": 0, "y": 1, "z": 2}
SIDES = {"left": 1.0, "right": -1.0}

_TOP_KEYS = {"puppet", "placement", "segments", "limb", "joint"}
_PUPPET_KEYS = {"name", "format_version", "pelvis_height", "description"}
_PLACEMENT_KEYS = {"reference_leg_length", "missing_feet"}
MISSING_FEET = ("rest", "planted")
_LIMB_KEYS = {"name", "kind", "side", "joints", "landmarks", "segments"}
_JOINT_KEYS = {"name", "servo_id", "model", "axis", "parent", "limits", "rest"}


@dataclass(frozen=True)
class Joint:
    """One servo-driven joint. ``axis_sign`` * angle is the rotation about ``axis``."""

    name: str
    servo_id: int
    model: str
    axis: str
    axis_sign: float
    parent: str
    min_rad: float
    max_rad: float
    rest: float


@dataclass(frozen=True)
class Limb:
    """A chain of joints following three landmarks (root, middle, end)."""

    name: str
    kind: str
    side: float  # +1 left (y > 0), -1 right
    joints: tuple[str, ...]
    landmarks: tuple[str, str, str]
    lengths: dict[str, float]  # segment role -> metres
    segment_names: tuple[str, ...]


@dataclass(frozen=True)
class Description:
    """A validated puppet description; joint order is the file's order everywhere."""

    name: str
    source: str
    pelvis_height: float
    reference_leg_length: float
    segments: dict[str, float]
    joints: tuple[Joint, ...]
    limbs: tuple[Limb, ...]
    # "rest": a leg whose foot the model lacks stays at rest; "planted": its foot stays
    # where it started in the world, so a model's pelvis motion (sway) moves the legs.
    missing_feet: str = "rest"

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def index(self) -> dict[str, int]:
        return {j.name: i for i, j in enumerate(self.joints)}

    @property
    def rest(self) -> np.ndarray:
        return np.array([j.rest for j in self.joints])

    @property
    def min_rad(self) -> np.ndarray:
        return np.array([j.min_rad for j in self.joints])

    @property
    def max_rad(self) -> np.ndarray:
        return np.array([j.max_rad for j in self.joints])

    def joint(self, name: str) -> Joint:
        for j in self.joints:
            if j.name == name:
                return j
        raise PuppetError(f"{self.source}: no joint named {name!r}")


def builtin_names() -> list[str]:
    """Names of the puppets shipped in puppet/puppets/."""
    folder = resources.files("puppet") / "puppets"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_description(source: str | Path = "dancer") -> Description:
    """A description from a file path or a built-in name ("dancer")."""
    text, label = _read_source(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise PuppetError(f"{label}: not valid TOML: {exc}") from None
    return parse_description(data, label)


def _read_source(source: str | Path) -> tuple[str, str]:
    path = Path(source)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise PuppetError(f"{path}: no such puppet description file")
        return path.read_text(encoding="utf-8"), str(path)
    name = str(source)
    res = resources.files("puppet") / "puppets" / f"{name}.toml"
    if not res.is_file():
        raise PuppetError(
            f"unknown puppet {name!r}: give a description file (.toml) or one of "
            f"{', '.join(builtin_names())}"
        )
    return res.read_text(encoding="utf-8"), f"puppet/puppets/{name}.toml"


def _unknown(label: str, table: str, got: dict, allowed: set[str]) -> None:
    extra = sorted(set(got) - allowed)
    if extra:
        raise PuppetError(
            f"{label}: [{table}] unknown key {extra[0]!r}; known keys: {', '.join(sorted(allowed))}"
        )


def _number(label: str, where: str, value: object, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise PuppetError(f"{label}: {where} must be a number, got {value!r}")
    if positive and value <= 0:
        raise PuppetError(f"{label}: {where} must be > 0 (metres), got {value!r}")
    return float(value)


def parse_description(data: dict, label: str = "<description>") -> Description:
    """Validate a parsed TOML description; every refusal names the file and the key."""
    _unknown(label, "top level", data, _TOP_KEYS)
    puppet = data.get("puppet")
    if not isinstance(puppet, dict):
        raise PuppetError(f"{label}: missing [puppet] table with name and format_version")
    _unknown(label, "puppet", puppet, _PUPPET_KEYS)
    name = puppet.get("name")
    if not isinstance(name, str) or not name:
        raise PuppetError(f"{label}: [puppet] name must be a non-empty string")
    version = puppet.get("format_version")
    if version != FORMAT_VERSION:
        raise PuppetError(
            f"{label}: [puppet] format_version is {version!r}; this program reads {FORMAT_VERSION}"
        )
    pelvis_height = _number(
        label, "[puppet] pelvis_height", puppet.get("pelvis_height"), positive=True
    )
    placement = data.get("placement", {})
    if not isinstance(placement, dict):
        raise PuppetError(f"{label}: [placement] must be a table (reference_leg_length, ...)")
    _unknown(label, "placement", placement, _PLACEMENT_KEYS)
    ref_leg = _number(
        label,
        "[placement] reference_leg_length",
        placement.get("reference_leg_length", 0.9),
        positive=True,
    )
    missing_feet = placement.get("missing_feet", "rest")
    if missing_feet not in MISSING_FEET:
        raise PuppetError(
            f"{label}: [placement] missing_feet {missing_feet!r} must be one of "
            f"{', '.join(MISSING_FEET)}"
        )
    segments_raw = data.get("segments")
    if not isinstance(segments_raw, dict) or not segments_raw:
        raise PuppetError(f"{label}: missing [segments] table (segment lengths in metres)")
    segments = {
        k: _number(label, f"[segments] {k}", v, positive=True) for k, v in segments_raw.items()
    }

    joints = _parse_joints(data.get("joint"), label)
    by_name = {j.name: j for j in joints}
    limbs = _parse_limbs(data.get("limb"), label, segments, by_name)
    used = [n for limb in limbs for n in limb.joints]
    for j in joints:
        if j.name not in used:
            raise PuppetError(
                f"{label}: [[joint]] {j.name!r} belongs to no [[limb]]; add it to a limb's joints"
            )
    return Description(
        name=name,
        source=label,
        pelvis_height=pelvis_height,
        reference_leg_length=ref_leg,
        missing_feet=missing_feet,
        segments=segments,
        joints=tuple(joints),
        limbs=tuple(limbs),
    )


def _parse_joints(raw: object, label: str) -> list[Joint]:
    if not isinstance(raw, list) or not raw:
        raise PuppetError(f"{label}: no [[joint]] entries; a puppet needs joints")
    joints: list[Joint] = []
    names: set[str] = set()
    ids: dict[int, str] = {}
    for i, entry in enumerate(raw):
        where = f"[[joint]] #{i + 1}"
        if not isinstance(entry, dict):
            raise PuppetError(f"{label}: {where} must be a table: write [[joint]] with keys")
        name = entry.get("name")
        if not isinstance(name, str) or not name:
            raise PuppetError(f"{label}: {where} needs a name")
        where = f"[[joint]] {name!r}"
        _unknown(label, f"joint {name!r}", entry, _JOINT_KEYS)
        if name in names:
            raise PuppetError(f"{label}: {where} appears twice; joint names must be unique")
        names.add(name)
        for key in ("servo_id", "model", "axis", "parent", "limits", "rest"):
            if key not in entry:
                raise PuppetError(f"{label}: {where} is missing key {key!r}")
        sid = entry["servo_id"]
        if isinstance(sid, bool) or not isinstance(sid, int) or not 0 <= sid <= 252:
            raise PuppetError(f"{label}: {where} servo_id must be an integer 0..252, got {sid!r}")
        if sid in ids:
            raise PuppetError(
                f"{label}: {where} servo_id {sid} is already used by joint {ids[sid]!r}; "
                "every joint needs its own servo ID"
            )
        ids[sid] = name
        model = entry["model"]
        try:
            table = load_table(str(model))
        except HardwareError as exc:
            raise PuppetError(f"{label}: {where} model: {exc}") from None
        axis = str(entry["axis"])
        sign = -1.0 if axis.startswith("-") else 1.0
        bare = axis.lstrip("+-")
        if bare not in AXES:
            raise PuppetError(f"{label}: {where} axis {axis!r} must be x, y, z or -x, -y, -z")
        limits = entry["limits"]
        if not isinstance(limits, list) or len(limits) != 2:
            raise PuppetError(f"{label}: {where} limits must be [min, max] in radians")
        lo = _number(label, f"{where} limits[0]", limits[0])
        hi = _number(label, f"{where} limits[1]", limits[1])
        if not lo < hi:
            raise PuppetError(f"{label}: {where} limits min {lo} must be below max {hi}")
        # Position mode spans one turn: ticks 0..4095 of the servo's position register.
        reg = table.max_position_limit
        span = (int(reg.high) - int(reg.low)) * reg.scale
        if hi - lo > span:
            raise PuppetError(
                f"{label}: {where} limits span {hi - lo:.3f} rad, more than the {span:.3f} rad "
                f"a {table.name} reaches in position mode; narrow the limits"
            )
        rest = _number(label, f"{where} rest", entry["rest"])
        if not lo <= rest <= hi:
            raise PuppetError(f"{label}: {where} rest {rest} is outside its limits [{lo}, {hi}]")
        joints.append(Joint(name, sid, table.name, bare, sign, str(entry["parent"]), lo, hi, rest))
    return joints


def _parse_limbs(
    raw: object, label: str, segments: dict[str, float], by_name: dict[str, Joint]
) -> list[Limb]:
    if not isinstance(raw, list) or not raw:
        raise PuppetError(f"{label}: no [[limb]] entries; a puppet needs legs or arms")
    limbs: list[Limb] = []
    claimed: dict[str, str] = {}
    seen_names: set[str] = set()
    for i, entry in enumerate(raw):
        if not isinstance(entry, dict):
            raise PuppetError(
                f"{label}: [[limb]] #{i + 1} must be a table: write [[limb]] with keys"
            )
        name = entry.get("name")
        if not isinstance(name, str) or not name:
            raise PuppetError(f"{label}: [[limb]] #{i + 1} needs a name")
        where = f"[[limb]] {name!r}"
        _unknown(label, f"limb {name!r}", entry, _LIMB_KEYS)
        if name in seen_names:
            raise PuppetError(f"{label}: {where} appears twice")
        seen_names.add(name)
        kind = entry.get("kind")
        if not isinstance(kind, str) or kind not in KINDS:
            raise PuppetError(f"{label}: {where} kind {kind!r} must be one of {', '.join(KINDS)}")
        spec = KINDS[kind]
        side = entry.get("side")
        if not isinstance(side, str) or side not in SIDES:
            raise PuppetError(f"{label}: {where} side {side!r} must be 'left' or 'right'")
        jnames = entry.get("joints")
        if not isinstance(jnames, list) or len(jnames) != len(spec["axes"]):
            raise PuppetError(
                f"{label}: {where} joints must list {len(spec['axes'])} joints for a {kind} "
                f"(axes {', '.join(spec['axes'])})"
            )
        parent = "pelvis"
        for jn, axis in zip(jnames, spec["axes"], strict=True):
            if not isinstance(jn, str) or jn not in by_name:
                raise PuppetError(
                    f"{label}: {where} joints names unknown joint {jn!r}; define it as a [[joint]]"
                )
            if jn in claimed:
                raise PuppetError(f"{label}: {where} joint {jn!r} is already in {claimed[jn]!r}")
            claimed[jn] = name
            j = by_name[jn]
            if j.axis != axis:
                raise PuppetError(
                    f"{label}: [[joint]] {jn!r} axis {j.axis!r}: in a {kind} this joint turns "
                    f"about {axis} (a sign is allowed: '-{axis}')"
                )
            if j.parent != parent:
                raise PuppetError(
                    f"{label}: [[joint]] {jn!r} parent {j.parent!r}: in limb {name!r} it must be "
                    f"{parent!r}"
                )
            parent = jn
        marks = entry.get("landmarks")
        if not isinstance(marks, list) or len(marks) != 3:
            raise PuppetError(f"{label}: {where} landmarks must be [root, middle, end]")
        for m in marks:
            if not isinstance(m, str) or m not in LANDMARKS:
                raise PuppetError(
                    f"{label}: {where} landmarks: unknown landmark {m!r}; known: "
                    f"{', '.join(LANDMARKS)}"
                )
        segs = entry.get("segments")
        if not isinstance(segs, list) or len(segs) != len(spec["segments"]):
            raise PuppetError(
                f"{label}: {where} segments must name {len(spec['segments'])} segments "
                f"({', '.join(spec['segments'])})"
            )
        for s in segs:
            if not isinstance(s, str) or s not in segments:
                raise PuppetError(
                    f"{label}: {where} segments: missing segment {s!r}; define it in [segments]"
                )
        lengths = {role: segments[s] for role, s in zip(spec["segments"], segs, strict=True)}
        limbs.append(
            Limb(name, kind, SIDES[side], tuple(jnames), tuple(marks), lengths, tuple(segs))
        )
    return limbs
