"""Trajectory files: CSV and NPZ round trips, other readers, malformed files refused."""

from __future__ import annotations

import csv
import json
import re

import numpy as np
import pytest

from sim.engine import Simulation
from sim.errors import ModelError
from sim.model import model_from_document
from sim.trajectory import Trajectory

DOC = {
    "model": {"name": "pair", "dt": 0.001, "gravity": [0.0, 0.0, -9.81]},
    "params": {"k": 300.0},
    "mass": [
        {"name": "top", "fixed": True, "position": [0.0, 0.0, 1.0]},
        {"name": "bob", "mass": 0.7, "position": [0.1, 0.0, 0.6], "velocity": [0, 0.2, 0]},
    ],
    "link": [{"kind": "spring", "between": ["top", "bob"], "stiffness": "k", "damping": 0.1}],
    "landmarks": {"hand_r": "bob"},
}


@pytest.fixture(scope="module")
def trajectory() -> Trajectory:
    return Simulation(model_from_document(DOC, "verb:pair")).run(1.0, 100.0)


def same(a: Trajectory, b: Trajectory) -> None:
    assert a.names == b.names and a.landmarks == b.landmarks
    for key in ("t", "positions", "kinetic", "potential", "total"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key
    assert a.meta["params"] == b.meta["params"] and a.meta["dt"] == b.meta["dt"]


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_round_trip_is_exact(trajectory, tmp_path, suffix):
    path = trajectory.save(tmp_path / f"run{suffix}")
    back = Trajectory.load(path)
    same(trajectory, back)
    assert back.meta["model"] == "pair" and back.meta["origin"] == "verb:pair"
    assert np.array_equal(back.landmark_positions()["hand_r"], trajectory.position("bob"))


def test_csv_reads_with_plain_tools(trajectory, tmp_path):
    path = trajectory.save(tmp_path / "run.csv")
    lines = path.read_text().splitlines()
    meta = json.loads(lines[0][2:])
    assert meta["format"] == "puppet-trajectory" and meta["version"] == 1
    assert meta["landmarks"] == {"hand_r": "bob"} and meta["units"]["position"] == "m"
    assert lines[1] == (
        "t,top.x,top.y,top.z,bob.x,bob.y,bob.z,energy.kinetic,energy.potential,energy.total"
    )
    table = np.loadtxt(path, delimiter=",", comments="#", skiprows=2)
    assert table.shape == (101, 10)
    rows = list(csv.DictReader(line for line in path.open() if not line.startswith("#")))
    assert float(rows[-1]["bob.y"]) == trajectory.position("bob")[-1, 1]


def test_malformed_files_are_refused_naming_the_file(trajectory, tmp_path):
    good = trajectory.save(tmp_path / "good.csv").read_text().splitlines()
    cases = {
        "nometa.csv": good[1:],
        "badjson.csv": ["# {not json", *good[1:]],
        "badheader.csv": [good[0], "t,bob.x,bob.y", *good[2:]],
        "shortrow.csv": [*good[:3], "0.5,1,2"],
        "text.csv": [*good[:3], "a,b,c,d,e,f,g,h,i,j"],
    }
    for name, lines in cases.items():
        path = tmp_path / name
        path.write_text("\n".join(lines) + "\n")
        with pytest.raises(ModelError, match=re.escape(name)):
            Trajectory.load(path)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ModelError, match=r"bad\.npz"):
        Trajectory.load(tmp_path / "bad.npz")
    with pytest.raises(ModelError, match="suffix"):
        Trajectory.load(tmp_path / "x.json")
    arrays = dict(np.load(trajectory.save(tmp_path / "good.npz"), allow_pickle=False))
    np.savez(tmp_path / "words.npz", **{**arrays, "t": np.array(["a"] * len(arrays["t"]))})
    with pytest.raises(ModelError, match=r"words\.npz: array 't' holds no numbers"):
        Trajectory.load(tmp_path / "words.npz")


def test_saving_never_damages_an_existing_file(trajectory, tmp_path, monkeypatch):
    path = trajectory.save(tmp_path / "keep.csv")
    before = path.read_bytes()
    broken = Trajectory(
        trajectory.t,
        trajectory.names,
        trajectory.positions[:, :1],
        trajectory.kinetic,
        trajectory.potential,
        trajectory.total,
    )
    with pytest.raises(ModelError, match="shape"):
        broken.save(path)

    def disk_full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("sim.trajectory.np.savetxt", disk_full)
    with pytest.raises(OSError):
        trajectory.save(path)  # fails half way through writing
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.csv"]  # no temp left


def test_frames_stream_and_run_agree(tmp_path):
    model = model_from_document(DOC, "verb:pair")
    stream = Simulation(model).frames(50.0)
    frames = [next(stream) for _ in range(11)]
    traj = Simulation(model).run(0.2, 50.0)
    assert [f.t for f in frames] == pytest.approx(traj.t.tolist())
    assert np.array_equal(np.stack([f.positions for f in frames]), traj.positions)
    assert np.array_equal(frames[-1].landmarks()["hand_r"], frames[-1].position("bob"))
    assert frames[3].total == pytest.approx(frames[3].kinetic + frames[3].potential)
