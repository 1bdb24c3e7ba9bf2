"""Opening buses the python-can way: interface, channel, bitrate and any other option.

Settings come from the arguments, then the ``CAN_INTERFACE`` / ``CAN_CHANNEL`` /
``CAN_BITRATE`` environment variables, then python-can's ``can.conf``; the
default is the in-process ``virtual`` interface. ``socketcan`` on ``vcan0`` or
``can0`` is the Linux path; ``socketcand`` reaches a bus hub over TCP.
"""

from __future__ import annotations

import argparse
from typing import Any

import can

from ..errors import InputError

DEFAULT = {"interface": "virtual", "channel": "hexapod"}
FORBIDDEN = {"udp_multicast"}


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The bus options every bus-using command takes."""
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


def config(args: argparse.Namespace | None = None, **given: Any) -> dict[str, Any]:
    """The bus configuration: explicit values, then environment and can.conf, then defaults."""
    explicit: dict[str, Any] = {}
    if args is not None:
        for key in ("interface", "channel", "bitrate"):
            value = getattr(args, key, None)
            if value is not None:
                explicit[key] = value
        for item in getattr(args, "bus_option", []) or []:
            if "=" not in item:
                raise InputError(f"--bus-option {item!r}: expected KEY=VALUE", "--bus-option")
            key, value = item.split("=", 1)
            explicit[key.strip()] = int(value) if value.strip().isdigit() else value.strip()
    explicit.update({k: v for k, v in given.items() if v is not None})
    if "interface" not in explicit and not any(
        "interface" in found for found in (can.util.load_environment_config(), _file_config())
    ):
        explicit["interface"] = DEFAULT["interface"]
    try:
        cfg = dict(can.util.load_config(config=explicit))
    except can.CanInterfaceNotImplementedError as exc:
        raise InputError(str(exc), "--interface") from None
    if cfg.get("channel") in (None, ""):
        cfg["channel"] = DEFAULT["channel"] if cfg["interface"] == "virtual" else "vcan0"
    if cfg["interface"] in FORBIDDEN:
        raise InputError(f"interface {cfg['interface']!r} is not supported here", "--interface")
    return cfg


def _file_config() -> dict[str, Any]:
    try:
        return can.util.load_file_config()
    except Exception:  # an unreadable can.conf is python-can's to report when it is used
        return {}


def open_bus(cfg: dict[str, Any]) -> can.BusABC:
    """A python-can bus; InputError naming the interface when it cannot be opened."""
    try:
        return can.Bus(**cfg)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        where = f"{cfg.get('interface')}:{cfg.get('channel')}"
        raise InputError(f"cannot open CAN bus {where}: {exc}", "--interface") from None
