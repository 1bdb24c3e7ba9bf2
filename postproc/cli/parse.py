"""``hexapod parse``: a G-code program's canonical moves as NDJSON, as the interpreter reads it."""

from __future__ import annotations

import argparse
import sys

from .options import add_gcode_arguments, gcode_options_of


def register_parse(sub: argparse._SubParsersAction) -> None:
    """``hexapod parse``: G-code in, canonical moves out as NDJSON."""
    p = sub.add_parser(
        "parse",
        help="interpret a G-code program and print its canonical moves as NDJSON",
        description="Read an RS-274/NGC program (.nc .ngc .tap .gcode) as LinuxCNC does and "
        "write one JSON object per canonical move: line, kind, end, feed (and for arcs "
        "center, plane, direction, turns). Warnings and errors go to stderr as "
        "FILE:LINE:COL: warning|error: MESSAGE; bad input exits 2.",
    )
    p.add_argument("program", metavar="PROGRAM")
    p.add_argument(
        "--machine",
        "-m",
        metavar="NAME|FILE",
        help="start at this machine's home position, as hexapod post does (default: "
        "LinuxCNC's start at X0 Y0 Z0 A0 B0 C0)",
    )
    add_gcode_arguments(p)
    p.set_defaults(func=_parse)


def _parse(args: argparse.Namespace) -> int:
    import json

    from ..motion.program import Program

    program = Program(args.program, False, args.program, **gcode_options_of(args))
    start = (0.0,) * 6
    if args.machine:
        from .. import machine
        from ..machine import posemap

        m = machine.load(args.machine)
        start = tuple(float(v) for v in posemap.home_position(m))
        program = program.on(m)
    moves = program.moves(start, lambda w: print(w, file=sys.stderr))
    write = sys.stdout.write
    dumps = json.JSONEncoder(separators=(",", ":")).encode
    for move in moves:
        write(dumps(move.as_dict()) + "\n")
    return 0
