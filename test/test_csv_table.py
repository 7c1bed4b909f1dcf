# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""The vectorised CSV writer gives np.savetxt's text byte for byte, rounding included."""

import io

import numpy as np
import pytest

from curved_deposition.outputs.csv_table import format_rows, write_csv

AWKWARD = [0.0, -0.0, -1e-9, 1e-9, 0.5, -0.5, 5e-7, -5e-7, 0.0000015, 2.0000005, 123456.0000005,
           999999.9999999, -9.9999996, 1e8 + 0.25, 0.1 + 0.2, 1.0 / 3.0]


def savetxt_text(columns, decimals) -> bytes:
    """Return what np.savetxt writes for these columns and formats (no header)."""
    stream = io.BytesIO()
    np.savetxt(stream, np.column_stack(columns), delimiter=',',
               fmt=['%d' if d is None else f'%.{d}f' for d in decimals])
    return stream.getvalue()


@pytest.mark.parametrize('decimals', [0, 3, 6, 9])
def test_rows_match_savetxt_on_random_and_awkward_values(decimals):
    rng = np.random.default_rng(decimals)
    values = np.concatenate([rng.uniform(-500, 500, 5000), rng.uniform(-1e-5, 1e-5, 2000),
                             np.round(rng.uniform(-100, 100, 2000), decimals),  # on the digit
                             np.round(rng.uniform(-100, 100, 2000), decimals) + 0.5 * 10.0 ** (
                                 -decimals), AWKWARD])
    integers = rng.integers(-50, 100000, len(values))
    assert format_rows([values, integers], [decimals, None]) == \
        savetxt_text([values, integers], [decimals, None])


def test_values_beyond_fixed_point_are_written_as_printf_writes_them():
    values = np.array([np.nan, np.inf, -np.inf, 1e300, 2.5])
    assert format_rows([values], [6]) == savetxt_text([values], [6])


def test_a_file_longer_than_one_chunk_has_its_header_and_every_row(tmp_path, monkeypatch):
    monkeypatch.setattr('curved_deposition.outputs.csv_table.CHUNK_ROWS', 7)
    x = np.linspace(-3.0, 3.0, 50)
    path = write_csv(tmp_path / 't.csv', 'x,k', [x, np.arange(50)], [6, None])
    assert path.read_bytes() == b'x,k\n' + savetxt_text([x, np.arange(50)], [6, None])
