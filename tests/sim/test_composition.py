"""[[part]] composition: prefixes, parameter overrides, cross-part links, superposition."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import numpy as np
import pytest

from sim.engine import Simulation
from sim.errors import ModelError
from sim.model import load_model

SWING = """
[model]
name = "swing"
dt = 0.001
[params]
k = 200.0
push = 0.3
[[mass]]
name = "bob"
mass = 1.0
position = [0.0, 0.0, 1.0]
velocity = ["push", 0.0, 0.0]
[[mass]]
name = "pin"
fixed = true
position = [0.0, 0.0, 1.0]
[[link]]
kind = "spring"
between = ["bob", "pin"]
stiffness = "k"
rest_length = 0.0
[landmarks]
pelvis = "bob"
"""


def parts_file(write_model, link: str = "", landmarks: str = "") -> Path:
    write_model(SWING, "parts/swing.toml")
    return write_model(
        f"""
        [model]
        name = "pair"
        dt = 0.001
        [params]
        stiff = 300.0
        [[part]]
        model = "parts/swing.toml"
        prefix = "a"
        set = {{ k = "stiff" }}
        [[part]]
        model = "parts/swing.toml"
        prefix = "b"
        set = {{ push = 0.0 }}
        {link}
        {landmarks}
        """,
        "pair.toml",
    )


def test_particles_params_and_landmarks_are_prefixed(write_model):
    model = load_model(parts_file(write_model, landmarks='[landmarks]\npelvis = "a.bob"'))
    assert model.names == ("a.bob", "a.pin", "b.bob", "b.pin")
    assert model.params == {
        "stiff": 300.0,
        "a.k": 300.0,
        "a.push": 0.3,
        "b.k": 200.0,
        "b.push": 0.0,
    }
    assert model.springs.stiffness.tolist() == [300.0, 200.0]
    assert model.landmarks == {"pelvis": "a.bob"}  # ours wins over the parts'


def test_two_parts_offering_one_landmark_must_be_settled(write_model):
    with pytest.raises(ModelError, match="'pelvis' comes from more than one part"):
        load_model(parts_file(write_model))


def test_dotted_set_reaches_a_part_and_beats_the_including_files_set(write_model):
    path = parts_file(write_model, landmarks='[landmarks]\npelvis = "a.bob"')
    model = load_model(path, {"a.k": 50.0, "b.push": 0.2, "stiff": 10.0})
    assert model.params["a.k"] == 50.0 and model.params["stiff"] == 10.0
    assert model.v0[model.index["b.bob"], 0] == 0.2
    with pytest.raises(ModelError, match=r"unknown parameter 'kk'.*a\.\*"):
        load_model(path, {"kk": 1.0})
    with pytest.raises(ModelError, match="unknown parameter 'kk'"):
        load_model(path, {"a.kk": 1.0})


def test_parts_without_a_joining_link_are_superposed(write_model):
    pair = load_model(parts_file(write_model, landmarks='[landmarks]\npelvis = "a.bob"'))
    together = Simulation(pair).run(3.0, 100.0)
    alone = Simulation(load_model(write_model(SWING, "parts/swing.toml"), {"k": 300.0})).run(
        3.0, 100.0
    )
    assert np.allclose(together.position("a.bob"), alone.position("bob"), atol=1e-12)
    # part b was not pushed and nothing joins it to a: it stays exactly where it is
    assert np.array_equal(together.position("b.bob"), np.tile([0.0, 0.0, 1.0], (301, 1)))


def test_a_link_between_parts_makes_them_interact(write_model):
    link = """
    [[link]]
    kind = "spring"
    between = ["a.bob", "b.bob"]
    stiffness = 40.0
    rest_length = 0.0
    """
    path = parts_file(write_model, link=link, landmarks='[landmarks]\npelvis = "a.bob"')
    model = load_model(path)
    assert model.springs.labels == (
        "spring a.bob-b.bob",
        "spring a.bob-a.pin",
        "spring b.bob-b.pin",
    )
    traj = Simulation(model).run(3.0, 100.0)
    b = traj.position("b.bob")
    assert np.abs(b[:, 0]).max() > 0.005  # driven through the cross-part link
    assert np.abs(b[:, 1:] - b[0, 1:]).max() < 1e-12  # along the push only


def test_a_link_to_a_missing_part_particle_names_it(write_model):
    link = '[[link]]\nkind = "spring"\nbetween = ["a.bob", "c.bob"]\nstiffness = 1.0'
    with pytest.raises(ModelError, match=r"pair\.toml: \[\[link\]\] #1.*'c\.bob'"):
        load_model(parts_file(write_model, link=link, landmarks='[landmarks]\npelvis="a.bob"'))


def test_built_in_verbs_are_looked_up_in_the_registry(write_model, monkeypatch):
    """The verb plumbing: load_model("name") and [[part]] verb = "name" call verb.build."""
    calls = []

    class Verb:
        def build(self, overrides, tempo, quality):
            calls.append((dict(overrides), tempo, tuple(quality)))
            doc = {k: v for k, v in __import__("tomllib").loads(SWING).items()}
            doc["params"] = dict(doc["params"], **overrides)
            if tempo is not None:
                doc["params"]["k"] = (2 * np.pi * tempo / 60) ** 2
            return doc

    fake = types.ModuleType("sim.verbs")
    fake.REGISTRY = {"swing": Verb()}
    monkeypatch.setitem(sys.modules, "sim.verbs", fake)
    model = load_model("swing", {"push": 0.5}, tempo=60.0, quality=("soft",))
    assert model.origin == "verb:swing" and model.tempo == 60.0 and model.quality == ("soft",)
    assert model.v0[0, 0] == 0.5
    assert model.springs.stiffness[0] == pytest.approx((2 * np.pi) ** 2)
    assert calls[-1] == ({"push": 0.5}, 60.0, ("soft",))
    path = write_model('[[part]]\nverb = "swing"\nprefix = "s"\nset = {push = 0.1}\n')
    composite = load_model(path)
    assert composite.names == ("s.bob", "s.pin") and composite.dt == 0.001
    assert composite.landmarks == {"pelvis": "s.bob"}
    with pytest.raises(ModelError, match="no such model file or built-in verb"):
        load_model("nothing_like_this")
