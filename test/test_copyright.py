# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Every Python file starts with the two-line SPDX header of CONTRIBUTING.md.

ament_copyright has no Jazzy wheel on PyPI, so this test stands in for it.
"""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ('curved_deposition', 'test', 'launch', 'bench', 'setup.py')
HEADER = ['# Copyright 2026 curved_deposition contributors',
          '# SPDX-License-Identifier: Apache-2.0']


def python_files() -> list:
    """All .py files under the package's source folders."""
    files = []
    for name in SOURCES:
        path = ROOT / name
        files.extend([path] if path.is_file() else sorted(path.rglob('*.py')))
    return files


def test_sources_found():
    assert len(python_files()) >= 5


def test_every_python_file_has_the_spdx_header():
    missing = [str(path.relative_to(ROOT)) for path in python_files()
               if path.read_text(encoding='utf-8').splitlines()[:2] != HEADER]
    assert not missing, 'missing the two-line SPDX header:\n' + '\n'.join(missing)
