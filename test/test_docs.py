# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""The README and docs/: links that resolve, a quickstart that stays short, examples that run."""

import json
from pathlib import Path
import re
import shlex
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md'))]
LINK = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)\)')
FENCE = re.compile(r'```(\w*)\n(.*?)```', re.S)


def slug(heading: str) -> str:
    """Return GitHub's anchor for a heading: lower case, punctuation dropped, spaces to dashes."""
    return re.sub(r'[^\w\- ]', '', heading.strip().lower()).replace(' ', '-')


def anchors(page: Path) -> set:
    """Return the anchors of a Markdown page's headings."""
    return {slug(line.lstrip('#')) for line in page.read_text(encoding='utf-8').splitlines()
            if line.startswith('#')}


@pytest.mark.parametrize('page', PAGES, ids=lambda p: p.name)
def test_every_relative_link_resolves(page):
    broken = []
    for target in LINK.findall(page.read_text(encoding='utf-8')):
        if re.match(r'[a-z]+://', target):
            continue
        path, _, anchor = target.partition('#')
        file = (page.parent / path).resolve() if path else page
        if not file.exists() or (anchor and file.suffix == '.md' and anchor not in anchors(file)):
            broken.append(target)
    assert broken == [], f'{page.name}: broken links {broken}'


def test_the_readme_is_a_quickstart_with_a_picture():
    text = (ROOT / 'README.md').read_text(encoding='utf-8')
    assert len(text.splitlines()) <= 200
    assert re.search(r'!\[[^\]]+\]\(docs/images/\S+\.png\)', text)
    assert 'make demo' in text and 'make test' in text


def readme_blocks(language: str) -> list:
    """Return the README's fenced code blocks in one language."""
    text = (ROOT / 'README.md').read_text(encoding='utf-8')
    return [body for lang, body in FENCE.findall(text) if lang == language]


def test_the_readme_cli_example_runs(tmp_path):
    """The README's `curved-deposition` lines, run as written but writing under tmp_path."""
    scripts = Path(sys.executable).parent
    lines = [line for block in readme_blocks('bash') for line in block.splitlines()
             if line.startswith('.venv/bin/curved-deposition ')]
    assert any(' plan ' in line and '--robot' in line for line in lines)
    for line in lines:
        args = shlex.split(line.replace(' out/', f' {tmp_path}/'))
        args[0] = str(scripts / 'curved-deposition')
        done = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, f'{line}\n{done.stderr[-2000:]}'
    summary = json.loads((tmp_path / 'star' / 'summary.json').read_text())
    assert summary['travel_moves'] == 0 and 'robot' in summary
    assert (tmp_path / 'star' / 'star.gcode').stat().st_size > 0


def test_the_readme_python_example_runs():
    blocks = readme_blocks('python')
    assert blocks
    for block in blocks:
        done = subprocess.run([sys.executable, '-c', block], cwd=ROOT, capture_output=True,
                              text=True, timeout=300)
        assert done.returncode == 0, done.stderr[-2000:]
        ratio, travel = done.stdout.split()
        assert abs(float(ratio) - 1.0) < 0.05 and travel == '0'


def test_the_readme_shows_the_tested_workspace_commands():
    """The README's workspace block is the one test_ros_workspace.py runs from docs/ros.md."""
    docs = (ROOT / 'docs' / 'ros.md').read_text(encoding='utf-8')
    tested = docs.split('## In a Jazzy workspace', 1)[1].split('```bash')[1].split('```', 1)[0]
    assert tested.startswith('\ncd ~/ws') and tested.strip() in readme_blocks('bash')[-2]
