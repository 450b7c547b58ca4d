"""Bad model files and bad parameters: one line on stderr naming file and key, exit 2."""

from __future__ import annotations

import pytest

GOOD = """
[model]
name = "sway"
dt = 0.001

[params]
k = 400.0

[[mass]]
name = "basin"
mass = 4.0
position = [0.0, 0.0, 0.9]
velocity = [0.3, 0.0, 0.0]

[[mass]]
name = "anchor"
fixed = true
position = [0.0, 0.0, 0.9]

[[link]]
kind = "spring"
between = ["basin", "anchor"]
stiffness = "k"
damping = 0.2
rest_length = 0.0

[landmarks]
pelvis = "basin"
"""

# (what is wrong, edit of GOOD, words the message must contain)
CASES = [
    ("unknown key", ("mass = 4.0", "mas = 4.0"), ["[[mass]] #1 'basin'", "'mas'", "unknown"]),
    ("missing mass", ("mass = 4.0\n", ""), ["[[mass]] #1 'basin'", "'mass' is missing"]),
    ("negative mass", ("mass = 4.0", "mass = -4.0"), ["'basin'", "'mass' must be > 0"]),
    (
        "link to a missing particle",
        ('["basin", "anchor"]', '["basin", "ankor"]'),
        ["[[link]] #1", "'ankor'", "not a particle"],
    ),
    ("unknown link kind", ('kind = "spring"', 'kind = "sprung"'), ["[[link]] #1", "'kind'"]),
    ("link kind a list", ('kind = "spring"', 'kind = ["spring"]'), ["[[link]] #1", "'kind'"]),
    ("tempo a list", ('name = "sway"', 'name = "sway"\ntempo = ["k"]'), ["[model]", "'tempo'"]),
    ("unknown table", ("[landmarks]", "[landmark]"), ["'landmark'", "unknown"]),
    ("missing dt", ("dt = 0.001", ""), ["[model]", "'dt' is missing"]),
    ("negative stiffness", ('stiffness = "k"', "stiffness = -1.0"), ["'stiffness'", ">= 0"]),
    ("bad expression", ('stiffness = "k"', 'stiffness = "k * kk"'), ["'stiffness'", "'kk'"]),
    (
        "unsafe expression",
        ('stiffness = "k"', "stiffness = \"__import__('os')\""),
        ["'stiffness'", "unsupported"],
    ),
    (
        "landmark to a missing particle",
        ('pelvis = "basin"', 'pelvis = "bassin"'),
        ["[landmarks]", "'bassin'"],
    ),
    ("not TOML", ("[model]", "[model"), ["not valid TOML"]),
    (
        "unknown view",
        ('name = "sway"', 'name = "sway"\nview = "top"'),
        ["[model]", "'view'", "floor"],
    ),
    ("duplicate mass", ('name = "anchor"', 'name = "basin"'), ["'basin' already exists"]),
    ("bad axes", ("rest_length = 0.0", 'rest_length = 0.0\naxes = "xw"'), ["'axes'"]),
    (
        "unstable",
        ("k = 400.0", "k = 1e9"),
        ["unstable at dt = 0.001 s", "mass 'basin'", "spring basin-anchor", "largest stable dt"],
    ),
]


@pytest.mark.parametrize(("what", "edit", "words"), CASES, ids=[c[0] for c in CASES])
def test_malformed_file_is_refused_with_one_line(write_model, cli, what, edit, words):
    old, new = edit
    assert old in GOOD
    path = write_model(GOOD.replace(old, new, 1))
    status, out, err = cli("simulate", path, "--duration", "0.01")
    assert status == 2, what
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert str(path) in lines[0]
    for word in words:
        assert word in lines[0], (word, lines[0])
    assert "Traceback" not in err


def test_the_good_file_runs(write_model, cli):
    status, out, err = cli("simulate", write_model(GOOD), "--duration", "0.5")
    assert (status, err) == (0, "")
    assert "pelvis" in out and "sway" in out


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--set", "kk=3"], ["unknown parameter 'kk'", "known: k"]),
        (["--set", "k"], ["--set", "NAME=VALUE"]),
        (["--set", "k=1e9"], ["unstable"]),
        (["--rate", "300"], ["--rate 300 Hz", "whole number"]),
        (["--rate", "5000"], ["faster than"]),
        (["--out", "x.txt"], ["suffix"]),
        (["--out", "no/such/folder/x.csv"], ["does not exist"]),
        (["--tempo", "120"], ["--tempo needs", "[model] tempo"]),
        (["--quality", "soft"], ["--quality needs a built-in verb"]),
        (["--duration", "-1"], ["--duration"]),
        (["--duration", "1e9"], ["--duration 1e+09 s", "GiB", "lower --duration or --rate"]),
    ],
)
def test_bad_arguments_are_refused_with_one_line(write_model, cli, args, words):
    status, _, err = cli("simulate", write_model(GOOD), "--duration", "0.1", *args)
    assert status == 2
    assert len(err.strip().splitlines()) == 1, err
    for word in words:
        assert word in err, (word, err)


def test_missing_file_and_unknown_verb(cli, tmp_path):
    status, _, err = cli("simulate", tmp_path / "nope.toml")
    assert status == 2 and "no such model file" in err
    status, _, err = cli("simulate", "no_such_verb_here")
    assert status == 2 and "`puppet verbs`" in err and len(err.strip().splitlines()) == 1


def test_a_part_that_includes_itself_is_refused(write_model, cli):
    path = write_model(GOOD + '\n[[part]]\nmodel = "model.toml"\nprefix = "again"\n')
    status, _, err = cli("simulate", path)
    assert status == 2 and "cycle" in err


def test_the_cli_process_prints_no_traceback(write_model, cli_env):
    """Through a real `python -m puppet` process, as a user runs it."""
    import subprocess
    import sys

    path = write_model(GOOD.replace("mass = 4.0", "mass = -4.0"))
    proc = subprocess.run(
        [sys.executable, "-m", "puppet", "simulate", str(path)],
        capture_output=True,
        text=True,
        env=cli_env,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
