"""Basin-triggered verbs (paper section 4): sway, squat down, develop, turn.

Coordinates: metres, z up, x forward, y to the dancer's left; the pelvis stands at about
0.9 m, feet on the floor z = 0. Each builder returns a model document (see base.py).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sim.verbs import quality as q
from sim.verbs import tempo
from sim.verbs.base import DT, Param, Verb, choice, fixed, mass, model_table, spring

PELVIS_Z = 0.9
G = 9.81

# ----------------------------------------------------------------------------- sway

SWAY_SHAPES = {0: "circle", 1: "eight", 2: "U"}
# The stationary "cup" orbit of the 2:1 swinging spring: forward offset B = C * A^2 / L at
# the lateral extremes (found numerically for this model; a U that keeps its shape).
U_CUP = 1.875
# The eight (phases a quarter apart) is not a stationary orbit of the 2:1 swinging spring:
# its two swings trade energy over a few cycles (the eight breathes thinner and back).
EIGHT_FORWARD = 1.0 / 3.0  # forward-back amplitude of the eight over the lateral one
U_STIFFENING = 2.04  # relative frequency rise of that orbit per (amplitude / reach)^2


def build_sway(v: dict[str, float]) -> dict[str, Any]:
    """Two masses (basin, anchor) and one spring; a constant pull gives the spring tension.

    The anchor stands `reach` in front of the basin and the basin is pulled back by a
    constant force F (the weight it carries on its heels): the spring is then stretched to
    `reach` at rest, its axial stiffness k acts forward-back (x) and its tension F gives the
    lateral (y) stiffness F / reach. With rest length 0 both are equal and the hip circles;
    with rest length 3/4 reach the forward-back frequency is twice the lateral one (the
    2:1 swinging spring): the hip draws an eight or a U depending on the phase it starts with.
    """
    shape = choice(v, "shape")
    m = v["basin_mass"] * q.mass_factor(v)
    reach = v["reach"]
    amp = v["amplitude"] * q.impulse_factor(v)
    z = v["damping"] * q.motor_damping_factor(v)
    w = tempo.omega(v["bpm"], SWAY.beats)
    ratio = 0.0 if shape == 0 else 0.75
    # the lateral mode: a mass m on the lateral stiffness F / reach (damped only if circle:
    # a rest-length spring's damper acts along the link, i.e. forward-back)
    carried = m + v["load_mass"] * q.mass_factor(v)
    if shape == 2:  # the cup orbit runs faster with amplitude: its measured backbone
        w /= 1.0 + U_STIFFENING * (amp / reach) ** 2
    k_lat = tempo.stiffness(carried, w, DT, z if shape == 0 else 0.0) - v["load_stiffness"]
    k = k_lat / (1.0 - ratio)
    pull = k * reach * (1.0 - ratio)
    if shape == 0:  # circle: start at the left, moving forward
        pos, vel = (0.0, amp, PELVIS_Z), (amp * w, 0.0, 0.0)
    elif shape == 1:  # eight: through the centre, forward-back at twice the lateral rate
        b = EIGHT_FORWARD * amp
        pos, vel = (0.0, 0.0, PELVIS_Z), (2.0 * w * b, amp * w, 0.0)
    else:  # U: from the left extreme, pulled back by the cup offset
        b = U_CUP * amp * amp / reach
        pos, vel = (-b, amp, PELVIS_Z), (0.0, 0.0, 0.0)
    basin = mass("basin", m, pos, vel)
    basin["force"] = [-pull, 0.0, 0.0]
    return {
        "model": model_table("sway", f"to sway (paper 4.1): the hip draws a {SWAY_SHAPES[shape]}"),
        "mass": [basin, fixed("anchor", (reach, 0.0, PELVIS_Z))],
        "link": [
            spring(
                "basin",
                "anchor",
                k,
                z,
                rest_length=ratio * reach,
                axes="xy",
                name="sway spring",
            )
        ],
        "landmarks": {"pelvis": "basin"},
    }


SWAY = Verb(
    name="sway",
    summary="2 masses, 1 spring: the hip circles, draws an eight or swings in a U",
    section="4.1",
    beats=2.0,
    cycle="one side-to-side (left-right-left) hip cycle",
    view="floor",
    params=(
        Param("shape", "code", "hip path", 0, SWAY_SHAPES),
        Param("basin_mass", "kg", "mass of the basin (the motor)", 10.0, above=0.0),
        Param("amplitude", "m", "lateral reach of the hip from its centre", 0.06, above=0.0),
        Param(
            "reach", "m", "distance from the basin to the spring's anchor in front", 0.5, above=0.0
        ),
        Param("damping", "N s/m", "damper of the spring (0: a sustained sway)", 0.0, at_least=0.0),
        Param(
            "load_mass", "kg", "mass the basin drives through links (figures)", 0.0, at_least=0.0
        ),
        Param("load_stiffness", "N/m", "lateral stiffness those links add (figures)", 0.0),
    ),
    builder=build_sway,
)

# ----------------------------------------------------------------------------- squat down


def squat_geometry(v: dict[str, float]) -> dict[str, np.ndarray]:
    """Hip, knee and foot of the standing leg, the knee slightly bent outward (turned
    `knee_forward` toward the front), and the horizontal normal of the leg's plane."""
    side = 1.0 if v["side"] >= 0 else -1.0
    y = side * v["hip_width"] / 2.0
    hip = np.array([0.0, y, PELVIS_Z])
    foot = np.array([0.0, y, 0.0])
    f = v["knee_forward"]
    out = np.array([math.sin(f), side * math.cos(f), 0.0])
    normal = np.array([side * math.cos(f), -math.sin(f), 0.0])
    knee = 0.5 * (hip + foot) + v["knee_bend"] * out
    return {"hip": hip, "knee": knee, "foot": foot, "out": out, "normal": normal}


KNEE_PLANE_REACH = 5.0  # m: the anchor of the knee's plane hold, far along the normal


def squat_effective_mass(v: dict[str, float], m_hip: float, m_knee: float) -> float:
    """Mass the hip's vertical bounce carries at the squatted rest pose (knee included).

    With equal thigh and shin the knee sits at half the hip height and moves outward by
    dr/dz = -(z/2) / (2 r) per metre of hip descent, so it adds m_knee (1/4 + (dr/dz)^2).
    """
    g = squat_geometry(v)
    seg = float(np.linalg.norm(g["hip"] - g["knee"]))
    z_rest = PELVIS_Z - v["depth"]
    r = math.sqrt(max(seg * seg - (z_rest / 2.0) ** 2, 1e-9))
    drdz = (z_rest / 2.0) / (2.0 * r)
    return m_hip + m_knee * (0.25 + drdz * drdz)


def build_squat(v: dict[str, float]) -> dict[str, Any]:
    """Hip, knee, foot: a triangle of three visco-elastic links (paper figure 2).

    The thigh and shin links are stiff (the leg keeps its length); the hip-foot link is the
    soft one the hip sinks on under its own weight. The knee, the lightest mass, is pushed
    down and outward as the triangle folds; the foot's reaction brings it back to a static
    balance. The hip is held over the foot by a horizontal spring to a guide (what the rest
    of the body does); in salsa the sway's basin takes that role.
    """
    side = 1.0 if v["side"] >= 0 else -1.0
    suffix = "l" if side > 0 else "r"
    g = squat_geometry(v)
    mf = q.mass_factor(v)
    m_hip, m_knee = v["hip_mass"] * mf, v["knee_mass"] * mf
    w = tempo.omega(v["bpm"], SQUAT.beats)
    m_eff = squat_effective_mass(v, m_hip, m_knee)
    z_hf = 2.0 * v["damping_ratio"] * m_eff * w * q.motor_damping_factor(v)
    k_hf = tempo.stiffness(m_eff, w, DT, z_hf)
    # rest length chosen so the static balance is `depth` below the start, whatever k is
    weight = (m_hip + m_knee / 2.0) * G
    rest_hf = PELVIS_Z - v["depth"] + weight / k_hf
    k_seg = v["leg_stiffness"] * q.inner_stiffness_factor(v)
    z_seg = v["leg_damping"] * q.inner_damping_factor(v)
    masses = [
        mass("hip", m_hip, g["hip"]),
        mass("knee", m_knee, g["knee"]),
        fixed("foot", g["foot"]),
        fixed("knee_plane", g["knee"] + KNEE_PLANE_REACH * g["normal"]),
    ]
    links = [
        spring("hip", "knee", k_seg, z_seg, name="thigh"),
        spring("knee", "foot", k_seg, z_seg, name="shin"),
        spring("hip", "foot", k_hf, z_hf, rest_length=rest_hf, name="fold"),
        # the triangle is planar (paper fig. 2): the foot's grip keeps the knee in the leg's
        # plane; without it the knee could spin freely about the hip-foot line. A long
        # horizontal spring along the plane's normal resists leaving the plane (first order)
        # and barely the folding in it (second order: 6 mm of stretch for 25 cm of fold)
        spring(
            "knee",
            "knee_plane",
            v["knee_hold"],
            v["knee_hold"] * 0.02,
            rest_length=KNEE_PLANE_REACH,
            axes="xy",
            name="knee plane",
        ),
    ]
    if v["guide_stiffness"] > 0:
        masses.append(fixed("guide", g["hip"]))
        links.append(
            spring(
                "hip",
                "guide",
                v["guide_stiffness"],
                v["guide_damping"],
                rest_length=0.0,
                axes="xy",
                name="guide",
            )
        )
    return {
        "model": model_table("squat-down", "to squat down (paper 4.2)", gravity=True),
        "mass": masses,
        "link": links,
        "landmarks": {f"hip_{suffix}": "hip", f"knee_{suffix}": "knee", f"foot_{suffix}": "foot"},
    }


SQUAT = Verb(
    name="squat-down",
    summary="hip, knee, foot triangle: the light knee folds down and out, then settles",
    section="4.2",
    beats=2.0,
    cycle="one bounce of the hip on the folding leg (down on the first beat)",
    view="front",
    params=(
        Param("side", "code", "which leg", 1, {1: "left", -1: "right"}),
        Param("hip_mass", "kg", "mass of the hip (sinks under its weight)", 8.0, above=0.0),
        Param("knee_mass", "kg", "mass of the knee (the smallest)", 0.5, above=0.0),
        Param("depth", "m", "how far the hip rests below its start", 0.15, above=0.0, at_most=0.4),
        Param(
            "damping_ratio",
            "1",
            "damping of the hip's bounce (fraction of critical)",
            0.3,
            at_least=0.0,
            at_most=0.95,
        ),
        Param(
            "leg_stiffness",
            "N/m",
            "thigh and shin links (the leg keeps its length)",
            2.0e4,
            above=0.0,
        ),
        Param("leg_damping", "N s/m", "thigh and shin dampers", 5.0, at_least=0.0),
        Param("knee_bend", "m", "initial knee offset from the hip-foot line", 0.03, above=0.0),
        Param("knee_hold", "N/m", "keeps the knee in the leg's plane", 300.0, at_least=0.0),
        Param(
            "knee_forward",
            "rad",
            "knee direction: 0 straight out (the paper's sideways knee), pi/2 forward",
            0.5,
            at_least=0.0,
            at_most=1.5708,
        ),
        Param("hip_width", "m", "distance between the two hips", 0.2, at_least=0.0),
        Param(
            "guide_stiffness",
            "N/m",
            "horizontal hold of the hip (0: no guide)",
            3000.0,
            at_least=0.0,
        ),
        Param("guide_damping", "N s/m", "damper of the hold", 60.0, at_least=0.0),
    ),
    builder=build_squat,
)

# ----------------------------------------------------------------------------- develop

DEVELOP_STYLES = {0: "fluid", 1: "jerky"}
# per style: (hand kg, finger kg, forearm N/m, hand link N/m, damping N s/m per link)
_DEVELOP_FOLLOW = {0: 0.742, 1: 1.678}
DEVELOP_REFERENCE_BPM = 100.0
_DEVELOP_CHAIN = {0: (0.6, 0.3, 100.0, 30.0, 8.0), 1: (0.2, 0.05, 8000.0, 4000.0, 0.02)}


def develop_pose(side: float, folded: float) -> dict[str, np.ndarray]:
    """Shoulder, elbow, hand, finger: the developed arm out to the side and a little forward."""
    shoulder = np.array([0.0, side * 0.2, 1.45])
    out = np.array([0.35, side * 0.93, 0.1])
    out /= np.linalg.norm(out)
    elbow = shoulder + 0.28 * out
    hand = elbow + 0.26 * out
    finger = hand + 0.09 * out
    # folded start: the elbow lowered toward the body by `folded` radians about the shoulder
    down = np.array([0.0, 0.0, -1.0])
    axis = np.cross(out, down)
    axis /= np.linalg.norm(axis)

    def rot(p: np.ndarray, ang: float) -> np.ndarray:
        r = p - shoulder
        c, s = math.cos(ang), math.sin(ang)
        return shoulder + r * c + np.cross(axis, r) * s + axis * (axis @ r) * (1 - c)

    return {
        "shoulder": shoulder,
        "target": elbow,
        "elbow": rot(elbow, folded),
        "hand": rot(hand, folded),
        "finger": rot(finger, folded),
    }


def build_develop(v: dict[str, float]) -> dict[str, Any]:
    """Shoulder (fixed), elbow, hand, finger on visco-elastic links; the elbow is pulled.

    The motor is a spring pulling the elbow toward the developed pose. The elbow starts
    folded and unfolds; hand and finger only follow through their links, so the motion
    runs down the arm like a wave (paper figure 3). Soft, heavy, damped links give the
    fluid development; stiff, light, barely damped ones the jerky, rigid-like one.
    """
    side = 1.0 if v["side"] >= 0 else -1.0
    suffix = "l" if side > 0 else "r"
    style = choice(v, "style")
    p = develop_pose(side, v["fold"] * q.impulse_factor(v))
    mf = q.mass_factor(v)
    m_hand, m_finger, k_fore, k_hand, z_chain = _DEVELOP_CHAIN[style]
    m_el = v["elbow_mass"] * mf
    m_hand, m_finger = m_hand * mf, m_finger * mf
    w = tempo.omega(v["bpm"], DEVELOP.beats)
    # The arm is tuned at a reference tempo and scaled to the asked one by similarity:
    # every stiffness x (w/w_ref)^2 and damper x (w/w_ref) replays the same motion faster
    # or slower, so the measured share below holds at every tempo.
    sim2 = (w / tempo.omega(DEVELOP_REFERENCE_BPM, DEVELOP.beats)) ** 2
    k_fore *= q.inner_stiffness_factor(v) * mf * sim2
    k_hand *= q.inner_stiffness_factor(v) * mf * sim2
    z_chain *= v["chain_damping"] * q.inner_damping_factor(v) * mf * math.sqrt(sim2)
    z_pull = v["pull_damping"] * q.motor_damping_factor(v)
    k_ua = v["upper_arm_stiffness"] * mf * sim2
    # The pull drags the elbow and, through the chain, the hand and finger; the elbow also
    # runs on an arc about the shoulder while the pull is straight. A linearisation at the
    # developed pose sees neither (the links are perpendicular to the elbow's path), so the
    # unfolding mode's mass m_elbow + follow * (m_hand + m_finger) uses the measured
    # `follow` of this model at the reference fold (fluid 0.742, jerky 1.678).
    carried = m_el + _DEVELOP_FOLLOW[style] * (m_hand + m_finger)
    k_pull = tempo.stiffness(carried, w, DT, z_pull)
    return {
        "model": model_table("develop", f"to develop (paper 4.3), {DEVELOP_STYLES[style]}"),
        "mass": [
            fixed("shoulder", p["shoulder"]),
            mass("elbow", m_el, p["elbow"]),
            mass("hand", m_hand, p["hand"]),
            mass("finger", m_finger, p["finger"]),
            fixed("motor", p["target"]),
        ],
        "link": [
            spring("shoulder", "elbow", k_ua, 0.0, name="upper arm"),
            spring("elbow", "hand", k_fore, z_chain, name="forearm"),
            spring("hand", "finger", k_hand, z_chain, name="hand"),
            spring("elbow", "motor", k_pull, z_pull, rest_length=0.0, name="pull"),
        ],
        "landmarks": {
            f"shoulder_{suffix}": "shoulder",
            f"elbow_{suffix}": "elbow",
            f"hand_{suffix}": "hand",
        },
    }


DEVELOP = Verb(
    name="develop",
    summary="shoulder-elbow-hand-finger chain pulled at the elbow: a wave to the fingers",
    section="4.3",
    beats=4.0,
    cycle="one unfold-fold of the arm",
    view="front",
    params=(
        Param("style", "code", "propagation along the arm", 0, DEVELOP_STYLES),
        Param("side", "code", "which arm", 1, {1: "left", -1: "right"}),
        Param("elbow_mass", "kg", "mass of the elbow (the pulled point)", 1.5, above=0.0),
        Param(
            "fold",
            "rad",
            "how folded the arm starts (elbow angle below the pose)",
            0.7,
            at_least=0.0,
            at_most=1.5,
        ),
        Param("upper_arm_stiffness", "N/m", "shoulder-elbow link", 5000.0, above=0.0),
        Param(
            "chain_damping",
            "1",
            "damping of forearm and hand links, times the style's own (0: none)",
            1.0,
            at_least=0.0,
        ),
        Param(
            "pull_damping",
            "N s/m",
            "damper of the pull (0: it keeps developing)",
            0.0,
            at_least=0.0,
        ),
    ),
    builder=build_develop,
)

# ----------------------------------------------------------------------------- turn

TURN_SIDES = {0: "equal", 1: "left heavier", -1: "right heavier"}
TURN_SOFTENING = 0.2  # relative period increase per (twist / lead)^2, measured


def turn_pose(v: dict[str, float]) -> dict[str, np.ndarray]:
    """The rest pose: the left foot a little forward, the right one back (the weight
    transfer that starts a turn). Not coplanar: a flat tetrahedron would have no first-order
    stiffness against the twist."""
    half_hip, half_foot, lead = v["hip_width"] / 2.0, v["stance"] / 2.0, v["lead"] / 2.0
    return {
        "hip_l": np.array([0.0, half_hip, PELVIS_Z]),
        "hip_r": np.array([0.0, -half_hip, PELVIS_Z]),
        "foot_l": np.array([lead, half_foot, 0.0]),
        "foot_r": np.array([-lead, -half_foot, 0.0]),
    }


_TURN_NAMES = ("hip_l", "hip_r", "foot_l", "foot_r")
_TURN_PAIRS = [(a, b) for a in range(4) for b in range(a + 1, 4)]


def hip_yaw(hip_l: np.ndarray, hip_r: np.ndarray) -> np.ndarray:
    """Yaw (rad) of the hip line, 0 when the left hip is straight left of the right one."""
    d = np.asarray(hip_l) - np.asarray(hip_r)
    return np.arctan2(-d[..., 0], d[..., 1])


def torsion_mode(
    kmat: np.ndarray, m3: np.ndarray, rest: dict[str, np.ndarray]
) -> tuple[float, np.ndarray]:
    """(lambda 1/s^2, (4, 3) displacement per radian of hip yaw) of the torsion mode.

    The torsion is the vibration mode a pure hip twist excites most (rigid motions, with
    zero eigenvalue, excluded); its shape also turns the feet the other way.
    """
    root = 1.0 / np.sqrt(m3)
    values, vectors = np.linalg.eigh(kmat * root[:, None] * root[None, :])
    twist = np.zeros((4, 3))
    for k, name in enumerate(("hip_l", "hip_r")):
        x, y, _ = rest[name]
        twist[k] = (-y, x, 0.0)  # d/dtheta of a rotation about the vertical
    q = vectors.T @ (twist.ravel() * np.sqrt(m3))
    energy = values * q * q
    energy[values < 1e-9 * values.max()] = 0.0
    best = int(np.argmax(energy))
    shape = (vectors[:, best] * root).reshape(4, 3)
    yaw = float(hip_yaw(rest["hip_l"] + 1e-6 * shape[0], rest["hip_r"] + 1e-6 * shape[1]))
    return float(values[best]), shape * (1e-6 / yaw)


def build_turn(v: dict[str, float]) -> dict[str, Any]:
    """Two hips and two feet, six links (every pair): a small hip rotation twists the body.

    The links' rest lengths are those of the standing pose; the hips start rotated by
    `twist` about the vertical (the feet slightly the other way, as the torsion mode
    has it), so the torsion between hips and feet makes the hip line turn back and forth
    (the helix of paper figure 4). With one side heavier the heavier hip moves less: the
    turning axis shifts to that side.
    """
    rest = turn_pose(v)
    mf = q.mass_factor(v)
    heavy = choice(v, "heavy_side")
    masses = {
        "hip_l": v["hip_mass"],
        "hip_r": v["hip_mass"],
        "foot_l": v["foot_mass"],
        "foot_r": v["foot_mass"],
    }
    if heavy:
        for name in ("hip_l", "foot_l") if heavy > 0 else ("hip_r", "foot_r"):
            masses[name] *= v["heavy_ratio"]
    masses = {k: m * mf for k, m in masses.items()}
    # stiffness: relative stiffnesses scaled so the torsion mode sits on the beat (every
    # eigenvalue scales with a common stiffness factor)
    positions = np.array([rest[n] for n in _TURN_NAMES])
    # hip-hip and foot-foot links are inner (the body's own holding): flow stiffens them
    inner = q.inner_stiffness_factor(v)
    relative = {(0, 1): inner, (2, 3): inner}
    base = [(a, b, relative.get((a, b), 1.0)) for a, b in _TURN_PAIRS]
    m3 = np.repeat([masses[n] for n in _TURN_NAMES], 3)
    lam1, shape = torsion_mode(tempo.stiffness_matrix(positions, base), m3, rest)
    # the start: the hips turned by `twist` about the vertical, the feet by what the
    # torsion mode asks (a pure mode: the body twists back and forth on one rhythm)
    twist = v["twist"] * q.impulse_factor(v)
    start = {n: rest[n] + twist * shape[k] for k, n in enumerate(_TURN_NAMES)}
    w = tempo.omega(v["bpm"], TURN.beats)
    # stiffness-proportional damping: every link z = beta k gives the mode rate beta lambda
    zeta = v["damping_ratio"] * q.motor_damping_factor(v)
    beta = 2.0 * zeta / w
    lam = tempo.per_mass_eigenvalue(w, DT, 0.0)
    for _ in range(50):  # fixed point: the rate depends on lambda itself
        lam = tempo.per_mass_eigenvalue(w, DT, beta * lam)
    # the torsion softens with its amplitude (second-order length changes of the links):
    # the measured backbone of this model is a period longer by 0.2 (twist / lead)^2
    # (damped, the amplitude decays: use its mean square over the first two cycles)
    decay = 16.0 * math.pi * zeta
    mean_square = (1.0 - math.exp(-decay)) / decay if decay > 0 else 1.0
    softening = TURN_SOFTENING * mean_square * (twist / v["lead"]) ** 2
    scale = lam / lam1 * (1.0 + softening) ** 2
    links = []
    for a, b, rel in base:
        k = rel * scale
        links.append(
            spring(
                _TURN_NAMES[a],
                _TURN_NAMES[b],
                k,
                beta * k,
                rest_length=float(np.linalg.norm(positions[b] - positions[a])),
            )
        )
    return {
        "model": model_table("turn", f"to turn (paper 4.4), {TURN_SIDES[heavy]}"),
        "mass": [mass(n, masses[n], start[n]) for n in _TURN_NAMES],
        "link": links,
        "landmarks": {n: n for n in _TURN_NAMES},
    }


TURN = Verb(
    name="turn",
    summary="2 hips + 2 feet, 6 links: a small hip rotation gives a torsion (helix)",
    section="4.4",
    beats=2.0,
    cycle="one back-and-forth of the hip line's yaw",
    view="floor",
    params=(
        Param("heavy_side", "code", "which side is heavier", 0, TURN_SIDES),
        Param("heavy_ratio", "1", "mass factor of the heavier side's hip and foot", 3.0, above=0.0),
        Param("hip_mass", "kg", "mass of each hip", 5.0, above=0.0),
        Param("foot_mass", "kg", "mass of each foot", 5.0, above=0.0),
        Param(
            "twist",
            "rad",
            "initial rotation of the hips relative to the feet",
            0.1,
            at_least=-0.5,
            at_most=0.5,
        ),
        Param("hip_width", "m", "distance between the hips", 0.24, above=0.0),
        Param("stance", "m", "lateral distance between the feet", 0.3, above=0.0),
        Param("lead", "m", "how far the left foot is ahead of the right", 0.4, above=0.0),
        Param(
            "damping_ratio",
            "1",
            "damping of the torsion (fraction of critical)",
            0.0,
            at_least=0.0,
            at_most=0.95,
        ),
    ),
    builder=build_turn,
)
