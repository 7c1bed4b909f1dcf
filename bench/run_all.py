# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Run every benchmark script in bench/ in turn (``make bench``); each prints its own figures."""

from pathlib import Path
import subprocess
import sys

HERE = Path(__file__).resolve().parent


def main() -> int:
    """Run the bench_*.py scripts with this interpreter; return the number that failed."""
    failed = 0
    for script in sorted(HERE.glob('bench_*.py')):
        print(f'\n=== {script.name} ===', flush=True)
        failed += subprocess.call([sys.executable, str(script)]) != 0
    return failed


if __name__ == '__main__':
    sys.exit(main())
