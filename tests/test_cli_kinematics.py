"""``hexapod ik`` / ``hexapod fk``: CSV in, CSV out, exact values, and bad input located."""

import io
import subprocess
import sys

import numpy as np
import pytest

from postproc.cli.main import main
from postproc.machine import kinematics as kin


def run(argv, stdin="", monkeypatch=None, capsys=None):
    monkeypatch.setattr(sys, "stdin", io.StringIO(stdin))
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def _table(text):
    lines = text.strip().splitlines()
    return lines[0].split(","), np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])


def test_ik_csv_round_trip_through_fk(paper, monkeypatch, capsys, tmp_path):
    rng = np.random.default_rng(3)
    poses = np.column_stack(
        [rng.uniform(-20, 20, (40, 2)), rng.uniform(410, 460, 40), rng.uniform(-5, 5, (40, 3))]
    )
    src = tmp_path / "poses.csv"
    src.write_text(
        "t,x,y,z,roll,pitch,yaw\n"
        + "".join(f"{i}," + ",".join(map(repr, p)) + "\n" for i, p in enumerate(poses.tolist()))
    )
    code, out, _ = run(
        ["ik", "--machine", "paper", str(src)], monkeypatch=monkeypatch, capsys=capsys
    )
    assert code == 0
    header, lengths = _table(out)
    assert header == [f"l{i}" for i in range(1, 7)]
    np.testing.assert_array_equal(lengths, kin.inverse(paper, poses))  # full precision text
    code, out, _ = run(
        ["fk", "--machine", "paper"], stdin=out, monkeypatch=monkeypatch, capsys=capsys
    )
    assert code == 0
    header, back = _table(out)
    assert header == ["x", "y", "z", "roll", "pitch", "yaw", "converged"]
    np.testing.assert_allclose(back[:, :6], poses, atol=1e-9)
    assert (back[:, 6] == 1).all()


def test_extension_columns(paper, monkeypatch, capsys):
    code, out, _ = run(
        ["ik", "--pose", "0", "0", "430", "0", "0", "0", "--extension"],
        monkeypatch=monkeypatch,
        capsys=capsys,
    )
    header, ext = _table(out)
    assert header == [f"e{i}" for i in range(1, 7)]
    np.testing.assert_allclose(ext, kin.inverse(paper, paper.home) - 380.0, atol=1e-12)
    code, out, _ = run(["fk"], stdin=out, monkeypatch=monkeypatch, capsys=capsys)
    assert code == 0
    np.testing.assert_allclose(_table(out)[1][0, :6], paper.home, atol=1e-9)
    code, out, _ = run(
        ["fk", "--extension", "--legs", *map(str, ext[0])], monkeypatch=monkeypatch, capsys=capsys
    )
    assert code == 0
    np.testing.assert_allclose(_table(out)[1][0, :6], paper.home, atol=1e-9)


def test_fk_unreachable_exits_1_with_nan(monkeypatch, capsys):
    code, out, err = run(
        ["fk", "--legs", "10", "10", "10", "10", "10", "10"], monkeypatch=monkeypatch, capsys=capsys
    )
    assert code == 1
    assert out.splitlines()[1] == "nan,nan,nan,nan,nan,nan,0"
    assert "1 of 1 samples did not converge" in err


@pytest.mark.parametrize(
    ("argv", "stdin", "expected"),
    [
        (
            ["ik"],
            "x,y,z,roll,pitch,yaw\n0,0,430,0,0,0\n1,2,abc,0,0,0\n",
            "<stdin>:3:3: error: column 'z': 'abc' is not a number",
        ),
        (
            ["ik"],
            "x,y,z,roll,pitch,yaw\n0,0,430,0,0\n",
            "<stdin>:2: error: expected 6 values, found 5",
        ),
        (
            ["ik"],
            "x,y,z,roll,pitch\n",
            "<stdin>:1: error: header must contain the columns x,y,z,roll,pitch,yaw",
        ),
        (["ik"], "", "<stdin>:1: error: empty input"),
        (
            ["ik"],
            "x,y,z,roll,pitch,yaw\n0,0,inf,0,0,0\n",
            "<stdin>:2:3: error: column 'z': 'inf' is not a finite number",
        ),
        (["ik"], "x,x,y,z,roll,pitch,yaw\n", "<stdin>:1:2: error: duplicate column 'x'"),
        (
            ["fk"],
            "a,b\n1,2\n",
            "<stdin>:1: error: header must contain the columns "
            "l1,l2,l3,l4,l5,l6 or e1,e2,e3,e4,e5,e6",
        ),
        (["ik", "no/such.csv"], "", "no/such.csv: error: cannot open"),
        (["ik", "--machine", "nope"], "", "nope: error: no such machine file or preset"),
    ],
)
def test_bad_input_exit_2_names_place(argv, stdin, expected, monkeypatch, capsys):
    code, _, err = run(argv, stdin=stdin, monkeypatch=monkeypatch, capsys=capsys)
    assert code == 2
    assert err.startswith(expected)
    assert "Traceback" not in err


def test_bad_row_deep_in_a_large_file_is_located(monkeypatch, capsys):
    rows = ["0,0,430,0,0,0\n"] * 100_000
    rows[77_776] = "0,0,430,0,0,x\n"
    code, _, err = run(
        ["ik"],
        stdin="x,y,z,roll,pitch,yaw\n" + "".join(rows),
        monkeypatch=monkeypatch,
        capsys=capsys,
    )
    assert code == 2
    assert err.startswith("<stdin>:77778:6: error: column 'yaw'")


def test_installed_console_command(paper):
    out = subprocess.run(
        ["hexapod", "ik", "--pose", "0", "0", "430", "0", "0", "0"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert out.splitlines()[1].split(",")[0] == repr(
        float(
            kin.inverse(__import__("postproc.machine").machine.load("paper"), [0, 0, 430, 0, 0, 0])[
                0, 0
            ]
        )
    )
