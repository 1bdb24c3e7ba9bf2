"""``hexapod parse``: a G-code program's canonical moves as NDJSON, as the interpreter reads it."""

from __future__ import annotations

import argparse
import sys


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
    p.add_argument("--strict", action="store_true", help="unknown M-codes are errors")
    p.add_argument("--block-delete", action="store_true", help="skip lines starting with '/'")
    p.add_argument("--var", metavar="FILE", help="LinuxCNC parameter file (work offsets, G28/G30)")
    p.add_argument(
        "--machine",
        "-m",
        metavar="NAME|FILE",
        help="start at this machine's home position, as hexapod post does (default: "
        "LinuxCNC's start at X0 Y0 Z0 A0 B0 C0)",
    )
    p.set_defaults(func=_parse)


def _parse(args: argparse.Namespace) -> int:
    import json

    from ..gcode import parse_file, read_var_file

    params = read_var_file(args.var) if args.var else None
    start = None
    if args.machine:
        from .. import machine
        from ..machine import posemap

        start = posemap.home_position(machine.load(args.machine))
    moves = parse_file(
        args.program,
        strict=args.strict,
        block_delete=args.block_delete,
        parameters=params,
        warn=lambda w: print(w, file=sys.stderr),
        position=start,
    )
    write = sys.stdout.write
    dumps = json.JSONEncoder(separators=(",", ":")).encode
    for move in moves:
        write(dumps(move.as_dict()) + "\n")
    return 0
