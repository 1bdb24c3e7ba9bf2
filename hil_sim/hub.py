"""A small CAN bus hub speaking the socketcand protocol on 127.0.0.1.

Machines without kernel CAN (containers, WSL, CI) cannot have ``vcan0``; with
this hub, processes still share one bus through python-can's stock
``socketcand`` interface: each client opens a channel (any name) in raw mode,
and every frame one client sends reaches every other client on that channel,
as SocketCAN delivers to the other sockets on an interface. Only the parts of
the protocol python-can uses are spoken: ``open``, ``rawmode``, ``send``,
``frame``.
"""

from __future__ import annotations

import asyncio
import logging
import time

log = logging.getLogger("hexapod.hub")


class Hub:
    """Channels of connected raw-mode clients; frames fan out to the others."""

    def __init__(self) -> None:
        self.channels: dict[str, set[asyncio.StreamWriter]] = {}
        self.frames = 0

    async def client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        channel = None
        raw = False
        buf = b""
        writer.write(b"< hi >")
        await writer.drain()
        try:
            while True:
                data = await reader.read(65536)
                if not data:
                    return
                buf += data
                while True:
                    start, end = buf.find(b"<"), buf.find(b">")
                    if start < 0 or end < 0:
                        if len(buf) > 4096:
                            buf = b""
                        break
                    msg = buf[start + 1 : end].decode("ascii", "replace").split()
                    buf = buf[end + 1 :]
                    if not msg:
                        continue
                    if msg[0] == "open" and len(msg) == 2 and channel is None:
                        channel = msg[1]
                        writer.write(b"< ok >")
                    elif msg[0] == "rawmode" and channel is not None:
                        raw = True
                        self.channels.setdefault(channel, set()).add(writer)
                        writer.write(b"< ok >")
                    elif msg[0] == "send" and raw and len(msg) >= 3:
                        self._fan_out(channel, writer, msg)
                    else:
                        writer.write(b"< error >")
                await writer.drain()
        except (ConnectionError, asyncio.IncompleteReadError):
            return
        finally:
            if channel is not None:
                self.channels.get(channel, set()).discard(writer)
            writer.close()

    def _fan_out(self, channel: str, sender: asyncio.StreamWriter, msg: list[str]) -> None:
        can_id, dlc = msg[1], int(msg[2], 16)
        data = "".join(f"{int(b, 16):02X}" for b in msg[3 : 3 + dlc])
        stamp = time.time()
        frame = f"< frame {can_id} {stamp:.6f} {data} >".encode()
        self.frames += 1
        for w in list(self.channels.get(channel, ())):
            if w is not sender:
                w.write(frame)


async def serve(host: str = "127.0.0.1", port: int = 29536, ready=None) -> None:
    """Run the hub until cancelled; ``ready`` (an event) is set once it listens."""
    hub = Hub()
    server = await asyncio.start_server(hub.client, host, port)
    log.info("bus hub listening on %s:%d", host, port)
    if ready is not None:
        ready.set()
    async with server:
        await server.serve_forever()
