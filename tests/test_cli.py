"""The command line: default command, subcommands, exit codes, outputs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from padlc import pcal
from padlc.cli import cli

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "village.padl"
EXAMPLES = sorted((ROOT / "examples").glob("*.padl"))
GOLDEN_PCAL = ROOT / "tests" / "golden" / "pcal" / "village.pcal"


def run(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(cli, list(args), catch_exceptions=False)
    return result.exit_code, result.output


def test_check_example() -> None:
    code, out = run("check", str(EXAMPLE))
    assert code == 0, out
    assert "statements (6)" in out
    assert "objects referenced (4)" in out
    assert "resolved positions" in out
    assert "units from the back face of 'houseA'" in out


def test_default_command_is_compile(tmp_path: Path) -> None:
    out_file = tmp_path / "out.pcal"
    code, out = run(str(EXAMPLE), "-o", str(out_file))
    assert code == 0, out
    doc = pcal.read(str(out_file))
    assert [s.name for s in doc.subjects] == ["alice", "bob"]
    assert doc.frame_count == 391
    out2 = tmp_path / "again.pcal"
    code, _ = run("compile", str(EXAMPLE), "-o", str(out2))
    assert code == 0, _
    assert out2.read_bytes() == out_file.read_bytes()          # deterministic


def test_default_command_with_options_first(tmp_path: Path) -> None:
    code, out = run("-o", str(tmp_path / "x.pcal"), str(EXAMPLE))
    assert code == 0, out
    assert (tmp_path / "x.pcal").is_file()


def test_compile_to_stdout_json_and_explain(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "padlc", str(EXAMPLE), "-o", "-", "--format",
                        "json", "--explain", "-q"], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert pcal.loads(r.stdout).subjects[0].name == "alice"
    assert "cand  A* moves" in r.stderr
    assert "chosen" in r.stderr


def test_seed_changes_only_ties(tmp_path: Path) -> None:
    outs = []
    for seed in (0, 0, 1):
        f = tmp_path / f"s{len(outs)}.pcal"
        code, out = run(str(EXAMPLE), "-o", str(f), "--seed", str(seed))
        assert code == 0, out
        outs.append(f.read_text(encoding="utf-8"))
    assert outs[0] == outs[1]
    assert "seed 1." in outs[2]


def test_plot_suffix_is_a_usage_error(tmp_path: Path) -> None:
    code, out = run(str(EXAMPLE), "-o", str(tmp_path / "x.pcal"), "--plot",
                    str(tmp_path / "m.jpg"))
    assert code == 2, out
    assert ".png or .svg" in out
    assert not (tmp_path / "x.pcal").exists()


@pytest.mark.parametrize("story", EXAMPLES, ids=lambda p: p.stem)
def test_every_example_compiles(story: Path, tmp_path: Path) -> None:
    """... without a warning: an example shows a story as it should be written (no walk
    too fast to animate, no typo)."""
    code, out = run(str(story), "-o", str(tmp_path / "out.pcal"))
    assert code == 0, out
    assert "error" not in out
    assert "warning" not in out


def test_mistyped_subcommand_is_a_usage_error() -> None:
    code, out = run("chek", str(EXAMPLE))
    assert code == 2, out
    assert "No such command 'chek'" in out
    assert "Did you mean 'check'?" in out


@pytest.mark.parametrize("story, words", [
    ("wave, a, 10000000, (0,0,0).\n", "1:10: error: this wave would end at frame 10000059"),
    ("walk, a, 9999990, (0,0,0), target: (300, 0, 0).\n", "error: this walk would end at"),
])
def test_planned_end_beyond_the_frame_limit_is_an_error(tmp_path: Path, story: str,
                                                        words: str) -> None:
    f = tmp_path / "s.padl"
    f.write_text(story, encoding="utf-8")
    code, out = run(str(f), "-o", str(tmp_path / "out.pcal"))
    assert code == 1, out
    assert words in out
    assert "Traceback" not in out
    assert not (tmp_path / "out.pcal").exists()


@pytest.mark.parametrize("cmd", [["compile", str(EXAMPLE), "-o", "-"], ["batch", str(EXAMPLE)]])
def test_seed_beyond_the_pcal_limit_is_a_usage_error(cmd: list[str], tmp_path: Path) -> None:
    args = cmd + (["-o", str(tmp_path)] if cmd[0] == "batch" else [])
    code, out = run(*args, "--seed", str(pcal.MAX_INT + 1))
    assert code == 2, out
    assert "--seed" in out


def test_max_detour_option(tmp_path: Path) -> None:
    """0 lets "most turns" pick among every goal-reaching candidate (the paper's
    rule); the default guard marks the long ones 'detour' in the table."""
    code, guarded = run(str(EXAMPLE), "-o", str(tmp_path / "a.pcal"), "--explain")
    assert code == 0, guarded
    assert " detour" in guarded
    code, literal = run(str(EXAMPLE), "-o", str(tmp_path / "b.pcal"), "--explain",
                        "--max-detour", "0")
    assert code == 0, literal
    assert " detour" not in literal
    assert (tmp_path / "a.pcal").read_bytes() != (tmp_path / "b.pcal").read_bytes()


@pytest.mark.parametrize("target", ["/proc/padlc-test.pcal", "/sys/padlc-test.pcal"])
def test_output_on_a_file_system_that_refuses_writes(target: str) -> None:
    """/proc and /sys refuse new files even to root, where os.access says yes."""
    if not Path(target).parent.is_dir():
        pytest.skip(f"no {Path(target).parent} here")
    code, out = run(str(EXAMPLE), "-o", target)
    assert code == 1, out
    assert f"{target}: error: cannot write" in out
    assert "Traceback" not in out


def test_write_failure_after_the_check_is_an_error(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """A disk that fills up between the early check and the write."""
    from padlc import fileio

    def full(p: Path, data: bytes) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(fileio, "_write_bytes", full)
    code, out = run(str(EXAMPLE), "-o", str(tmp_path / "out.pcal"))
    assert code == 1, out
    assert "cannot write: No space left on device" in out
    assert not list(tmp_path.iterdir())


def test_clips_synth_into_an_impossible_folder() -> None:
    code, out = run("clips", "synth", "/proc/padlc-nope/clips")
    assert code == 1, out
    assert "cannot make the folder" in out
    assert "Traceback" not in out


def test_missing_story_file() -> None:
    code, out = run("check", "nowhere.padl")
    assert code == 1, out
    assert out.strip() == "nowhere.padl: error: no such file"


def test_compile_refuses_unwritable_output_before_work(tmp_path: Path) -> None:
    code, out = run(str(EXAMPLE), "-o", str(tmp_path / "no" / "such" / "dir" / "x.pcal"))
    assert code == 1, out
    assert "does not exist" in out


def test_usage_error_exit_2() -> None:
    code, _ = run("check")
    assert code == 2, _
    code, _ = run(str(EXAMPLE))         # compile without -o
    assert code == 2, _


def test_quiet_hides_warnings(tmp_path: Path) -> None:
    story = tmp_path / "s.padl"
    story.write_text("walk, alice, 0-10, (0, 0, 0).\n", encoding="utf-8")
    code, out = run("check", str(story))
    assert code == 0, out
    assert "warning:" in out
    code, out = run("check", "-q", str(story))
    assert code == 0, out
    assert "warning:" not in out


def test_pcal_summary_and_conversion(tmp_path: Path) -> None:
    code, out = run("pcal", str(GOLDEN_PCAL))
    assert code == 0, out
    assert "2 subjects, 7 paths, 331 frames" in out
    json_file = tmp_path / "v.json"
    code, _ = run("pcal", str(GOLDEN_PCAL), "-o", str(json_file), "--format", "json")
    assert code == 0, _
    back = tmp_path / "back.pcal"
    code, _ = run("pcal", str(json_file), "-o", str(back))
    assert code == 0, _
    assert back.read_text(encoding="utf-8") == GOLDEN_PCAL.read_text(encoding="utf-8")
    assert pcal.read(str(json_file)) == pcal.read(str(GOLDEN_PCAL))
    # no temporary files left behind
    assert sorted(p.name for p in tmp_path.iterdir()) == ["back.pcal", "v.json"]


def test_python_dash_m_and_console_script() -> None:
    env = {**os.environ, "PYTHONIOENCODING": "utf-8"}
    r = subprocess.run([sys.executable, "-m", "padlc", "check", str(EXAMPLE)],
                       capture_output=True, text=True, env=env, check=False)
    assert r.returncode == 0, r.stderr
    assert "statements (6)" in r.stdout
    r = subprocess.run([sys.executable, "-m", "padlc", "--version"], capture_output=True,
                       text=True, check=False)
    assert r.returncode == 0
    assert r.stdout.startswith("padlc, version ")


def test_errors_go_to_stderr_without_traceback() -> None:
    bad = ROOT / "tests" / "golden" / "invalid" / "many_errors.padl"
    r = subprocess.run([sys.executable, "-m", "padlc", "check", str(bad)],
                       capture_output=True, text=True, check=False)
    assert r.returncode == 1
    assert r.stdout == ""
    assert "Traceback" not in r.stderr
    assert "6 errors" in r.stderr


@pytest.mark.parametrize("fmt", ["pcal", "json"])
def test_write_to_stdout(fmt: str) -> None:
    code, out = run("pcal", str(GOLDEN_PCAL), "-o", "-", "--format", fmt)
    assert code == 0, out
    assert pcal.loads(out) == pcal.read(str(GOLDEN_PCAL))


def test_main_job_with_the_builtin_library(tmp_path: Path) -> None:
    """The README's main job: compile, render with the built-in library, preview."""
    pcal_file = tmp_path / "village.pcal"
    code, out = run(str(EXAMPLE), "-o", str(pcal_file), "-q")
    assert code == 0, out
    code, out = run("render", str(pcal_file), "-o", str(tmp_path / "village") + "/", "-q")
    assert code == 0, out
    bvhs = sorted((tmp_path / "village").glob("*.bvh"))
    assert [b.stem for b in bvhs] == ["alice", "bob"]
    code, out = run("preview", *map(str, bvhs), "--pcal", str(pcal_file), "-o",
                    str(tmp_path / "village.png"), "--view", "top")
    assert code == 0, out
    assert (tmp_path / "village.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code, out = run("preview", str(bvhs[0]), "-o", str(tmp_path / "x.jpg"))
    assert code == 2, out


def test_clips_synth_writes_a_database(tmp_path: Path) -> None:
    code, out = run("clips", "synth", str(tmp_path / "lib"), "--height", "170", "--fps", "30")
    assert code == 0, out
    from padlc.motion.database import load_database
    db = load_database(tmp_path / "lib", cache=False)
    assert {"walk", "run", "idle", "wave", "jump", "sit", "turn_left"} <= set(db.actions())
    assert abs(db.height - 170) < 0.01 * 170     # measured from the idle clip: breathing, floor


def test_render_a_subject_without_paths(tmp_path: Path) -> None:
    doc = tmp_path / "d.pcal"
    doc.write_text("pcal 1.\nfps 30.\nsubject 1 a: human, height 30, width 4, arm 10.\n"
                   "subject 2 b: human, height 30, width 4, arm 10.\n"
                   "path 1: (0, 0, 0), (30, 0, 0), 0, 40, walk.\n", encoding="utf-8")
    code, out = run("render", str(doc), "-o", str(tmp_path / "out") + "/")
    assert code == 0, out
    assert "'b' has no paths; it stands at the origin" in out
    from padlc.motion.bvh import read_bvh
    m = read_bvh(str(tmp_path / "out" / "b.bvh"))
    assert m.frames == 41


def test_render_refuses_an_animation_beyond_the_bvh_frame_limit(tmp_path: Path) -> None:
    doc = tmp_path / "long.pcal"
    doc.write_text("pcal 1.\nfps 30.\nsubject 1 a: human, height 30, width 4, arm 10.\n"
                   "path 1: (0, 0, 0), (10, 0, 0), 0, 10000000, walk.\n", encoding="utf-8")
    code, out = run("render", str(doc), "-o", str(tmp_path / "long.bvh"))
    assert code == 1, out
    assert "10000001 frames" in out
    assert "at most 2000000" in out
    assert not (tmp_path / "long.bvh").exists()


def test_pcal_names_its_story_relative_to_itself(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    src = tmp_path / "src"
    src.mkdir()
    story = src / "village.padl"
    story.write_text(EXAMPLE.read_text(encoding="utf-8").replace(
        'scene "village.glb"', f'scene "{EXAMPLE.parent / "village.glb"}"'), encoding="utf-8")
    out = tmp_path / "out"
    out.mkdir()
    monkeypatch.chdir(src)
    code, _ = run("village.padl", "-o", str(out / "v.pcal"))
    assert code == 0, _
    assert pcal.read(str(out / "v.pcal")).story == "../src/village.padl"
    code, _ = run("render", str(out / "v.pcal"), "-o", str(out) + "/")
    assert code == 0, _
    bvh = str(out / "alice.bvh")
    monkeypatch.chdir(tmp_path)                 # found from anywhere: it is relative to the PCAL
    code, text = run("stats", bvh, "--pcal", str(out / "v.pcal"))
    assert code == 0, text
    assert "warning: the story" not in text
    moved = tmp_path / "a" / "b"                # a PCAL moved away from its story warns
    moved.mkdir(parents=True)
    (moved / "v.pcal").write_text((out / "v.pcal").read_text(encoding="utf-8"), encoding="utf-8")
    code, text = run("stats", bvh, "--pcal", str(moved / "v.pcal"))
    assert code == 0, text
    assert "warning: the story it names, '../src/village.padl'" in text


def test_older_pcal_story_relative_to_the_compile_folder_still_found(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(EXAMPLE.parent)
    pcal_file = tmp_path / "v.pcal"
    code, _ = run("village.padl", "-o", str(pcal_file))
    assert code == 0, _
    text = pcal_file.read_text(encoding="utf-8")
    old = "\n".join(line for line in text.splitlines() if not line.startswith(("story",
                                                                              "options")))
    old = old.replace("seed 0.", 'story "village.padl".\nseed 0.')
    (tmp_path / "old.pcal").write_text(old + "\n", encoding="utf-8")
    code, _ = run("render", str(tmp_path / "old.pcal"), "-o", str(tmp_path) + "/")
    assert code == 0, _
    code, out = run("stats", str(tmp_path / "alice.bvh"), "--pcal", str(tmp_path / "old.pcal"))
    assert code == 0                            # run from where it was compiled: found
    assert "warning: the story" not in out


def test_decomposed_accents_are_the_same_name(tmp_path: Path) -> None:
    story = tmp_path / "nfc.padl"
    story.write_bytes("character caf\u00e9: human.\nwalk, cafe\u0301, 0-10, (0,0,0).\n"
                      .encode("utf-8"))
    code, out = run("check", str(story))
    assert code == 0, out
    assert "not declared" not in out, out


def test_batch_bvh_db_without_render_is_a_usage_error(tmp_path: Path) -> None:
    code, out = run("batch", str(EXAMPLE), "-o", str(tmp_path / "out"), "--bvh-db", str(tmp_path))
    assert code == 2, out
    assert "--bvh-db is for rendering" in out


def test_check_reports_a_scene_typo_with_its_hint(tmp_path: Path) -> None:
    """An unknown key in the TOML scene stops the check, with the scene's line and hint."""
    (tmp_path / "s.toml").write_text('[[object]]\nname = "well"\nsize = [2, 2, 2]\nyaww = 45\n',
                                     encoding="utf-8")
    story = tmp_path / "s.padl"
    story.write_text('scene "s.toml".\nwave, a, 0-30, on_left_of(well).\n', encoding="utf-8")
    code, out = run("check", str(story))
    assert code == 1, out
    assert "error: cannot read scene 's.toml'" in out
    assert "s.toml:4:1: object 'well': unknown key 'yaww'; did you mean 'yaw'?" in out


def test_scene_lists_objects_as_a_table_and_as_json() -> None:
    code, out = run("scene", str(EXAMPLE.parent / "village.glb"))
    assert code == 0, out
    line = next(ln for ln in out.splitlines() if ln.startswith("houseA "))
    assert "obstacle" in line
    assert "32, 28, 24" in line
    code, out = run("scene", str(EXAMPLE.parent / "village.glb"), "--format", "json")
    assert code == 0, out
    data = json.loads(out)
    names = [o["name"] for o in data["objects"]]
    assert "houseA" in names
    assert "ground" in names
    assert {o["kind"] for o in data["objects"]} == {"terrain", "obstacle"}


def test_scene_of_a_missing_file_is_an_error(tmp_path: Path) -> None:
    code, out = run("scene", str(tmp_path / "none.glb"))
    assert code == 1
    assert "none.glb" in out
    assert "Traceback" not in out


def test_timing_option_is_recorded_and_chooses_the_timing(tmp_path: Path) -> None:
    """--timing even is the paper's constant speed (no ramps, no wait), recorded in
    the PCAL's options; the default, natural, waits standing after an early arrival."""
    story = tmp_path / "s.padl"
    story.write_text(f'scene "{ROOT / "examples" / "square.toml"}".\nfps 30.\n'
                     "character alice: human, height 30, width 4, arm 10.\n"
                     "walk, alice, 0-299, (60, 0, 32), target: (90, 0, 40).\n", encoding="utf-8")
    runner = CliRunner()
    for timing, out in (("even", tmp_path / "even.pcal"), (None, tmp_path / "natural.pcal")):
        args = [str(story), "-o", str(out), "-q"] + (["--timing", timing] if timing else [])
        r = runner.invoke(cli, args, catch_exceptions=False)
        assert r.exit_code == 0, r.output
    even, natural = pcal.read(str(tmp_path / "even.pcal")), pcal.read(str(tmp_path / "natural.pcal"))
    assert dict(even.options)["timing"] == "even"
    assert "timing" not in dict(natural.options)          # the default is not written
    assert {p.action for p in even.paths} == {"walk"}
    assert natural.paths[-1].action == "stand" and natural.paths[-1].end_frame == 299
    r = runner.invoke(cli, [str(story), "-o", str(tmp_path / "x.pcal"), "--timing", "slow"])
    assert r.exit_code == 2
