"""The options several commands share: the CAN bus (parsed into a :class:`BusConfig`) and
``--fixture X,Y,Z[,C]`` (parsed into a :class:`Fixture`)."""

from __future__ import annotations

import argparse

from ..canbus.bus import BusConfig, resolve
from ..errors import InputError
from ..motion.fixture import Fixture


def add_bus_arguments(p: argparse.ArgumentParser) -> None:
    """``--interface``, ``--channel``, ``--bitrate``, ``--bus-option KEY=VALUE``."""
    g = p.add_argument_group("CAN bus (python-can; also CAN_INTERFACE, CAN_CHANNEL, can.conf)")
    g.add_argument("--interface", "-i", help="virtual (default), socketcan, socketcand, ...")
    g.add_argument("--channel", "-c", help="e.g. vcan0, can0 (virtual: any name)")
    g.add_argument("--bitrate", type=int, help="bit/s, for adapters that need it")
    g.add_argument(
        "--bus-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="any other python-can option, e.g. host=127.0.0.1 port=29536",
    )


def bus_config_of(args: argparse.Namespace, channel: str | None = None) -> BusConfig:
    """The bus the options name; ``channel`` is the default when none is given."""
    options = {}
    for item in args.bus_option or []:
        if "=" not in item:
            raise InputError(f"--bus-option {item!r}: expected KEY=VALUE", "--bus-option")
        key, value = item.split("=", 1)
        options[key.strip()] = int(value) if value.strip().isdigit() else value.strip()
    return resolve(args.interface, args.channel or channel, args.bitrate, options)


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
