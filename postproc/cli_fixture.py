"""``--fixture X,Y,Z[,C]``: the option every command that runs a job shares."""

from __future__ import annotations

import argparse

from .fixture import Fixture


def add_fixture_argument(p: argparse.ArgumentParser) -> None:
    """``--fixture X,Y,Z[,C]`` (shared by post, stream and hil)."""
    p.add_argument(
        "--fixture",
        metavar="X,Y,Z[,C]",
        help="where the program's zero sits on the plate (mm, plate frame; C deg about its "
        "normal), after the program's own offsets; see `hexapod place` (default: 0,0,0)",
    )


def fixture_of(args: argparse.Namespace) -> Fixture:
    """The parsed ``--fixture`` (the identity when not given)."""
    return Fixture.parse(args.fixture) if args.fixture else Fixture()
