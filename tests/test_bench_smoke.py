"""Each benchmark script in bench/ runs end to end at a tiny size.

Not a measurement: the point is that the scripts keep working as padlc
changes (they import its internals).  Each runs in a subprocess from the
repository root, as bench/README.md says, with a timeout; it must exit 0,
print its table and write its ``--json`` results.  About 20 s in all.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from padlc.motion.library import write_library

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 120.0


def _frontend(tmp: Path) -> list[str]:
    return ["--statements", "50", "--repeats", "1", "--no-memory"]


def _planner(tmp: Path) -> list[str]:
    return ["--tiny", "--min-time", "0", "--budget", "1"]


def _render(tmp: Path) -> list[str]:
    clips = tmp / "clips"                       # the built-in library: no CMU clips needed
    write_library(clips, 30.0, 30.0)
    return ["--clips", str(clips), "--sizes", "8", "--repeats", "1", "--budget", "0",
            "--loop-max", "8"]


def _batch(tmp: Path) -> list[str]:
    return ["--stories", "4"]


def _city(tmp: Path) -> list[str]:
    return ["--tiny"]


def _export(tmp: Path) -> list[str]:
    return ["--tiny"]


def _fuzz(tmp: Path) -> list[str]:
    return ["--examples", "30", "--seconds", "0", "--minimise-calls", "0",
            "--atheris-seconds", "0", "--findings", str(tmp / "findings"),
            "--cmu", str(tmp / "no-cmu")]


#: script -> (its tiny-size arguments, the header of the table it prints)
SCRIPTS = {
    "frontend.py": (_frontend, r"^what\s+median ms\s+min ms"),
    "planner.py": (_planner, r"^workload\s+contestant\s+setup ms"),
    "render.py": (_render, r"^\s+N\s+frames\s+cold load"),
    "batch.py": (_batch, r"^mode\s+seconds\s+stories/min"),
    "fuzz.py": (_fuzz, r"^reader\s+inputs\s+ok"),
    "city.py": (_city, r"^\s*size\s+objects\s+cover"),
    "export.py": (_export, r"^format\s+median ms\s+min ms"),
    "mapf.py": (lambda tmp: ["--tiny"], r"^map\s+agents\s+solver"),
    "quality.py": (lambda tmp: ["--tiny"], r"^story\s+subject\s+pos"),
}


def test_every_script_is_smoke_tested() -> None:
    scripts = {p.name for p in (ROOT / "bench").glob("*.py")}
    # city_peer.py is the peer city.py runs, fuzz_attacks.py the attack families fuzz.py
    # runs; the others have smoke tests of their own
    assert scripts - {"city_peer.py", "fuzz_attacks.py", "clipdb.py",
                      "scene_load.py"} == set(SCRIPTS)


@pytest.mark.slow
@pytest.mark.parametrize("script", sorted(SCRIPTS))
def test_bench_script_runs_at_a_tiny_size(script: str, tmp_path: Path) -> None:
    make_args, header = SCRIPTS[script]
    out_json = tmp_path / "results.json"
    cmd = [sys.executable, str(ROOT / "bench" / script), *make_args(tmp_path),
           "--json", str(out_json)]
    env = dict(os.environ, PADLC_CACHE=str(tmp_path / "cache"), TMPDIR=str(tmp_path))
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=TIMEOUT, check=False)
    said = f"$ {' '.join(cmd)}\n{r.stdout}\n{r.stderr}"
    assert r.returncode == 0, said
    lines = r.stdout.splitlines()
    at = [i for i, ln in enumerate(lines) if re.match(header, ln)]
    assert at, f"no table header /{header}/ in the output:\n{said}"
    assert re.fullmatch(r"-{20,}", lines[at[0] + 1]), said     # the rule under the header
    assert lines[at[0] + 2].strip(), said                          # and a first row
    assert "Traceback" not in r.stderr, said
    assert isinstance(json.loads(out_json.read_text(encoding="utf-8")), dict)


@pytest.mark.slow
@pytest.mark.skipif(not (ROOT.parent / "shared" / "mocap" / "cmu").is_dir(),
                    reason="bench/clipdb.py builds its databases from the shared CMU clips")
def test_clipdb_bench_runs_tiny(tmp_path: Path) -> None:
    """bench/clipdb.py --tiny: 20 clips of one skeleton and of 4 performers, both loaded
    (a refused mixed database would be a REFUSED row of the table, not a crash)."""
    out_json = tmp_path / "results.json"
    cmd = [sys.executable, str(ROOT / "bench" / "clipdb.py"), "--tiny", "--json", str(out_json)]
    env = dict(os.environ, PADLC_CACHE=str(tmp_path / "cache"), TMPDIR=str(tmp_path))
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=TIMEOUT, check=False)
    said = f"$ {' '.join(cmd)}\n{r.stdout}\n{r.stderr}"
    assert r.returncode == 0, said
    lines = r.stdout.splitlines()
    at = [i for i, ln in enumerate(lines) if re.match(r"^mode\s+clips\s+performers", ln)]
    assert at, f"no table header in the output:\n{said}"
    assert re.fullmatch(r"-{20,}", lines[at[0] + 1]), said
    rows = lines[at[0] + 2:at[0] + 6]
    assert [ln.split()[0] for ln in rows] == ["single", "single", "mixed", "mixed"], said
    assert all(" ok, 20 clips" in ln for ln in rows), said     # mixed performers load
    assert "ok, 20 clips" in rows[0] and "PROBLEM" not in r.stdout, said
    assert "Traceback" not in r.stderr, said
    res = json.loads(out_json.read_text(encoding="utf-8"))
    assert set(res["modes"]) == {"single", "mixed"} and res["n"] == 20


@pytest.mark.slow
def test_scene_load_bench_runs_tiny(tmp_path: Path) -> None:
    """bench/scene_load.py --tiny: the 1k-triangle scene once, padlc cold and warm and
    trimesh's voxelisation, each in a fresh process; a warm run must not import trimesh."""
    out_json = tmp_path / "results.json"
    cmd = [sys.executable, str(ROOT / "bench" / "scene_load.py"), "--tiny",
           "--json", str(out_json)]
    env = dict(os.environ, PADLC_CACHE=str(tmp_path / "cache"), TMPDIR=str(tmp_path))
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=TIMEOUT, check=False)
    said = f"$ {' '.join(cmd)}\n{r.stdout}\n{r.stderr}"
    assert r.returncode == 0, said
    lines = r.stdout.splitlines()
    at = [i for i, ln in enumerate(lines) if re.match(r"^triangles\s+cells\s+mode", ln)]
    assert at, f"no table header in the output:\n{said}"
    assert re.fullmatch(r"-{20,}", lines[at[0] + 1]), said
    rows = lines[at[0] + 2:at[0] + 5]
    assert [" ".join(ln.split()[2:4]) for ln in rows] == [
        "padlc cold", "padlc warm", "trimesh voxels"], said
    assert "PROBLEM" not in r.stdout and "Traceback" not in r.stderr, said
    res = json.loads(out_json.read_text(encoding="utf-8"))
    (row,) = res["rows"]
    assert row["triangles"] > 900 and 0.0 < row["free"] < 1.0
    assert not any(run["trimesh_imported"] for run in row["runs"]["padlc warm"])
