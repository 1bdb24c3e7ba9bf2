"""Results as the client asks for them: CSV, NDJSON or NPY, chosen by ``?format=`` or
by ``Accept`` (q-values honoured), streamed a block at a time from the stored NPY."""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from fastapi import Query

from postproc.output import csvtable

from .problems import Problem

FORMATS = {"csv": "text/csv", "ndjson": "application/x-ndjson", "npy": "application/x-npy"}
FORMAT = Annotated[
    Literal["csv", "ndjson", "npy"] | None,
    Query(alias="format", description="overrides Accept: csv, ndjson or npy"),
]
WILDCARDS = {
    "*/*": ("csv", "ndjson", "npy"),
    "text/*": ("csv",),
    "application/*": ("ndjson", "npy"),
}
BLOCK = 32768
"""Rows converted at a time."""


def negotiate(fmt: str | None, accept: str) -> str:
    """The results format: ``?format=``, else the most preferred acceptable ``Accept``
    entry (q-values honoured, q=0 refuses), else CSV; 406 when nothing offered is."""
    if fmt:
        return fmt
    offers = []
    for order, item in enumerate(a for a in accept.split(",") if a.strip()):
        media, *params = (p.strip() for p in item.split(";"))
        q = 1.0
        for p in params:
            if p.lower().startswith("q="):
                try:
                    q = float(p[2:])
                except ValueError:
                    q = 0.0
        offers.append((-q, order, media.lower(), q))
    if not offers:
        return "csv"
    refused = {media for _, _, media, q in offers if q <= 0}
    for _, _, media, q in sorted(offers):
        if q <= 0:
            break
        for kind, served in FORMATS.items():
            if media == served or (kind == "npy" and media == "application/octet-stream"):
                return kind
        for kind in WILDCARDS.get(media, ()):
            if FORMATS[kind] not in refused:
                return kind
    raise Problem(406, "results come as text/csv, application/x-ndjson or application/x-npy")


def table(path: Path, columns: Sequence[str], kind: str) -> Iterator[bytes]:
    """A stored .npy stream as CSV or NDJSON text, a block at a time."""
    rec = np.load(path, mmap_mode="r")
    if kind == "csv":
        yield csvtable.stream_header(columns).encode()
    for start in range(0, len(rec), BLOCK):
        block = rec[start : start + BLOCK]
        vals = np.column_stack([block[c] for c in columns])
        if kind == "csv":
            yield csvtable.format_stream(block["t"], block["line"], vals).encode()
        else:
            yield "".join(
                json.dumps({"t": a, "line": b, **dict(zip(columns, r, strict=True))}) + "\n"
                for a, b, r in zip(
                    block["t"].tolist(), block["line"].tolist(), vals.tolist(), strict=True
                )
            ).encode()


def stream_responses(columns: Sequence[str]) -> dict:
    """OpenAPI ``content`` of a results route: its three media types."""
    names = ", ".join(("t", "line", *columns))
    return {
        "text/csv": {"schema": {"type": "string"}, "example": names.replace(", ", ",") + "\n"},
        "application/x-ndjson": {"schema": {"type": "string"}},
        "application/x-npy": {"schema": {"type": "string", "format": "binary"}},
    }
