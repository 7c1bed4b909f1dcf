# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Numeric CSV tables written with whole-array numpy operations, byte for byte as ``np.savetxt``.

``np.savetxt`` formats row after row in Python (1.6 s for a 450k-row toolpath). Here each column
becomes a matrix of digit bytes (fixed-point numbers rounded as printf rounds them), the columns
are joined with commas and newlines, and the unused bytes are dropped: the same text ~10x faster.
"""

from pathlib import Path
from typing import Optional, Sequence

import numpy as np

CHUNK_ROWS = 100_000                 # rows formatted at a time (bounds the digit matrices)
EXACT_BELOW = 2.0 ** 52              # scaled magnitudes with an exact integer part in float64
COMMA, NEWLINE, DOT, MINUS = (ord(c) for c in ',\n.-')
THREE_DIGITS = np.array([b'%03d' % k for k in range(1000)], dtype='S3')   # '000' ... '999'


def write_csv(path: Path, header: str, columns: Sequence[np.ndarray],
              decimals: Sequence[Optional[int]]) -> Path:
    """
    Write ``header`` and the rows of ``columns``, as savetxt with fmt ``%.{d}f`` (``%d`` for None).

    columns : equal-length 1-D arrays; decimals : digits after the point per column, None for
        an integer column
    """
    columns = [np.asarray(c) for c in columns]
    rows = len(columns[0]) if columns else 0
    with open(path, 'wb') as stream:
        stream.write(header.encode('utf-8') + b'\n')
        for start in range(0, rows, CHUNK_ROWS):
            chunk = [c[start:start + CHUNK_ROWS] for c in columns]
            stream.write(format_rows(chunk, decimals))
    return Path(path)


def format_rows(columns: Sequence[np.ndarray], decimals: Sequence[Optional[int]]) -> bytes:
    """Return the CSV text (bytes) of these columns, one line per row, each ending in a newline."""
    rows = len(columns[0])
    pieces = []
    for k, (column, digits) in enumerate(zip(columns, decimals)):
        pieces.append(np.full((rows, 1), NEWLINE if k == 0 else COMMA, dtype=np.uint8))
        pieces.append(_column_bytes(column, digits))
    table = np.hstack(pieces[1:] + pieces[:1])             # the first separator ends the row
    flat = table.ravel()
    return flat[flat != 0].tobytes()


def _column_bytes(values: np.ndarray, decimals: Optional[int]) -> np.ndarray:
    """(rows, width) uint8: the formatted numbers left to right, unused bytes 0."""
    if decimals is None:
        values = np.asarray(values, dtype=np.int64)
        return _digits(np.abs(values), values < 0, 0)
    values = np.asarray(values, dtype=float)
    scaled = np.abs(values) * 10.0 ** decimals
    if not (np.isfinite(scaled).all() and scaled.max(initial=0.0) < EXACT_BELOW):
        return np.array([b'%.*f' % (decimals, x) for x in values], dtype=bytes).reshape(
            -1, 1).view(np.uint8)
    whole = np.rint(scaled).astype(np.int64)
    # printf rounds the exact binary value; the scaled product may sit on the other side of .5
    near = np.flatnonzero(np.abs(scaled - np.floor(scaled) - 0.5) <= 4 * np.spacing(scaled))
    whole[near] = [int(('%.*f' % (decimals, abs(values[i]))).replace('.', '')) for i in near]
    return _digits(whole, np.signbit(values), decimals)


def _digits(whole: np.ndarray, negative: np.ndarray, decimals: int) -> np.ndarray:
    """Bytes of sign, integer digits, point and ``decimals`` digits of ``whole`` / 10**decimals."""
    width = max(len(str(int(whole.max(initial=0)))), decimals + 1)
    groups = -(-width // 3)                                 # digits looked up three at a time
    thousands = whole[:, None] // 1000 ** np.arange(groups - 1, -1, -1, dtype=np.int64) % 1000
    digits = THREE_DIGITS[thousands].view(np.uint8).reshape(len(whole), 3 * groups)
    digits = digits[:, 3 * groups - width:]
    integer = width - decimals                              # digits before the point
    out = np.empty((len(whole), 1 + width + (decimals > 0)), dtype=np.uint8)
    out[:, 0] = np.where(negative, MINUS, 0)
    out[:, 1:1 + integer] = digits[:, :integer]
    if decimals:
        out[:, 1 + integer] = DOT
        out[:, 2 + integer:] = digits[:, integer:]
    leading = out[:, 1:integer]                             # every integer digit but the units
    leading *= whole[:, None] >= 10 ** np.arange(width - 1, decimals, -1, dtype=np.int64)
    return out
