"""Uploads, streamed to disk under a cap: a program never takes more than the cap on
disk, whether the client sends Content-Length or not (chunked).

A multipart body is parsed as it arrives (python-multipart's push parser): the
file part goes straight to its file, counted, and the request is answered 413 the
moment it passes the cap; form fields are small strings, each at most once. Files
are written but not synced: the event loop never waits for the disk, and a file that
is kept is synced by whoever keeps it.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from pathlib import Path

from python_multipart.multipart import MultipartParser, parse_options_header

from .problems import Problem
from .schemas import TOOL_TABLE_BYTES

FIELD_CAP = 4096
"""Bytes a form field (not the file) may hold."""
FIELD_CAPS = {"tool_table": TOOL_TABLE_BYTES}
"""Fields that hold a file's text: as much as the JSON body's field of the same name."""


async def stream_to(chunks: AsyncIterator[bytes], path: Path, cap: int) -> int:
    """Write the chunks to ``path``; 413 as soon as they pass ``cap`` bytes. Not synced
    here: the event loop must not wait for the disk (whoever keeps the file syncs it)."""
    size = 0
    with open(path, "wb") as f:
        async for chunk in chunks:
            size += len(chunk)
            if size > cap:
                raise Problem(413, f"program over the {cap}-byte limit")
            f.write(chunk)
    return size


async def read_body(chunks: AsyncIterator[bytes], cap: int) -> bytes:
    """The whole body, at most ``cap`` bytes (413 beyond)."""
    out, size = [], 0
    async for chunk in chunks:
        size += len(chunk)
        if size > cap:
            raise Problem(413, f"body over the {cap}-byte limit")
        out.append(chunk)
    return b"".join(out)


class _Parts:
    """python-multipart callbacks: the file part ``file_field`` into ``path``, fields kept."""

    def __init__(self, path: Path, cap: int, file_field: str) -> None:
        self.path, self.cap, self.file_field = path, cap, file_field
        self.fields: dict[str, str] = {}
        self.filename: str | None = None
        self.file = None
        self.size = 0
        self.error: Problem | None = None
        self._header_name = b""
        self._header_value = b""
        self._disposition = b""
        self._name = ""
        self._is_file = False
        self._value = bytearray()

    def callbacks(self) -> dict:
        return {
            "on_part_begin": self._begin,
            "on_header_field": lambda d, a, b: self._add("_header_name", d[a:b]),
            "on_header_value": lambda d, a, b: self._add("_header_value", d[a:b]),
            "on_header_end": self._header_end,
            "on_headers_finished": self._headers_done,
            "on_part_data": self._data,
            "on_part_end": self._end,
        }

    def _add(self, attr: str, data: bytes) -> None:
        setattr(self, attr, getattr(self, attr) + data)

    def _begin(self) -> None:
        self._disposition = b""
        self._value = bytearray()

    def _header_end(self) -> None:
        if self._header_name.lower() == b"content-disposition":
            self._disposition = self._header_value
        self._header_name = self._header_value = b""

    def _fail(self, problem: Problem) -> None:
        self.error = self.error or problem
        raise problem

    def _headers_done(self) -> None:
        _, options = parse_options_header(self._disposition)
        if b"name" not in options:
            self._fail(Problem(400, "malformed multipart body: a part without a name"))
        self._name = options[b"name"].decode("utf-8", "replace")
        self._is_file = b"filename" in options
        if self._name in self.fields or (self._name == self.file_field and self.file is not None):
            self._fail(Problem(422, f"{self._name}: given more than once", field=self._name))
        if self._is_file:
            if self._name != self.file_field:
                self._fail(
                    Problem(
                        422,
                        f"{self.file_field}: a G-code file is required in field "
                        f"{self.file_field!r}, not {self._name!r}",
                        field=self.file_field,
                    )
                )
            self.filename = options[b"filename"].decode("utf-8", "replace")
            self.file = open(self.path, "wb")  # noqa: SIM115 - closed in finish()

    def _data(self, data: bytes, a: int, b: int) -> None:
        n = b - a
        if self._is_file:
            self.size += n
            if self.size > self.cap:
                self._fail(Problem(413, f"program over the {self.cap}-byte limit"))
            self.file.write(data[a:b])
        else:
            cap = FIELD_CAPS.get(self._name, FIELD_CAP)
            if len(self._value) + n > cap:
                self._fail(Problem(413, f"{self._name}: field over {cap} bytes", field=self._name))
            self._value += data[a:b]

    def _end(self) -> None:
        if not self._is_file:
            self.fields[self._name] = self._value.decode("utf-8", "replace")

    def finish(self) -> None:
        if self.file is not None and not self.file.closed:
            self.file.close()


async def receive_multipart(
    content_type: str, chunks: AsyncIterator[bytes], path: Path, cap: int, file_field: str
) -> tuple[dict[str, str], str]:
    """Stream a multipart body: the ``file_field`` part to ``path``; (fields, file name)."""
    _, params = parse_options_header(content_type)
    boundary = params.get(b"boundary")
    if not boundary:
        raise Problem(400, "malformed multipart body: no boundary")
    parts = _Parts(path, cap, file_field)
    parser = MultipartParser(boundary, parts.callbacks())
    try:
        async for chunk in chunks:
            parser.write(chunk)
        parser.finalize()
    except Problem:
        raise
    except Exception as exc:  # the parser's own errors: malformed input
        raise (parts.error or Problem(400, f"malformed multipart body: {exc}")) from None
    finally:
        parts.finish()
    if parts.file is None:
        raise Problem(
            422,
            f"{file_field}: a G-code file is required in field {file_field!r}",
            field=file_field,
        )
    return parts.fields, parts.filename or "program.ngc"
