"""Complex figures (paper section 6) composed from the verbs with `[[part]]`.

Two ways of combining, as in the paper: an *interacting connection* (links between the
particles of two parts: one motor drives the other, same rhythm) and *superposition*
(parts side by side without links: each keeps its own motor and rhythm).
"""

from __future__ import annotations

from typing import Any

from sim.verbs.base import Param, Verb, model_table, spring
from sim.verbs.basin import PELVIS_Z, G

EFFORTS = ("weight", "time", "flow")


def _efforts(v: dict[str, float]) -> dict[str, float]:
    return {e: v[e] for e in EFFORTS if v[e] != 0.0}


def build_salsa(v: dict[str, float]) -> dict[str, Any]:
    """Sway drives two squat-down legs through springs; two develop arms are superposed.

    The heavy basin of `sway` is joined to each leg's hip by a forward-back spring (X, rest
    0) and a lateral one (Y, rest = half the hip width): the basin is the legs' motor, so
    hips and knees move at the sway's rhythm. The arms are `develop` parts with no link to
    the rest: their own motor, their own tempo `arm_bpm`.
    """
    efforts = _efforts(v)
    half = v["hip_width"] / 2.0
    legs = []
    for prefix, side in (("leg_l", 1), ("leg_r", -1)):
        legs.append(
            {
                "verb": "squat-down",
                "prefix": prefix,
                "set": {
                    "side": side,
                    "bpm": v["bpm"],
                    "hip_mass": v["hip_mass"],
                    "knee_mass": v["knee_mass"],
                    "depth": v["depth"],
                    "hip_width": v["hip_width"],
                    "guide_stiffness": 0.0,
                    # a well-damped fold keeps the legs following the basin instead of
                    # ringing on their own (which drains the sway)
                    "damping_ratio": 0.6,
                    **efforts,
                },
            }
        )
    arms = [
        {
            "verb": "develop",
            "prefix": prefix,
            # a lightly damped chain: the arms keep developing through a long dance
            "set": {
                "side": side,
                "bpm": v["arm_bpm"],
                "style": 0,
                "chain_damping": 0.3,
                **efforts,
            },
        }
        for prefix, side in (("arm_l", 1), ("arm_r", -1))
    ]
    sway = {
        "verb": "sway",
        "prefix": "sway",
        "set": {
            "shape": v["shape"],
            "bpm": v["bpm"],
            "basin_mass": v["basin_mass"],
            "load_mass": 2.0 * (v["hip_mass"] + v["knee_mass"]),
            # each leg is an inverted pendulum under the hip: negative lateral stiffness
            "load_stiffness": -2.0
            * (v["hip_mass"] + v["knee_mass"] / 2.0)
            * G
            / (PELVIS_Z - v["depth"]),
            "amplitude": v["amplitude"],
            **efforts,
        },
    }
    links = []
    for prefix in ("leg_l", "leg_r"):
        hip = f"{prefix}.hip"
        links.append(
            spring(
                "sway.basin",
                hip,
                v["coupling"],
                v["coupling_damping"],
                0.0,
                "x",
                name=f"basin-{prefix} forward",
            )
        )
        links.append(
            spring(
                "sway.basin",
                hip,
                v["coupling"],
                v["coupling_damping"],
                half,
                "y",
                name=f"basin-{prefix} lateral",
            )
        )
    return {
        "model": model_table("salsa", "salsa (paper 6.1): sway drives the legs, arms develop"),
        "part": [sway, *legs, *arms],
        "link": links,
    }


SALSA = Verb(
    name="salsa",
    summary="sway drives squat-down legs (same rhythm); develop arms superposed (own rhythm)",
    section="6.1",
    beats=2.0,
    cycle="one side-to-side basin cycle, as sway",
    view="front",
    params=(
        Param("shape", "code", "the basin's path (as sway)", 0, {0: "circle", 1: "eight", 2: "U"}),
        Param(
            "arm_bpm",
            "beats/min",
            "tempo of the arms' development (4 beats a cycle)",
            90.0,
            above=0.0,
            at_most=600.0,
        ),
        Param("basin_mass", "kg", "mass of the basin (heavy: it drives the legs)", 30.0, above=0.0),
        Param("hip_mass", "kg", "mass of each hip", 3.0, above=0.0),
        Param("knee_mass", "kg", "mass of each knee (light)", 0.4, above=0.0),
        Param("amplitude", "m", "lateral reach of the basin", 0.05, above=0.0),
        Param(
            "depth", "m", "how far the hips rest below their start", 0.08, above=0.0, at_most=0.4
        ),
        Param("hip_width", "m", "distance between the hips", 0.2, above=0.0),
        Param("coupling", "N/m", "stiffness of each basin-hip spring", 3000.0, above=0.0),
        Param("coupling_damping", "N s/m", "damper of each basin-hip spring", 10.0, at_least=0.0),
    ),
    builder=build_salsa,
)


def build_waltz(v: dict[str, float]) -> dict[str, Any]:
    """Swinging steps developed on the floor plane: one part, X and Y both swinging.

    The X swing hands the step from foot to foot every beat (a cycle of two beats); the Y
    swing, a half swing per 1.5 beats, every bar and a half (a cycle of three beats). The
    two rhythms meet again after six beats: the basic step of the waltz, six distinct
    placements of the feet, alternating, closing on itself.
    """
    return {
        "model": model_table("waltz", "waltz (paper 6.2): swinging steps on the floor plane"),
        "part": [
            {
                "verb": "swinging-steps",
                "prefix": "steps",
                "set": {
                    "bpm": v["bpm"],
                    "mass": v["mass"],
                    "amplitude": v["step"],
                    "attractive": v["attractive"],
                    "stance": v["stance"],
                    "y_half_beats": 1.5,
                    "y_amplitude": v["side_step"],
                    **_efforts(v),
                },
            }
        ],
    }


WALTZ = Verb(
    name="waltz",
    summary="swinging steps on the floor plane: six beats, six placements, closing on itself",
    section="6.2",
    beats=6.0,
    cycle="one basic step: X swings of 2 beats and Y swings of 3 beats meet again",
    view="floor",
    params=(
        Param("mass", "kg", "mass of each foot", 2.0, above=0.0),
        Param("step", "m", "forward-back swing of a foot", 0.2, above=0.0),
        Param("side_step", "m", "sideways swing of a foot", 0.12, above=0.0),
        Param("attractive", "m", "Da on X: distance between the feet's anchors", 0.3, above=0.0),
        Param("stance", "m", "lateral distance between the feet (Da on Y)", 0.3, above=0.0),
    ),
    builder=build_waltz,
)
