"""The grammars ship inside the wheel: an installed padlc works outside the checkout."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow               # builds a wheel with pip, installs it


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out),
                        str(ROOT)], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stdout + r.stderr
    (whl,) = out.glob("padlc-*.whl")
    return whl


def test_wheel_contains_the_grammars(wheel: Path) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    for g in sorted((ROOT / "grammars").glob("*.lark")):
        assert f"padlc/grammars/{g.name}" in names
        data = zipfile.ZipFile(wheel).read(f"padlc/grammars/{g.name}")
        assert data == g.read_bytes()


def test_installed_wheel_loads_grammar_outside_checkout(wheel: Path, tmp_path: Path) -> None:
    target = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target",
                        str(target), str(wheel)], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stdout + r.stderr
    story = tmp_path / "s.padl"
    story.write_text("walk, alice, 0-10, (0, 0, 0), target: (5, 0, 0).\n", encoding="utf-8")
    code = (
        "import padlc, padlc.grammar as g, sys;"
        f"assert padlc.__file__.startswith({str(target)!r}), padlc.__file__;"
        f"p = g.grammar_path('padl.lark'); assert str(p).startswith({str(target)!r}), p;"
        "from padlc.cli import main; main(['check', '-q', 's.padl'])"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(target)
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                       capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "statements (1)" in r.stdout
