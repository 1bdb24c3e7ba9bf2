"""Cross-check the interpreter against LinuxCNC's own ``rs274`` on programs covering
every supported feature. Runs where rs274 is installed; skips with the reason elsewhere."""

import pytest

from postproc.gcode import parse_text

from . import gcode_compare as compare
from . import rs274_oracle as oracle

pytestmark = pytest.mark.skipif(oracle.RS274 is None, reason=oracle.SKIP_REASON)

PROGRAMS = {
    "reader": """%
( header comment )
n10 g21 g90 g17 g94 ; trailing comment
G0X1Y2Z3
g1 x  16.339 y +2.5 z-.5 F 318
G1 X.5 Y-0.25 (inline comment) Z1.
(MSG, Cutting the profile)
/G1 X7 Y7
G01 X2 Y3 Z0.0001
M2
%
""",
    "arcs_xy": """G21 G90 G17
G0 X10 Y0 Z0
G1 F600
G3 X0 Y10 I-10 J0
G2 X10 Y0 I0 J-10
G3 X10 Y0 I-10 J0
G2 X10 Y0 I-5 J0 P3
G3 X-10 Y0 Z-5 I-10 J0 P2
G2 X0 Y-10 R10
G2 X10 Y0 R-10
G3 X0 Y10 R10 A15 B-3 C7
G90.1 G2 X10 Y0 I0 J0
G91.1 G3 X0 Y10 I-10
M30
""",
    "arcs_zx_yz": """G21 G90
G18 G0 X0 Y0 Z10
G2 X10 Z0 I0 K-10 F300
G3 X0 Z10 Y4 I-10 K0
G2 Z-10 X0 R10
G19 G0 X0 Y10 Z0
G3 Y0 Z10 J-10 K0
G2 Y-10 Z0 X3 R10
G17 G0 X0 Y0
G2 X10 Y0 I5 J0
M2
""",
    "inches": """G20 G90 G17
G0 X1 Y1 Z0.5
G1 X2 Y1.5 F20
G2 X3 Y1.5 I0.5 J0
G92 X0 Y0
G1 X0.5 Y0.5
G92.2
G1 X0.5 Y0.5
G92.3
G1 X0.1 Y0.1
G92.1
G21 G1 X10 Y5 F300
G20 G0 Z1
G81 X1 Y1 Z-0.2 R0.1 F10
G83 X2 Y2 Z-0.5 R0.1 Q0.12
G80
M2
""",
    "incremental": """G21 G90 G0 X5 Y5 Z5
G91 G1 X1 Y-1 Z-0.5 F200
X1
G2 X2 Y0 I1 J0
G90 G1 X0 Y0
G91 G0 A10 B-5
G90
M2
""",
    "offsets": """G21 G90
G10 L2 P1 X10 Y5 Z-2 A1
G0 X1 Y1 Z1
G10 L2 P2 X-20 Y3
G55 G0 X1 Y1
G10 L20 P3 X0 Y0
G56 G1 X5 F100
G10 L2 P0 Z7
G1 Z0
G54 G1 X0 Y0 Z0
G59.3 G0 X2
G54 G92 X0 Y0
G0 X3 Y4
G53 G0 X0 Y0 Z0
G52 X1 Y1
G0 X0 Y0
G92.1
G0 X1 Y1
M2
""",
    "home": """G21 G90
G0 X10 Y10 Z10
G28.1
G0 X3 Y4 Z5
G30.1
G0 X0 Y0 Z0
G28
G30 X1
G28 Z2
G91 G30 Y1
G90
M2
""",
    "feed_modes": """G21 G90 G17 G0 X0 Y0 Z0
G93 G1 X10 F2
G1 X10 Y10 F6
G94 G1 X0 Y0 F150
G4 P0.5
G1 X5 F250 G4 P1.25
M2
""",
    "cycles_xy": """G21 G90 G17 G0 X0 Y0 Z10
G98 G81 X1 Y1 Z-2 R2 F100
X2
G99 X3 Y3
G82 X4 Y4 Z-1 R1 P0.5
G85 X5 Z-3 R1
G89 X6 Z-2 R1 P0.2
G73 X7 Z-2 R1 Q0.6
G83 X8 Z-2.5 R1 Q0.7
G83 X9 Q0.4
G80
G0 Z10
G91 G98 G81 X1 Y0 Z-3 R-5 L3
G99 G82 X0 Y1 Z-2 R-1 P0.1 L2
G90 G80
M2
""",
    "cycles_planes": """G21 G90
G18 G0 X0 Y10 Z0
G81 Z1 X1 Y-2 R2 F100
G99 G83 Z2 Y-3 R1 Q0.5
G80
G19 G0 X10 Y0 Z0
G98 G81 Y1 Z1 X-2 R2
G91 G82 Y1 Z0 X-1 R-1 P0.3 L2
G90 G80 G17
M2
""",
    "events": """G21 G90
T2 M6
G43 H2
S12000 M3 M8
M7
G0 X1 Y1 (MSG,spindle on)
M5 M9
G49
M1
M0
G64 P0.05 Q0.01
G1 X2 F100
G61 G1 X3
G61.1 G1 X4
G64 G1 X5
M30
G0 X99
""",
    "zero radius compensation": """G21 G17 G90 F300
G0 X0 Y0
G41.1 D0
G1 X10 Y0
G2 X20 Y0 I5 J0
G1 Y10
G40
G1 X0 Y0
M2
""",
}

PARAMS = {"home": {5161: 1.0, 5162: 2.0, 5163: 3.0, 5181: -1.0, 5182: -2.0, 5183: 4.0}}


def _ours(program: str, params: dict) -> list[tuple]:
    return compare.ours(parse_text(program, parameters=params, tools=oracle.sample_tool_table()))


@pytest.mark.parametrize("name", sorted(PROGRAMS))
def test_matches_linuxcnc(name):
    program = PROGRAMS[name]
    params = PARAMS.get(name, {})
    theirs, error = oracle.run(program, params)
    assert error is None, f"rs274 rejected the test program: {error}"
    ours = _ours(program, params)
    tol = 2e-3 if "G20" in program else 1e-4
    assert compare.first_difference(ours, theirs, tol) is None


ERRORS = {
    "G1 G0 X1\n": "Two g codes used from same modal group",
    "M3 M4\n": "Two m codes used from same modal group",
    "G1 X1 X2 F10\n": "Multiple x words on one line",
    "(nested (comment)\n": "Nested comment found",
    "(unclosed\n": "Unclosed comment found",
    "G1 X1\n": "Cannot do g1 with zero feed rate",
    "G93 G1 X1 F2\nG1 X2\n": "F word missing with inverse time g1 move",
    "G2 X1 Y1 F10\n": "R i j k words all missing for arc",
    "G2 X1 Y1 R0.3 F10\n": "Arc radius too small to reach end point",
    "G81 X1 Y1 Z2 R1 F10\n": "R less than z in cycle in xy plane",
    "G81 A1 X1 Y1 Z-2 R1 F10\n": "Cannot put an a in canned cycle",
    "G81 X1 Y1 Z-1 R1 L0 F10\n": "Cannot do zero repeats of cycle",
    "G92 G1 X1 F10\n": "Cannot use two g codes that both use axis values",
    "G12\n": "Unknown g code used",
    "G1 F10\nG80 X1\n": "Cannot use axis values with g80",
    "G1 X1 F10 H1\n": "H word with no G43",
    "G1 X1 I1 F10\n": "I word with no G2",
    "G10 L2 P10 X1\n": "P value out of range (0-9) with G10 L2",
    "G1 N20 X2 F1\n": "Bad character 'n' used",
}


@pytest.mark.parametrize("program", sorted(ERRORS))
def test_rejects_what_linuxcnc_rejects(program):
    _, error = oracle.run(program)
    assert error is not None and error.lower().startswith(ERRORS[program].lower())
    from postproc.gcode import GCodeError

    with pytest.raises(GCodeError) as err:
        list(parse_text(program))
    assert err.value.message.lower().startswith(ERRORS[program].lower())
