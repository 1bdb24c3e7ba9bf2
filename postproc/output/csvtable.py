"""Numeric CSV tables in and out, in bounded chunks, with errors that name row and column.

Reading selects named columns from a header (extra columns are passed over, so
the output of one command feeds the next); every value must be a finite
number. Writing uses the shortest text that reads back to the same float.
"""

from __future__ import annotations

import io
from collections.abc import Iterable, Iterator, Sequence
from typing import TextIO

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError

CHUNK_ROWS = 65536


def _split_header(line: str) -> list[str]:
    return [h.strip().lower() for h in line.strip().lstrip("\ufeff").split(",")]


def read_columns(
    stream: TextIO,
    choices: Sequence[Sequence[str]],
    source: str,
    chunk_rows: int = CHUNK_ROWS,
) -> tuple[int, Iterator[NDArray[np.float64]]]:
    """Read the header and yield (rows, k) float blocks of one of several column sets.

    ``choices`` lists acceptable column sets (e.g. ``[l1..l6]`` or ``[e1..e6]``);
    the first whose names all appear in the header is used. Returns the index of
    that choice and an iterator of blocks.
    """
    header_line = stream.readline()
    if not header_line.strip():
        raise InputError("empty input: expected a header line", source, line=1)
    header = _split_header(header_line)
    seen: set[str] = set()
    for col, name in enumerate(header, 1):
        if name in seen:
            raise InputError(f"duplicate column {name!r} in header", source, 1, col)
        seen.add(name)
    for which, names in enumerate(choices):
        if all(n in header for n in names):
            idx = [header.index(n) for n in names]
            return which, _blocks(stream, source, header, idx, chunk_rows)
    wanted = " or ".join(",".join(c) for c in choices)
    raise InputError(f"header must contain the columns {wanted}", source, line=1)


def _blocks(
    stream: TextIO, source: str, header: list[str], idx: list[int], chunk_rows: int
) -> Iterator[NDArray[np.float64]]:
    width = len(header)
    line_no = 1
    while True:
        lines: list[str] = []
        first = line_no + 1
        for raw in stream:
            line_no += 1
            lines.append(raw)
            if len(lines) >= chunk_rows:
                break
        if not lines:
            return
        yield _parse_block(lines, first, source, header, width, idx)


def _parse_block(
    lines: list[str], first: int, source: str, header: list[str], width: int, idx: list[int]
) -> NDArray[np.float64]:
    """Parse lines into floats fast; on any problem, find and report the exact cell."""
    body = [ln for ln in lines if ln.strip()]
    if not body:
        return np.empty((0, len(idx)))
    try:
        data = np.loadtxt(io.StringIO("".join(body)), delimiter=",", ndmin=2, dtype=np.float64)
        if data.shape[1] == width and np.isfinite(data[:, idx]).all():
            return np.ascontiguousarray(data[:, idx])
    except ValueError:
        pass
    values: list[list[float]] = []
    for offset, raw in enumerate(lines):
        if not raw.strip():
            continue
        row = first + offset
        cells = raw.rstrip("\r\n").split(",")
        if len(cells) != width:
            raise InputError(f"expected {width} values, found {len(cells)}", source, line=row)
        parsed = []
        for col, cell in enumerate(cells, 1):
            try:
                value = float(cell)
            except ValueError:
                value = None
            if value is None or not np.isfinite(value):
                kind = "a number" if value is None else "a finite number"
                raise InputError(
                    f"column {header[col - 1]!r}: {cell.strip()!r} is not {kind}", source, row, col
                )
            parsed.append(value)
        values.append([parsed[i] for i in idx])
    return np.array(values, dtype=np.float64).reshape(-1, len(idx))


def format_rows(rows: NDArray[np.float64]) -> str:
    """CSV text of a 2-D float block, each value in its shortest round-trip form."""
    return "".join(",".join(map(repr, r)) + "\n" for r in rows.tolist())


def stream_header(columns: Sequence[str]) -> str:
    """The header line of a sample stream in CSV: ``t,line,`` then the value columns."""
    return ",".join(["t", "line", *columns]) + "\n"


def format_stream(t: NDArray[np.float64], line: NDArray[np.int64], values: NDArray) -> str:
    """CSV rows ``t,line,values...`` of a block of samples, floats in shortest round-trip form."""
    return "".join(
        f"{a!r},{b}," + ",".join(map(repr, r)) + "\n"
        for a, b, r in zip(t.tolist(), line.tolist(), values.tolist(), strict=True)
    )


def write_table(out: TextIO, header: Sequence[str], blocks: Iterable[NDArray[np.float64]]) -> None:
    """Write a header and float blocks as CSV."""
    out.write(",".join(header) + "\n")
    for block in blocks:
        out.write(format_rows(block))
