"""Take files: round trip, readable by NumPy and csv, never overwritten, robust to SIGKILL."""

from __future__ import annotations

import csv
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from puppet.errors import PuppetError
from puppet.runtime.take import TakeWriter, header_columns, read_take

JOINTS = ["hip_l", "knee_l", "elbow_r"]
META = {"puppet": "dancer", "calibration_checksum": "abc123", "rate_hz": 100.0, "source": {}}


def _write(path: Path, frames: int = 20, **kw) -> np.ndarray:
    rng = np.random.default_rng(1)
    goals = rng.uniform(-1, 1, size=(frames, len(JOINTS)))
    with TakeWriter(path, JOINTS, META, **kw) as w:
        for i, g in enumerate(goals):
            w.write(i / 100.0, g, g * 0.9)
    return goals


def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "t.csv"
    goals = _write(path)
    take = read_take(path)
    assert take.joints == JOINTS and take.frames == 20 and take.complete
    assert take.meta["puppet"] == "dancer" and take.meta["format"] == "puppet-take"
    assert take.meta["units"]["goal"] == "rad"
    assert np.allclose(take.goal, goals, atol=1e-8)
    assert np.allclose(take.present, goals * 0.9, atol=1e-8)
    assert np.allclose(take.t, np.arange(20) / 100.0)


def test_readable_by_numpy_and_csv(tmp_path: Path) -> None:
    path = tmp_path / "t.csv"
    goals = _write(path)
    arr = np.genfromtxt(path, delimiter=",", names=True, skip_header=2)
    assert arr.shape == (20,)
    assert np.allclose(arr["goalknee_l"], goals[:, 1], atol=1e-8)
    with open(path) as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    assert list(rows[0]) == header_columns(JOINTS)
    assert len(rows) == 20


def test_never_overwritten_without_force(tmp_path: Path) -> None:
    path = tmp_path / "t.csv"
    _write(path)
    before = path.read_bytes()
    with pytest.raises(PuppetError, match="already exists"):
        _write(path)
    assert path.read_bytes() == before
    _write(path, frames=5, force=True)
    assert read_take(path).frames == 5


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda s: s.replace("# puppet-take 1", "# something else"), r":1: not a take"),
        (lambda s: s.replace("# puppet-take 1", "# puppet-take 9"), r"version '9'"),
        (lambda s: s.replace('"puppet": "dancer"', '"puppet": dancer'), r":2: metadata"),
        (lambda s: s.replace("goal.knee_l", "goal.knee_x"), r":3: CSV header"),
        (lambda s: s.replace("\n0.050000,", "\n0.050000,1,"), r":9: expected 7 values"),
        (lambda s: s.replace("\n0.050000,", "\n0.050000,abc"), r":9: a value is not a number"),
        (lambda s: s.replace("\n0.050000,", "\n0.001000,"), r":9: time does not increase"),
    ],
)
def test_malformed_takes_name_file_and_line(tmp_path: Path, mutate, message) -> None:
    path = tmp_path / "t.csv"
    _write(path)
    path.write_text(mutate(path.read_text()))
    with pytest.raises(PuppetError, match=message) as err:
        read_take(path)
    assert str(path) in str(err.value)
    assert "\n" not in str(err.value)


def test_partial_last_line_is_dropped(tmp_path: Path) -> None:
    path = tmp_path / "t.csv"
    _write(path)
    text = path.read_text()
    body = text[: text.index("# end")]
    path.write_text(body + "0.200000,0.1,0.2")  # a row cut mid-write, no end line
    take = read_take(path)
    assert take.frames == 20 and not take.complete and take.dropped_partial_line


WRITER = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from puppet.runtime.take import TakeWriter
    joints = ["a", "b"]
    w = TakeWriter(sys.argv[1], joints, {"rate_hz": 1000.0}).open()
    i = 0
    while True:
        w.write(i / 1000.0, np.array([i, -i], float), np.array([0.5 * i, 0.0]))
        print(i, flush=True)
        i += 1
        time.sleep(0.0005)
    """
)


def test_sigkill_loses_at_most_the_last_frame(tmp_path: Path, cli_env) -> None:
    path = tmp_path / "killed.csv"
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE, text=True, env=cli_env
    )
    assert proc.stdout is not None
    reported = -1
    for line in proc.stdout:
        reported = int(line)
        if reported >= 200:
            break
    proc.kill()
    proc.wait(timeout=10)
    take = read_take(path)
    assert not take.complete
    # Every frame the writer reported as written is in the file, in order, intact.
    assert take.frames >= reported + 1
    assert np.array_equal(take.goal[:, 0], np.arange(take.frames, dtype=float))
    assert np.array_equal(take.goal[:, 1], -np.arange(take.frames, dtype=float))
