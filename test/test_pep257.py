# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""ament_pep257 over the package's Python sources.

The ament convention also demands D213 (summary on the second line); CONTRIBUTING.md puts the
summary on the first line, so D213 is ignored and either placement passes.
"""

from pathlib import Path

from ament_pep257.main import main

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ('curved_deposition', 'test', 'launch', 'bench', 'setup.py')


def test_pep257():
    paths = [str(ROOT / name) for name in SOURCES if (ROOT / name).exists()]
    rc = main(argv=['--add-ignore', 'D213', '--', *paths])
    assert rc == 0, 'Found code style errors / warnings (printed above)'
