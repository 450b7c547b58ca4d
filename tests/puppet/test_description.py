"""The default puppet loads; bad descriptions are refused with one line (and exit 2)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from puppet.cli import main
from puppet.description import builtin_names, load_description
from puppet.errors import PuppetError

DANCER = Path(load_description("dancer").source)


def test_dancer_has_16_xl330_with_unique_ids(dancer):
    assert len(dancer.joints) == 16
    assert len({j.servo_id for j in dancer.joints}) == 16
    assert {j.model for j in dancer.joints} == {"XL330-M288"}
    assert [lb.kind for lb in dancer.limbs] == ["leg", "leg", "arm", "arm"]
    assert "dancer" in builtin_names()
    for j in dancer.joints:
        assert j.min_rad <= j.rest <= j.max_rad
        assert j.max_rad - j.min_rad < 6.28


def _dancer_text() -> str:
    from importlib import resources

    return (resources.files("puppet") / "puppets" / "dancer.toml").read_text()


BAD = {
    "unknown joint": (
        lambda t: t.replace('"hip_yaw_l", "hip_roll_l"', '"hip_twist_l", "hip_roll_l"', 1),
        r"unknown joint 'hip_twist_l'",
    ),
    "duplicate servo id": (
        lambda t: t.replace("servo_id = 7\n", "servo_id = 3\n", 1),
        r"servo_id 3 is already used by joint 'hip_pitch_l'",
    ),
    "limits outside the servo's range": (
        lambda t: t.replace("limits = [0.3, 2.2]", "limits = [-3.5, 3.5]", 1),
        r"'knee_l'.*limits span 7\.000 rad, more than",
    ),
    "missing segment": (
        lambda t: t.replace("shin = 0.125", "calf = 0.125", 1),
        r"missing segment 'shin'",
    ),
    "bad placement rule": (
        lambda t: t.replace("reference_leg_length = 0.9", 'missing_feet = "floating"', 1),
        r"\[placement\] missing_feet 'floating' must be one of rest, planted",
    ),
    "unknown key": (
        lambda t: t.replace("rest = 0.4\n", "rest = 0.4\nspeed = 3\n", 1),
        r"unknown key 'speed'",
    ),
    "a limb kind that is not a word": (
        lambda t: t.replace('kind = "leg"', 'kind = ["leg"]', 1),
        r"kind \['leg'\] must be one of",
    ),
    "a limb joint that is not a name": (
        lambda t: t.replace('joints = ["hip_yaw_l"', 'joints = [["hip_yaw_l"]', 1),
        r"unknown joint \['hip_yaw_l'\]",
    ),
    "joints that are not tables": (
        lambda t: "joint = [1, 2]\n" + t[: t.index("[[joint]]")],
        r"\[\[joint\]\] #1 must be a table",
    ),
    "limbs that are not tables": (
        lambda t: 'limb = ["leg"]\n' + t[: t.index("[[limb]]")] + t[t.index("[[joint]]") :],
        r"\[\[limb\]\] #1 must be a table",
    ),
    "placement that is not a table": (
        lambda t: "placement = 0.9\n" + t[: t.index("[placement]")] + t[t.index("[segments]") :],
        r"\[placement\] must be a table",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_description_one_line_exit_2(case, tmp_path, capsys):
    edit, message = BAD[case]
    bad = tmp_path / "bad.toml"
    text = edit(_dancer_text())
    assert text != _dancer_text()
    bad.write_text(text)
    with pytest.raises(PuppetError, match=message):
        load_description(bad)
    status = main(["calibrate", "--puppet", str(bad), "--check"])
    err = capsys.readouterr().err
    assert status == 2
    assert len(err.strip().splitlines()) == 1, err
    assert str(bad) in err and re.search(message, err)
    assert "Traceback" not in err


def test_unknown_builtin_puppet_names_choices():
    with pytest.raises(PuppetError, match=r"unknown puppet 'robot'.*dancer"):
        load_description("robot")
