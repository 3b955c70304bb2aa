"""``mypy --strict`` is clean on the package.

mypy runs as CI would run it: in a subprocess from the repository root, with
the settings of ``[tool.mypy]`` in pyproject.toml (strict, and its overrides),
on ``src/padlc``.  Every error is a failure; the output is shown with it.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: A guard against a hung mypy, not a time limit: a cold run takes about 15 s.
TIMEOUT = 600.0


@pytest.mark.slow
def test_mypy_strict_reports_no_errors() -> None:
    proc = subprocess.run([sys.executable, "-m", "mypy", "src/padlc"], cwd=ROOT,
                          capture_output=True, text=True, timeout=TIMEOUT, check=False)
    output = proc.stdout + proc.stderr
    if proc.returncode != 0:
        print(output)
    assert proc.returncode == 0, f"mypy exited {proc.returncode}:\n{output}"
