"""Opening buses the python-can way: interface, channel, bitrate and any other option.

A :class:`BusConfig` is resolved once, at the edge: explicit values first, then
the ``CAN_INTERFACE`` / ``CAN_CHANNEL`` / ``CAN_BITRATE`` environment
variables, then python-can's ``can.conf``; the default is the in-process
``virtual`` interface. ``socketcan`` on ``vcan0`` or ``can0`` is the Linux path;
``socketcand`` reaches a bus hub over TCP.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

from ..errors import InputError

if TYPE_CHECKING:
    import can

DEFAULT = {"interface": "virtual", "channel": "hexapod"}
FORBIDDEN = {"udp_multicast"}


@dataclass(frozen=True)
class BusConfig:
    """One python-can bus: its interface, channel and every other option, resolved."""

    interface: str
    channel: str
    options: Mapping[str, Any] = field(default_factory=dict)
    """Further keyword arguments of ``can.Bus`` (bitrate, host, port, ...)."""

    def with_options(self, **options: Any) -> BusConfig:
        """The same bus with more options (e.g. ``receive_own_messages``)."""
        return replace(self, options={**self.options, **options})

    def with_channel(self, channel: str) -> BusConfig:
        return replace(self, channel=channel)


def resolve(
    interface: str | None = None,
    channel: str | None = None,
    bitrate: int | None = None,
    options: Mapping[str, Any] | None = None,
) -> BusConfig:
    """The bus configuration: explicit values, then environment and can.conf, then defaults."""
    import can  # here, not at import: commands that use no bus start without python-can

    explicit: dict[str, Any] = dict(options or {})
    for key, value in (("interface", interface), ("channel", channel), ("bitrate", bitrate)):
        if value is not None:
            explicit[key] = value
    if "interface" not in explicit and not any(
        "interface" in found for found in (can.util.load_environment_config(), _file_config())
    ):
        explicit["interface"] = DEFAULT["interface"]
    try:
        cfg = dict(can.util.load_config(config=explicit))
    except can.CanInterfaceNotImplementedError as exc:
        raise InputError(str(exc), "--interface") from None
    if cfg["interface"] in FORBIDDEN:
        raise InputError(f"interface {cfg['interface']!r} is not supported here", "--interface")
    iface = cfg.pop("interface")
    chan = cfg.pop("channel", None)
    if chan in (None, ""):
        chan = DEFAULT["channel"] if iface == "virtual" else "vcan0"
    return BusConfig(interface=iface, channel=str(chan), options=cfg)


def _file_config() -> dict[str, Any]:
    import can

    try:
        return can.util.load_file_config()
    except Exception:  # an unreadable can.conf is python-can's to report when it is used
        return {}


def open_bus(cfg: BusConfig) -> can.BusABC:
    """A python-can bus; InputError naming the interface when it cannot be opened."""
    import can

    try:
        return can.Bus(interface=cfg.interface, channel=cfg.channel, **cfg.options)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        where = f"{cfg.interface}:{cfg.channel}"
        raise InputError(f"cannot open CAN bus {where}: {exc}", "--interface") from None
