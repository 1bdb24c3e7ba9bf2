"""Sinks for sample streams: one interface, a backend per file type (chosen by extension).

Every sink writes a table ``t, line, <six values>`` block by block and only
ever holds one block in memory. Files are written beside their target as
``NAME.part`` and renamed into place by :meth:`Sink.close`, so a reader never
sees half a file; :meth:`Sink.abort` removes the partial file.

- ``.csv``: header ``t,line,c1,...,c6``; floats in shortest round-trip form.
- ``.npy``: one structured array with fields ``t`` (f8), ``line`` (i8), c1..c6 (f8).
- ``.npz``: arrays ``t`` (N,), ``line`` (N,) and ``values`` (N, 6), plus ``columns``.
- ``.parquet``: columns as in CSV (needs pyarrow).
"""

from __future__ import annotations

import os
import tempfile
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from . import csvtable
from .columns import LEG_COLUMNS, POSE_COLUMNS

__all__ = ["LEG_COLUMNS", "POSE_COLUMNS", "Sink", "open_sink"]


class Sink:
    """Writes a stream of (t, line, values) blocks to one file."""

    def __init__(self, path: str | os.PathLike[str], columns: Sequence[str]) -> None:
        self.path = Path(path)
        self.columns = list(columns)
        self.part = self.path.with_name(self.path.name + ".part")
        self.rows = 0

    def write(self, t: NDArray, line: NDArray, values: NDArray) -> None:
        raise NotImplementedError

    def _finish(self) -> None:
        """Complete the partial file (subclasses)."""

    def close(self) -> None:
        """Finish the file and move it into place."""
        self._finish()
        os.replace(self.part, self.path)

    def abort(self) -> None:
        """Drop the partial file (on error)."""
        try:
            self._finish()
        finally:
            self.part.unlink(missing_ok=True)


class CsvSink(Sink):
    def __init__(self, path, columns) -> None:
        super().__init__(path, columns)
        self.f = open(self.part, "w", encoding="utf-8", newline="")  # noqa: SIM115
        self.f.write(csvtable.stream_header(self.columns))

    def write(self, t, line, values) -> None:
        self.f.write(csvtable.format_stream(t, line, values))
        self.rows += len(t)

    def _finish(self) -> None:
        if not self.f.closed:
            self.f.close()


def _dtype(columns: Sequence[str]) -> np.dtype:
    return np.dtype([("t", "<f8"), ("line", "<i8")] + [(c, "<f8") for c in columns])


def npy_row_bytes(columns: Sequence[str]) -> int:
    """Bytes one sample takes in an ``.npy`` of these columns (what a job's disk use is
    counted in)."""
    return _dtype(columns).itemsize


def _npy_header(descr: object, shape: tuple[int, ...]) -> bytes:
    """A version 1.0 .npy header whose size does not depend on the row count.

    It is sized for a 20-digit count and padded, so the placeholder written first
    can be overwritten in place with the final shape.
    """
    text = repr({"descr": descr, "fortran_order": False, "shape": shape})
    widest = repr({"descr": descr, "fortran_order": False, "shape": (10**20, *shape[1:])})
    total = -(-(len(widest) + 11) // 64) * 64
    body_len = total - 10
    text = text + " " * (body_len - len(text) - 1) + "\n"
    return b"\x93NUMPY\x01\x00" + body_len.to_bytes(2, "little") + text.encode("latin1")


class NpySink(Sink):
    def __init__(self, path, columns) -> None:
        super().__init__(path, columns)
        self.dtype = _dtype(self.columns)
        self.f = open(self.part, "wb")  # noqa: SIM115
        self.f.write(_npy_header(np.lib.format.dtype_to_descr(self.dtype), (0,)))

    def write(self, t, line, values) -> None:
        rec = np.empty(len(t), dtype=self.dtype)
        rec["t"] = t
        rec["line"] = line
        for i, c in enumerate(self.columns):
            rec[c] = values[:, i]
        self.f.write(memoryview(rec).cast("B"))  # the records' own bytes, not a copy
        self.rows += len(t)

    def _finish(self) -> None:
        if not self.f.closed:
            self.f.seek(0)
            self.f.write(_npy_header(np.lib.format.dtype_to_descr(self.dtype), (self.rows,)))
            self.f.close()


class NpzSink(Sink):
    """Streams each array to its own temporary .npy, then zips them on close."""

    def __init__(self, path, columns) -> None:
        super().__init__(path, columns)
        self.tmp = tempfile.TemporaryDirectory(dir=self.path.parent)
        self.parts = {
            "t": (np.dtype("<f8"), ()),
            "line": (np.dtype("<i8"), ()),
            "values": (np.dtype("<f8"), (6,)),
        }
        self.files = {k: open(Path(self.tmp.name, k + ".npy"), "wb") for k in self.parts}  # noqa: SIM115
        for k, (dt, shape) in self.parts.items():
            self.files[k].write(_npy_header(dt.str, (0, *shape)))

    def write(self, t, line, values) -> None:
        self.files["t"].write(np.ascontiguousarray(t, dtype="<f8").tobytes())
        self.files["line"].write(np.ascontiguousarray(line, dtype="<i8").tobytes())
        self.files["values"].write(np.ascontiguousarray(values, dtype="<f8").tobytes())
        self.rows += len(t)

    def _finish(self) -> None:
        if getattr(self, "_done", False):
            return
        self._done = True
        for k, f in self.files.items():
            dt, shape = self.parts[k]
            f.seek(0)
            f.write(_npy_header(dt.str, (self.rows, *shape)))
            f.close()
        with zipfile.ZipFile(self.part, "w", zipfile.ZIP_STORED, allowZip64=True) as z:
            for k in self.parts:
                z.write(Path(self.tmp.name, k + ".npy"), k + ".npy")
            z.writestr("columns.npy", _columns_npy(self.columns))
        self.tmp.cleanup()


def _columns_npy(columns: Sequence[str]) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, np.array(columns))
    return buf.getvalue()


class ParquetSink(Sink):
    def __init__(self, path, columns) -> None:
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise InputError(
                "parquet output needs pyarrow (pip install pyarrow)", str(path)
            ) from None
        super().__init__(path, columns)
        self.pa = pa
        fields = [pa.field("t", pa.float64()), pa.field("line", pa.int64())]
        fields += [pa.field(c, pa.float64()) for c in self.columns]
        self.schema = pa.schema(fields)
        self.writer = pq.ParquetWriter(self.part, self.schema)

    def write(self, t, line, values) -> None:
        cols = [self.pa.array(t), self.pa.array(line)]
        cols += [self.pa.array(values[:, i]) for i in range(len(self.columns))]
        self.writer.write_table(self.pa.Table.from_arrays(cols, schema=self.schema))
        self.rows += len(t)

    def _finish(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None


SINKS = {".csv": CsvSink, ".npy": NpySink, ".npz": NpzSink, ".parquet": ParquetSink}


def open_sink(path: str | os.PathLike[str], columns: Sequence[str]) -> Sink:
    """The sink for ``path``'s extension; InputError for one it does not know."""
    suffix = Path(path).suffix.lower()
    cls = SINKS.get(suffix)
    if cls is None:
        known = ", ".join(SINKS)
        raise InputError(f"unknown output type {suffix or '(none)'!r} (use {known})", str(path))
    parent = Path(path).resolve().parent
    if not parent.is_dir():
        raise InputError("output folder does not exist", str(path))
    return cls(path, columns)
