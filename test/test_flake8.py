# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""ament_flake8 over the package's Python sources, with the settings in setup.cfg [flake8]."""

from pathlib import Path

from ament_flake8.main import main_with_errors

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ('curved_deposition', 'test', 'launch', 'bench', 'setup.py')


def test_flake8():
    paths = [str(ROOT / name) for name in SOURCES if (ROOT / name).exists()]
    rc, errors = main_with_errors(argv=['--config', str(ROOT / 'setup.cfg'), *paths])
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)
