"""The G-code front end against hand-derived expectations (no oracle needed)."""

import json
import math
import subprocess

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from postproc.canon import Dwell, Event
from postproc.gcode import GCodeError, Interpreter, parse_file, parse_text


def moves(text, **kw):
    return list(parse_text(text, **kw))


def motions(text, **kw):
    return [m for m in moves(text, **kw) if not isinstance(m, Event)]


def ends(text, **kw):
    return [m.end for m in motions(text, **kw)]


def error_of(text, **kw):
    with pytest.raises(GCodeError) as err:
        moves(text, **kw)
    return err.value


# -- reader --------------------------------------------------------------------


def test_reader_accepts_what_real_files_contain():
    text = (
        "%\r\n"
        "(header)\r\n"
        "N10 g21G90 ; comment\r\n"
        "n20 G0X1Y2Z3\r\n"
        "G1 X  16.339 Y+2.5 Z-.5 F 318\r\n"
        "g01x.5y-0.25(inline)z1.\r\n"
        "%\r\n"
        "G0 X99 (never read)\r\n"
    )
    assert ends(text) == [
        (1.0, 2.0, 3.0, 0.0, 0.0, 0.0),
        (16.339, 2.5, -0.5, 0.0, 0.0, 0.0),
        (0.5, -0.25, 1.0, 0.0, 0.0, 0.0),
    ]
    assert motions(text)[1].feed == 318.0


def test_nothing_after_m2_runs_or_fails_and_reading_ahead_is_bounded(tmp_path):
    """Lines after M2 are never run: not G-code, nor a binary tail with NUL bytes (which
    fails anywhere before M2); lines are read at most one chunk ahead of the one run."""
    from postproc.gcode.interpreter import LEX_CHUNK

    read = []

    def lines():
        for text in ["G0 X1\n", "M2\n", "this is not G-code at all\n", "G0 X5\n"] * LEX_CHUNK:
            read.append(text)
            yield text

    out = list(Interpreter().run(lines()))
    assert [m.kind for m in out] == ["rapid", "event"]
    assert out[1].name == "program_end"
    assert len(read) <= LEX_CHUNK
    prog = tmp_path / "tail.ngc"
    prog.write_bytes(b"G0 X1\nM2\n" + b"\x00\x01binary\n" * (3 * LEX_CHUNK))
    assert [m.kind for m in parse_file(prog)] == ["rapid", "event"]
    prog.write_bytes(b"G0 X1\n" * 5 + b"\x00\x01binary\nM2\n")
    seen = []
    with pytest.raises(GCodeError, match="NUL character") as err:
        seen.extend(parse_file(prog))
    assert len(seen) == 5 and err.value.line == 6  # the moves before it came first


def test_streaming_reads_lazily():
    """An endless program yields its moves as they are read, a bounded chunk ahead."""
    from postproc.gcode.interpreter import LEX_CHUNK

    read = 0

    def endless():
        nonlocal read
        while True:
            read += 1
            yield f"G1 X{read % 50} F100\n"

    it = Interpreter().run(endless())
    first = [next(it) for _ in range(3000)]
    assert len(first) == 3000 and read <= 3000 + LEX_CHUNK


def test_message_and_block_delete():
    text = "(MSG,Check the clamp)\n/G0 X5\nG0 Y1\n"
    out = moves(text)
    assert out[0].name == "message" and out[0].value == "Check the clamp"
    assert ends(text) == [(5.0, 0, 0, 0, 0, 0), (5.0, 1.0, 0, 0, 0, 0)]
    assert ends(text, block_delete=True) == [(0, 1.0, 0, 0, 0, 0)]


@pytest.mark.parametrize(
    ("text", "line", "col", "words"),
    [
        ("G0 X1\nG1 X1 X2 F1\n", 2, 7, "Multiple x words on one line"),
        ("G1 G0 X1\n", 1, 4, "Two g codes used from same modal group"),
        ("M3 M4\n", 1, 4, "Two m codes used from same modal group"),
        ("G0 X1 (open\n", 1, 7, "Unclosed comment found"),
        ("(a (b) c)\n", 1, 4, "Nested comment found"),
        ("G1 X1.2.3 F1\n", 1, 5, "bad number format (trailing characters) parsing '1.2.3'"),
        ("G1 X F1\n", 1, 6, "Unknown word starting with f"),
        ("G1 U1 F1\n", 1, 4, "axis U is not supported"),
        ("G1 E5\n", 1, 4, "E word with no G70, G76, M66, M67 or M68 to use it"),
        ("G0 X1 @\n", 1, 8, "No characters found in reading real value"),
        ("G0 X1 \u00b0\n", 1, 7, "Bad character"),
        ("G1 X[1/0] F1\n", 1, 7, "Attempt to divide by zero"),
        ("#2=SQRT[-1]\n", 1, 4, "Negative argument to sqrt"),
        ("G1 X[ACOS[2]] F1\n", 1, 6, "Argument to acos out of range"),
        ("#1=#<undefined>\n", 1, 4, "Named parameter #<undefined> not defined"),
        ("#5400=1\n", 1, 2, "Parameter is readonly"),
        ("G1 X[1+ F1\n", 1, 9, "Unknown word starting with f"),
        ("G12\n", 1, 1, "Unknown g code used: G12"),
        ("G95\n", 1, 1, "G95: G95 (feed per revolution) is not supported"),
        ("G1 N20 X2 F1\n", 1, 4, "Bad character 'n' used"),
        ("G0 X" + "1" * 300 + "\n", 1, 256, "Command too long"),
    ],
)
def test_reader_errors_name_line_and_column(text, line, col, words):
    err = error_of(text, source="prog.ngc")
    assert (err.line, err.column) == (line, col)
    assert err.message.startswith(words)
    assert str(err).startswith(f"prog.ngc:{line}:{col}: error: ")


def test_percent_in_the_middle_is_an_error():
    err = error_of("G0 X1\n%\n")
    assert err.line == 2 and "only allowed" in err.message


# -- modal state -------------------------------------------------------------------


def test_units_convert_xyz_ijk_and_feed_but_never_abc():
    out = motions("G20 G0 X1 Y2 Z0.5 A10\nG2 X3 Y2 I1 J0 F10\nG21 G1 X1 F100\n")
    assert out[0].end == pytest.approx((25.4, 50.8, 12.7, 10.0, 0, 0))
    assert out[1].center == pytest.approx((50.8, 50.8, 12.7))
    assert out[1].feed == pytest.approx(254.0)
    assert out[2].end == pytest.approx((1.0, 50.8, 12.7, 10.0, 0, 0))
    # LinuxCNC's order of execution sets F (step 4) before G21 (step 16): F100 on that
    # line is still 100 in/min, as the rs274 oracle shows.
    assert out[2].feed == pytest.approx(2540.0)
    assert motions("G20\nG21\nG1 X1 F100\n")[0].feed == 100.0


def test_incremental_and_absolute_arc_centres():
    a, b = motions("G91 G0 X10 Y10\nG2 X10 Y0 I5 J0 F60\nG90.1 G90 G3 X30 Y10 I25 J10\n")[1:]
    assert a.end[:2] == (20.0, 10.0) and a.center[:2] == (15.0, 10.0)
    assert b.center[:2] == (25.0, 10.0) and b.direction == "ccw"


def test_work_offsets_g92_and_g53_end_in_machine_coordinates():
    out = ends(
        "G10 L2 P1 X100 Y50\nG0 X1 Y1\nG92 X0 Y0\nG0 X2\nG53 G0 X5\nG92.1\nG0 X0 Y0\nG55 G0 X0\n"
    )
    assert out == [
        (101.0, 51.0, 0, 0, 0, 0),
        (103.0, 51.0, 0, 0, 0, 0),
        (5.0, 51.0, 0, 0, 0, 0),
        (100.0, 50.0, 0, 0, 0, 0),
        (0.0, 50.0, 0, 0, 0, 0),
    ]


def test_parameters_preload_offsets_and_home():
    params = {5221: 10.0, 5222: -5.0, 5161: 1.0, 5163: 40.0}
    assert ends("G0 X0 Y0\nG28\n", parameters=params) == [
        (10.0, -5.0, 0, 0, 0, 0),
        (10.0, -5.0, 0, 0, 0, 0),
        (1.0, 0.0, 40.0, 0, 0, 0),
    ]


def test_inverse_time_gives_move_time_and_needs_f_every_move():
    f = motions("G93 G1 X10 F2\nG2 X20 I5 F0.5\n")
    assert f[0].time == pytest.approx(30.0) and f[0].feed is None
    assert f[1].time == pytest.approx(120.0)
    assert "F word missing" in error_of("G93 G1 X10 F2\nG1 X20\n").message


def test_g94_after_g93_needs_a_new_feed():
    assert "zero feed rate" in error_of("G1 X1 F100\nG93 G1 X2 F1\nG94 G1 X3\n").message


def test_zero_length_moves_are_kept_like_linuxcnc():
    out = motions("G1 F100\nG1\n")
    assert [m.kind for m in out] == ["feed", "feed"] and out[0].end == (0.0,) * 6


def test_path_control_is_recorded():
    out = motions(
        "G1 X1 F100\nG64 P0.02 Q0.01 G1 X2\nG61 G1 X3\nG61.1 G1 X4\nG20 G64 P0.001 G1 X1\n"
    )
    assert [m.path.mode for m in out] == ["G64", "G64", "G61", "G61.1", "G64"]
    assert out[0].path.tolerance is None
    assert (out[1].path.tolerance, out[1].path.naive_tolerance) == (0.02, 0.01)
    assert out[4].path.tolerance == pytest.approx(0.0254)
    assert out[2].path.exact and not out[1].path.exact


def test_events_pass_through_in_linuxcnc_order():
    out = moves(
        "G0 X1 F10 S100 T3 M6 M3 M8 G4 P1 (MSG,hi)\nG43 H3\nG49\nM7 M8\nM9 M5\nM1\nM0\nM30\n"
    )
    names = [(m.kind, getattr(m, "name", None), getattr(m, "value", None)) for m in out]
    assert names == [
        ("event", "message", "hi"),
        ("event", "spindle_speed", 100.0),
        ("event", "tool_select", 3),
        ("event", "tool_change", 3),
        ("event", "spindle", "cw"),
        ("event", "coolant", "flood"),
        ("dwell", None, None),
        ("rapid", None, None),
        ("event", "tool_offset", {"tool": 3, "offset": [0.0, 0.0, 0.0]}),
        ("event", "tool_offset", {"tool": None, "offset": [0.0, 0.0, 0.0]}),
        ("event", "coolant", "mist"),
        ("event", "coolant", "flood"),
        ("event", "spindle", "off"),
        ("event", "coolant", "off"),
        ("event", "optional_stop", "M1"),
        ("event", "program_stop", "M0"),
        ("event", "program_end", "M30"),
    ]
    assert out[6].seconds == 1.0
    assert out[-1].stops_motion and not out[0].stops_motion


def test_unknown_m_code_warns_by_default_and_fails_strict():
    interp = Interpreter("p.ngc")
    out = list(interp.run(["M428\n", "M2\n"]))
    assert out[0].name == "mcode" and out[0].value == 428
    assert [str(w) for w in interp.warnings] == [
        "p.ngc:1:1: warning: unknown M-code M428 passed through as an event"
    ]
    err = error_of("M428\n", strict=True, source="p.ngc")
    assert str(err) == "p.ngc:1:1: error: M-code greater than 199: M428"


def test_missing_program_end_is_a_warning():
    interp = Interpreter("p.ngc")
    list(interp.run(["G0 X1\n"]))
    assert "no program end" in str(interp.warnings[-1])


# -- arcs -------------------------------------------------------------------------


def test_planes_use_the_right_axis_pairs_and_helical_axis():
    g18, g19 = motions("G18 G2 Z10 X10 Y3 K10 I0 F100\nG19 G0 X0 Y0 Z0\nG3 Y10 Z10 X-2 J10 K0\n")[
        0::2
    ]
    assert g18.plane == "ZX" and g18.center == (0.0, 0.0, 10.0)  # Z-X: K is the Z offset
    assert g18.end == (10.0, 3.0, 10.0, 0, 0, 0)  # Y is the helical axis
    assert g19.plane == "YZ" and g19.center == (0.0, 10.0, 0.0) and g19.end[0] == -2.0


def test_full_circle_turns_and_r_form():
    full, turns, small, large = motions(
        "G0 X10\nG2 X10 Y0 I-10 F100\nG3 X10 Y0 Z-3 I-10 P3\nG2 X0 Y10 R10\nG2 X10 Y0 R-10\n"
    )[1:]
    assert full.end[:2] == (10.0, 0.0) and full.center[:2] == (0.0, 0.0) and full.turns == 1
    assert turns.turns == 3 and turns.end[2] == -3.0
    # R > 0: the short way round; R < 0: the long way. From (10,0) cw to (0,10) with R10.
    assert small.center[:2] == pytest.approx((10.0, 10.0))
    assert large.center[:2] == pytest.approx((10.0, 10.0))  # (0,10) -> (10,0) long cw arc


def _arc_with_end_radius(r1, r2, inches=False):
    """An XY arc centred at the origin from (r1, 0) to a point at radius r2 (45°)."""
    e = r2 / math.sqrt(2)
    units = "G20" if inches else "G21"
    return f"{units} G0 X{r1!r} Y0\nG3 X{e!r} Y{e!r} I{-r1!r} J0 F10\n"


@pytest.mark.parametrize(
    ("r1", "r2", "inches", "ok"),
    [
        (1000.0, 1000.5, False, True),  # 0.5 mm > tol but 0.05 % relative: accepted
        (10000.0, 10003.0, False, False),  # 3 mm > 100 x 0.0283 mm: rejected however large
        (10.0, 10.05, False, False),  # 0.05 mm > tol and 0.5 % relative: rejected
        (1.0, 1.02, False, True),  # 2 % relative but 0.02 mm < tol: accepted
        (1.0, 1.0028, True, True),  # inches: 0.0028 in < 0.002828 in
        (1.0, 1.003, True, False),  # 0.003 in > tol and 0.3 %
    ],
)
def test_arc_radius_rule(r1, r2, inches, ok):
    text = _arc_with_end_radius(r1, r2, inches)
    if ok:
        assert motions(text)[1].kind == "arc"
    else:
        assert error_of(text).message.startswith(
            "Radius to end of arc differs from radius to start"
        )


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("G2 X1 Y1 F10\n", "R i j k words all missing for arc"),
        ("G2 X1 Y1 R1 I1 F10\n", "Mixed radius-ijk format for arc"),
        ("G2 X1 Y1 K1 F10\n", "K word given for arc in XY plane"),
        ("G2 X10 R1 F10\n", "Arc radius too small to reach end point"),
        ("G2 R1 F10\n", "Current point same as end point of arc"),
        ("G2 X1 I0.5 P1.5 F10\n", "P word with G2 or G3 must be a positive integer"),
        ("G2 X0 Y0 I0 J0 F10\n", "Zero-radius arc"),
    ],
)
def test_arc_errors(text, words):
    assert error_of(text).message.startswith(words)


# -- canned cycles ----------------------------------------------------------------


def test_g81_hand_expanded():
    out = motions("G0 X0 Y0 Z10\nG98 G81 X5 Y5 Z-2 R1 F100\nG99 X8\n")[1:]
    assert [(m.kind, m.end[:3]) for m in out] == [
        ("rapid", (5.0, 5.0, 10.0)),
        ("rapid", (5.0, 5.0, 1.0)),
        ("feed", (5.0, 5.0, -2.0)),
        ("rapid", (5.0, 5.0, 10.0)),
        ("rapid", (8.0, 5.0, 10.0)),
        ("rapid", (8.0, 5.0, 1.0)),
        ("feed", (8.0, 5.0, -2.0)),
        ("rapid", (8.0, 5.0, 1.0)),
    ]
    assert all(m.path.exact for m in out)


def test_g83_pecks_back_to_r_and_rapids_to_just_above_last_depth():
    out = motions("G0 Z5\nG83 X0 Y0 Z-1.5 R0 Q1 F100\n")[1:]
    assert [(m.kind, m.end[2]) for m in out] == [
        ("rapid", 5.0),
        ("rapid", 0.0),
        ("feed", -1.0),
        ("rapid", 0.0),
        ("rapid", pytest.approx(-1.0 + 0.254)),
        ("feed", -1.5),
        ("rapid", 0.0),
    ]


def test_g98_after_g99_rises_straight_up_before_moving():
    out = motions("G0 Z10\nG99 G81 X1 Y1 Z-2 R2 F100\nG98 X2\n")[5:]
    assert [m.end[:3] for m in out[:3]] == [(1.0, 1.0, 10.0), (2.0, 1.0, 10.0), (2.0, 1.0, 2.0)]


def test_incremental_cycle_with_repeats():
    out = motions("G0 X0 Y0 Z5\nG91 G98 G81 X10 Z-3 R-4 L3 F100\n")[1:]
    holes = [m.end for m in out if m.kind == "feed"]
    assert holes == [(10.0, 0, -2.0, 0, 0, 0), (20.0, 0, -2.0, 0, 0, 0), (30.0, 0, -2.0, 0, 0, 0)]
    assert out[-1].end == (30.0, 0, 5.0, 0, 0, 0)


def test_dwell_cycles_and_errors():
    assert [
        m.seconds for m in motions("G82 X1 Y1 Z-1 R1 P0.5 F100\nX2\n") if isinstance(m, Dwell)
    ] == [0.5, 0.5]
    for text, words in [
        ("G82 X1 Z-1 R1 F100\n", "Dwell time p word missing with g82"),
        ("G83 X1 Z-1 R1 F100\n", "Q word missing with g83"),
        ("G83 X1 Z-1 R1 Q-1 F100\n", "Negative or zero q value used"),
        ("G81 X1 Y1 Z-1 F100\n", "R clearance plane unspecified in cycle"),
        ("G81 X1 Y1 R1 F100\n", "z value unspecified in xy plane canned cycle"),
        ("G93 G81 X1 Z-1 R1 F100\n", "Cannot use inverse time feed with canned cycles"),
        ("G81 X1 Z-1 R1\n", "Cannot feed with zero feed rate"),
    ]:
        assert error_of(text).message.startswith(words), text


# -- files and fuzzing ------------------------------------------------------------


def test_parse_file_streams_and_reports_bad_bytes(tmp_path):
    good = tmp_path / "a.nc"
    good.write_bytes(b"G21\r\nG0 X1 (caf\xe9 comment)\r\nM2\r\n")
    assert [m.end[0] for m in parse_file(good) if m.kind == "rapid"] == [1.0]
    bad = tmp_path / "b.nc"
    bad.write_bytes(b"G0 X1\nG0 X\xff2\n")
    with pytest.raises(GCodeError) as err:
        list(parse_file(bad))
    assert (err.value.line, err.value.column) == (2, 5)
    nul = tmp_path / "c.nc"
    nul.write_bytes(b"G0 X1\n\x00\x01\x02")
    with pytest.raises(GCodeError, match="NUL"):
        list(parse_file(nul))


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.text(alphabet=st.characters(codec="utf-8"), max_size=300))
def test_fuzz_text_raises_only_gcode_errors(text):
    try:
        for _ in parse_text(text):
            pass
    except GCodeError as err:
        assert err.line is None or err.line >= 1


_GCODEISH = st.lists(
    st.one_of(
        st.sampled_from(list("GXYZABCIJKRPQFSTMNLHD()%;/#[]+-. \t\n0123456789")),
        st.sampled_from(["G1", "G2", "G3", "G0", "G81", "G83", "G90", "G91", "G20", "G17", "G18"]),
    ),
    max_size=120,
).map("".join)


@settings(max_examples=600, deadline=None)
@given(_GCODEISH)
def test_fuzz_gcode_like_text(text):
    try:
        for _ in parse_text(text):
            pass
    except GCodeError:
        pass


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300))
def test_fuzz_bytes_raise_only_gcode_errors(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("fz") / "f.ngc"
    path.write_bytes(data)
    try:
        for _ in parse_file(path):
            pass
    except GCodeError:
        pass


# -- CLI ------------------------------------------------------------------------------


def test_cli_parse_ndjson_and_exit_codes(tmp_path):
    prog = tmp_path / "p.ngc"
    prog.write_text("G21 G0 X1 Y2\nG2 X3 Y2 I1 F100\nM428\nM2\n")
    proc = subprocess.run(["hexapod", "parse", str(prog)], capture_output=True, text=True)
    assert proc.returncode == 0
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    assert rows[0] == {"line": 1, "kind": "rapid", "end": [1.0, 2.0, 0, 0, 0, 0], "feed": None}
    assert rows[1]["kind"] == "arc" and rows[1]["center"] == [2.0, 2.0, 0.0]
    assert (rows[1]["plane"], rows[1]["direction"], rows[1]["turns"]) == ("XY", "cw", 1)
    assert proc.stderr == f"{prog}:3:1: warning: unknown M-code M428 passed through as an event\n"
    strict = subprocess.run(
        ["hexapod", "parse", str(prog), "--strict"], capture_output=True, text=True
    )
    assert strict.returncode == 2
    assert strict.stderr.strip().endswith(f"{prog}:3:1: error: M-code greater than 199: M428")
    assert "Traceback" not in strict.stderr


def test_cli_parse_writes_each_move_as_json_dumps_of_its_dict(tmp_path, capsys):
    """hexapod parse writes straight moves without the json module: every line is the
    text json.dumps gives of the move's as_dict (rapids, feeds, G93 feeds, arcs, dwells,
    events; negative zero, tiny and huge numbers, long fractions)."""
    from postproc.cli.main import main

    prog = tmp_path / "p.ngc"
    prog.write_text(
        "G21 G0 X-0 Y-0.000000000000001 Z[10 ** 30]\nG1 X1.1 Y2.2 Z0.3 A1 B-2 C3 F123.456\n"
        "G1 X[1/3] Y[2/7] Z[0 - 10 ** 20]\nG93 G1 X2 Y0 F30\nG94 G2 X4 Y0 I1 J0 F100\nG4 P0.5\n"
        "M3 S1000\nG0 X0 Y0 Z5\nM2\n"
    )
    assert main(["parse", str(prog)]) == 0
    out = capsys.readouterr().out.splitlines()
    moves = list(parse_file(prog))
    dumps = json.JSONEncoder(separators=(",", ":")).encode
    assert out == [dumps(m.as_dict()) for m in moves]
    assert {m.kind for m in moves} >= {"rapid", "feed", "arc", "dwell", "event"}


_SPELLINGS = st.one_of(
    st.from_regex(r"[-+]?[0-9]{1,4}(\.[0-9]{0,5})?", fullmatch=True),
    st.from_regex(r"[-+]?\.[0-9]{1,5}", fullmatch=True),
    st.sampled_from(["1.2.3", ".", "-.", "..", "+", "5..", "0.0.0"]),
)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(["G0", "G1", ""]), st.lists(_SPELLINGS, min_size=3, max_size=3), _SPELLINGS)
def test_the_fast_lane_reads_numbers_as_the_reader_does(g, xyz, feed):
    """A plain motion line (the interpreter's fast lane) and the same line with a
    comment (the reader and the full executor) give the same moves, or the same error
    at the same column, for every spelling of a number, including non-numbers."""
    line = f"{g} X{xyz[0]} Y{xyz[1]} Z{xyz[2]} F{feed}".strip()

    def run(text):
        try:
            return [(type(m).__name__, m.end, getattr(m, "feed", None)) for m in moves(text)]
        except GCodeError as exc:
            return str(exc)

    fast, full = run(f"G21 F100\n{line}\nM2\n"), run(f"G21 F100\n{line} (full way)\nM2\n")
    assert fast == full
