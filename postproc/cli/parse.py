"""``hexapod parse``: a G-code program's canonical moves as NDJSON, as the interpreter reads it."""

from __future__ import annotations

import argparse
import sys

from ..canon import Feed, Move, Rapid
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
        write(_plain(move) or dumps(move.as_dict()) + "\n")
    return 0


def _plain(move: Move) -> str | None:
    """The JSON line of a straight move, written directly (nine in ten of a program's
    moves; json.dumps of its ``as_dict`` gives the same text, a test holds it to that,
    and writes every other move, and any with a number JSON spells otherwise)."""
    kind = type(move)
    if kind is Feed:
        if move.time is not None:
            return None
        feed = move.feed
    elif kind is Rapid:
        feed = 0.0
    else:
        return None
    x, y, z, a, b, c = move.end
    r = float.__repr__  # (JSON's spelling of a finite float; refuses an int or None)
    try:
        if x - x or y - y or z - z or a - a or b - b or c - c or feed - feed:
            return None  # NaN or infinite: JSON's own spelling
        f = "null" if kind is Rapid else r(feed)
        return (
            f'{{"line":{move.line},"kind":"{kind.kind}","end":[{r(x)},{r(y)},{r(z)},'
            f'{r(a)},{r(b)},{r(c)}],"feed":{f}}}\n'
        )
    except TypeError:
        return None
