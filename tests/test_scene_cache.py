"""The scene cache (``padlc/scene/cache.py``): a warm load equals a cold one, needs no
trimesh, and a damaged, stale or disabled cache changes nothing but speed."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from padlc.cli import cli
from padlc.config import DEFAULT, Config, SceneConfig
from padlc.scene.load import load_scene

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv("PADLC_CACHE", str(folder))
    monkeypatch.delenv("PADLC_NO_CACHE", raising=False)
    return folder / "padlc" / "scenes"


def _same_objects(a, b) -> None:   # noqa: ANN001
    assert a.names == b.names
    for x, y in zip(a.objects, b.objects, strict=True):
        assert x == y                    # every field but the triangles
        if x.triangles is None:
            assert y.triangles is None
        else:
            assert np.array_equal(x.triangles, y.triangles)
            assert not y.triangles.flags.writeable


@pytest.mark.parametrize("name", ["village.glb", "courtyard.glb"])
def test_warm_load_equals_cold_load(name: str, cache: Path) -> None:
    cold = load_scene(EXAMPLES / name)
    assert len(list(cache.glob("*.scene"))) == 1
    warm = load_scene(EXAMPLES / name)
    _same_objects(cold, warm)


def test_compile_output_is_the_same_cold_warm_and_uncached(tmp_path: Path, cache: Path,
                                                           monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    monkeypatch.chdir(EXAMPLES)
    runner = CliRunner()
    outs = []
    for run in ("cold", "warm", "off"):
        if run == "off":
            monkeypatch.setenv("PADLC_NO_CACHE", "1")
        out = tmp_path / f"{run}.pcal"
        r = runner.invoke(cli, ["village.padl", "-o", str(out), "--explain"])
        assert r.exit_code == 0, r.output
        outs.append((out.read_bytes(), r.output))
    assert outs[0] == outs[1] == outs[2]
    assert len(list(cache.glob("*.scene"))) == 1


@pytest.mark.slow
def test_warm_compile_does_not_import_trimesh(tmp_path: Path, cache: Path) -> None:
    code = ("import sys; from padlc.cli import cli\n"
            "try: cli(['village.padl', '-o', sys.argv[1]])\n"
            "except SystemExit as e: assert not e.code, e.code\n"
            "print('trimesh' in sys.modules)")
    env = dict(os.environ)
    runs = [subprocess.run([sys.executable, "-c", code, str(tmp_path / f"{i}.pcal")],
                           cwd=EXAMPLES, env=env, capture_output=True, text=True, check=True)
            for i in range(2)]
    assert [r.stdout.split()[-1] for r in runs] == ["True", "False"]
    assert (tmp_path / "0.pcal").read_bytes() == (tmp_path / "1.pcal").read_bytes()


def test_damaged_entry_is_rebuilt(cache: Path) -> None:
    cold = load_scene(EXAMPLES / "village.glb")
    (entry,) = cache.glob("*.scene")
    entry.write_bytes(b"PK\x03\x04 not a zip at all")
    _same_objects(cold, load_scene(EXAMPLES / "village.glb"))
    _same_objects(cold, load_scene(EXAMPLES / "village.glb"))   # and stored again


def test_key_covers_content_name_and_options(tmp_path: Path, cache: Path) -> None:
    scene = tmp_path / "v.glb"
    scene.write_bytes((EXAMPLES / "village.glb").read_bytes())
    load_scene(scene)
    load_scene(scene, display="other name")
    z_up = Config(scene=SceneConfig(up="z"))
    turned = load_scene(scene, config=z_up)
    assert len(list(cache.glob("*.scene"))) == 3
    assert turned.objects != load_scene(scene).objects
    scene.write_bytes((EXAMPLES / "courtyard.glb").read_bytes())    # same name, new content
    assert load_scene(scene).names == load_scene(EXAMPLES / "courtyard.glb").names
    assert load_scene(scene, display="v.glb").objects[0].origin.startswith("v.glb ")


def test_disabled_or_unwritable_cache_writes_nothing(tmp_path: Path, cache: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PADLC_NO_CACHE", "1")
    load_scene(EXAMPLES / "village.glb")
    assert not cache.exists()
    monkeypatch.delenv("PADLC_NO_CACHE")
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache folder would be")
    monkeypatch.setenv("PADLC_CACHE", str(blocker))
    assert load_scene(EXAMPLES / "village.glb").names == load_scene(
        EXAMPLES / "village.glb", config=DEFAULT).names


def test_scene_error_is_not_cached(tmp_path: Path, cache: Path) -> None:
    from padlc.errors import SceneError

    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"glTF\x02\x00\x00\x00 truncated")
    for _ in range(2):
        with pytest.raises(SceneError):
            load_scene(bad)
    assert not list(cache.glob("*.scene"))


def test_gltf_key_covers_its_external_buffer(tmp_path: Path, cache: Path) -> None:
    """A .gltf keeps its geometry in a separate .bin: changing only that file must
    not read the old entry."""
    import trimesh

    def scene(size: float) -> trimesh.Scene:
        s = trimesh.Scene()
        s.add_geometry(trimesh.creation.box(extents=(size, size, size)), node_name="crate",
                       geom_name="crate")
        return s

    files = scene(2.0).export(file_type="gltf")        # model.gltf and its buffer .bin
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    first = load_scene(tmp_path / "model.gltf")
    bigger = scene(6.0).export(file_type="gltf")
    assert bigger.keys() == files.keys()
    for name, data in bigger.items():
        if name.endswith(".bin"):                       # the JSON stays as it was
            (tmp_path / name).write_bytes(data)
    second = load_scene(tmp_path / "model.gltf")
    assert second.object("crate").footprint != first.object("crate").footprint
