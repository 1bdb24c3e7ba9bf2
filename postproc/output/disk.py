"""The disk reserve a stream keeps free (light: the service's settings read it too)."""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from typing import TYPE_CHECKING

from ..errors import InputError

if TYPE_CHECKING:
    from .sinks import Sink

DISK_RESERVE = 1 << 30
"""Bytes of disk kept free: a stream that would leave less stops (the service's default
reserve is the same)."""


def check_disk(sinks: Sequence[Sink]) -> None:
    """Raise an :class:`InputError` naming the file when the disk under any sink has
    less than ``DISK_RESERVE`` bytes free, so a long program cannot fill it."""
    for sink in sinks:
        free = shutil.disk_usage(sink.part.parent).free
        if free < DISK_RESERVE:
            raise InputError(
                f"the disk has {free:,} bytes free, less than the {DISK_RESERVE:,} kept free: "
                "stopped, and the partial output removed",
                str(sink.path),
            )
