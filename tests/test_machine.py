"""Machine files: presets, the paper's numbers, round trips and every kind of bad file."""

import math
import tomllib
from importlib import resources

import numpy as np
import pytest

from postproc import machine
from postproc.cli.main import main
from postproc.errors import InputError
from postproc.machine import kinematics as kin

PAPER_TOML = machine.load("paper").to_toml()


def test_presets_listed():
    assert {"paper", "paper-table2"} <= set(machine.presets())


def test_paper_home_legs_hand_derived(paper):
    # Leg 1 joins B1 = R(cos 12.5°, sin 12.5°, 0) to T + P1 = (r, 0, 430), r = 4 in, R = 5.5 in.
    r, R, z = 101.6, 139.7, 430.0
    a = math.radians(12.5)
    expected = math.sqrt((r - R * math.cos(a)) ** 2 + (R * math.sin(a)) ** 2 + z**2)
    assert expected == pytest.approx(432.46, abs=0.005)
    lengths = kin.inverse(paper, paper.home)[0]
    np.testing.assert_allclose(lengths, expected, atol=1e-9)
    np.testing.assert_allclose(kin.extension(paper, lengths), expected - 380.0, atol=1e-9)


# Table 2 of the paper: coordinates (mm), then L1..L6 (mm, extensions over 380 mm, rounded).
TABLE2 = [
    ((0, 0, 430), (53, 74, 74, 53, 60, 60)),
    ((0, 75, 430), (54, 77, 77, 54, 60, 60)),
    ((0, 75, 450), (74, 96, 96, 74, 79, 79)),
    ((0, 125, 450), (81, 105, 105, 81, 85, 85)),
]


@pytest.mark.parametrize(("xyz", "table"), TABLE2)
def test_table2_reproduced_within_rounding(table2, xyz, table):
    ext = kin.extension(table2, kin.inverse(table2, [*xyz, 0, 0, 0]))[0]
    assert np.max(np.abs(ext - np.array(table))) <= 1.5
    assert ext[1] == ext[2]  # the misprint makes legs 2 and 3 the same leg


def test_corrected_layout_differs_from_table2(paper):
    ext = kin.extension(paper, kin.inverse(paper, [0, 0, 430, 0, 0, 0]))[0]
    np.testing.assert_allclose(ext, 52.46, atol=0.005)


def test_show_round_trips(paper, tmp_path):
    again = machine.from_toml(paper.to_toml(), "again")
    assert again.spec == machine.from_toml(again.to_toml()).spec
    for attr in ("base_joints", "plate_joints", "base_axes", "plate_axes", "home", "tool_tip"):
        np.testing.assert_array_equal(getattr(again, attr), getattr(paper, attr))
    path = tmp_path / "m.toml"
    path.write_text(paper.to_toml())
    assert main(["machine", "check", str(path)]) == 0


def _preset_data() -> dict:
    text = (resources.files("postproc.machine") / "presets" / "paper.toml").read_text()
    return tomllib.loads(text)


def test_ring_and_points_give_same_machine(paper):
    data = _preset_data()
    R = 139.7
    angles = np.radians([12.5, 47.5, 132.5, 167.5, 252.5, 287.5])
    data["base"] = {
        "joints_mm": [[R * math.cos(a), R * math.sin(a), 0.0] for a in angles],
        "max_joint_angle_deg": 40.0,
    }
    m = machine.from_dict(data)
    np.testing.assert_allclose(m.base_joints, paper.base_joints, atol=1e-12)
    np.testing.assert_allclose(kin.inverse(m, m.home), kin.inverse(paper, paper.home), atol=1e-12)


def test_home_joint_axes_point_along_home_legs(paper):
    text = PAPER_TOML.replace('joint_axis = "normal"', 'joint_axis = "home"')
    m = machine.from_toml(text)
    base, plate = kin.joint_angles(m, m.home)
    np.testing.assert_allclose(base, 0.0, atol=1e-6)
    np.testing.assert_allclose(plate, 0.0, atol=1e-6)


def _broken(old: str, new: str) -> str:
    assert old in PAPER_TOML
    return PAPER_TOML.replace(old, new, 1)


@pytest.mark.parametrize(
    ("text", "field", "words"),
    [
        (_broken("stroke_mm = 150.0", "stroke_mm = -1.0"), "legs.stroke_mm", "greater than 0"),
        (
            _broken("stroke_mm = 150.0", "strok_mm = 150.0"),
            "legs.strok_mm",
            "unknown key (check its spelling and units suffix); "
            "also legs.stroke_mm: Field required",
        ),
        (_broken("stroke_mm = 150.0\n", ""), "legs.stroke_mm", "Field required"),
        (_broken("cycle_ms = 4.0", 'cycle_ms = "fast"'), "control.cycle_ms", "valid number"),
        (
            _broken("tip_mm = [0.0, 0.0, 480.0]", "tip_mm = [0.0, 480.0]"),
            "tool.tip_mm",
            "at least 3",
        ),
        (
            _broken("[0.0, 0.0, 430.0, 0.0, 0.0, 0.0]", "[0.0, 0.0, 430.0]"),
            "home.pose",
            "at least 6",
        ),
        (
            _broken("max_joint_angle_deg = 40.0", "max_joint_angle_deg = 120.0"),
            "base.max_joint_angle_deg",
            "less than or equal to 90",
        ),
        (_broken("    [101.6, 0.0, 0.0],\n", ""), "plate.joints_mm", "exactly 6 points"),
        (_broken("max_condition = 40.0", "max_condition = nan"), "control.max_condition", "finite"),
    ],
)
def test_bad_fields_are_named(text, field, words):
    with pytest.raises(InputError) as err:
        machine.from_toml(text, "bad.toml")
    assert err.value.field == field
    assert words in err.value.message
    assert str(err.value).startswith(f"bad.toml: error: {field}: ")


def test_ring_needs_both_radius_and_angles():
    data = _preset_data()
    del data["base"]["angles_deg"]
    with pytest.raises(InputError) as err:
        machine.from_dict(data, "ring.toml")
    assert err.value.field == "base"
    assert "angles_deg" in err.value.message


def test_ring_and_points_together_rejected():
    data = _preset_data()
    data["base"]["joints_mm"] = [[0.0, 0.0, 0.0]] * 6
    with pytest.raises(InputError, match="not both"):
        machine.from_dict(data, "both.toml")


def test_toml_syntax_error_has_line_and_column():
    with pytest.raises(InputError) as err:
        machine.from_toml('name = "x"\n[legs\n', "syn.toml")
    assert err.value.line == 2 and err.value.column is not None
    assert str(err.value).startswith("syn.toml:2:")


def test_unknown_machine_lists_presets():
    with pytest.raises(InputError, match=r"presets: .*paper"):
        machine.load("no-such-machine")


def test_check_rejects_singular_and_out_of_stroke(tmp_path, capsys):
    assert main(["machine", "check", "paper-table2"]) == 2
    assert "legs 2 and 3 join the same two points" in capsys.readouterr().err
    path = tmp_path / "low.toml"
    path.write_text(_broken("[0.0, 0.0, 430.0, 0.0, 0.0, 0.0]", "[0.0, 0.0, 300.0, 0.0, 0.0, 0.0]"))
    assert main(["machine", "check", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: error: home.pose: leg 1 is " in err and "outside the stroke 380..530" in err


def test_check_invalid_file_exit_2(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(_broken("retracted_mm = 380.0", "retracted_mm = 0"))
    assert main(["machine", "check", str(path)]) == 2
    assert f"{path}: error: legs.retracted_mm: " in capsys.readouterr().err


def test_show_prints_resolved_toml(paper, capsys):
    assert main(["machine", "show", "paper"]) == 0
    out = capsys.readouterr().out
    assert "joints_mm" in out and "radius_mm" not in out
    shown = machine.from_toml(out)
    assert shown.spec.legs == paper.spec.legs and shown.spec.control == paper.spec.control
    np.testing.assert_array_equal(shown.plate_joints, paper.plate_joints)
