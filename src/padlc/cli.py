"""The ``padlc`` command.  No logic of its own: it calls the stages.

``padlc STORY.padl -o OUT.pcal`` is the default command (compile); the
subcommands are listed by ``padlc --help``.  User errors print as
``file:line:col: error: ...`` with exit status 1; usage errors exit 2 (click).
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from . import pcal as pcal_format
from .config import DEFAULT, Config
from .errors import Diagnostic, PadlcError
from .fileio import check_distinct, check_writable, input_files, make_folder, write_text
from .padl import read_story
from .padl.describe import describe
from .pcal import options as pcal_options
from .version import padlc_version

GLTF_SUFFIXES = (".glb", ".gltf")                  # padlc.export.GLTF_SUFFIXES
USD_SUFFIXES = (".usda", ".usdc", ".usd")           # padlc.export.USD_SUFFIXES

if TYPE_CHECKING:
    from .padl.story import Story
    from .pipeline import Planned
    from .scene.model import Scene

F = TypeVar("F", bound=Callable[..., Any])
_STORY_SUFFIXES = (".padl",)


CLIP_AXES = ("y", "z", "x", "-y", "-z", "-x")     # padlc.motion.retarget.AXES


def _looks_like_story(arg: str) -> bool:
    return arg.endswith(_STORY_SUFFIXES) or arg == "-" or os.sep in arg or Path(arg).is_file()


class DefaultGroup(click.Group):
    """A group whose default command (compile) runs when the first argument is a
    story file, while a mistyped subcommand still gets click's "No such command
    ... Did you mean"."""

    default_command = "compile"

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        if args and args[0] not in self.commands and args[0] not in ("--help", "--version"):
            first = args[0]
            if _looks_like_story(first) or (first.startswith("-") and
                                            any(_looks_like_story(a) for a in args)):
                args = [self.default_command, *args]
        return super().parse_args(ctx, args)


class FiniteRange(click.FloatRange):
    """A ``FloatRange`` that refuses ``nan`` and ``inf`` (click's lets NaN through:
    every comparison with it is false)."""

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> Any:
        import math

        rv = super().convert(value, param, ctx)
        if isinstance(rv, float) and not math.isfinite(rv):
            self.fail(f"{value!r} is not a finite number.", param, ctx)
        return rv


def _print_warnings(diags: Sequence[Diagnostic], quiet: bool) -> None:
    if quiet:
        return
    for d in diags:
        if d.severity == "warning":
            click.echo(d.render(), err=True)


def user_errors(fn: F) -> F:
    """Print padlc's own errors cleanly (exit 1); never show a traceback for them."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except PadlcError as exc:
            if kwargs.get("quiet"):         # -q: the errors only, not the warnings beside them
                errors = [d for d in exc.diagnostics if d.severity == "error"]
                click.echo(PadlcError(errors or exc.diagnostics).render(), err=True)
            else:
                click.echo(exc.render(), err=True)
            sys.exit(1)
        except KeyboardInterrupt:
            click.echo("padlc: interrupted", err=True)
            sys.exit(130)
        except BrokenPipeError:
            # the reader of '-o -' went away (e.g. '| head'); not an error of ours
            sys.stderr.close()
            sys.exit(1)

    return wrapper  # type: ignore[return-value]


@click.group(cls=DefaultGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(padlc_version(), prog_name="padlc")
def cli() -> None:
    """padlc: compile a story's path description (PADL) into planned,
    collision-free paths (PCAL) and character animation (BVH).

    \b
    padlc STORY.padl -o OUT.pcal     plan the story (same as 'padlc compile')
    padlc check STORY.padl           show what the story says, without planning
    padlc render OUT.pcal --bvh-db DIR   synthesise one BVH animation per subject
    padlc stats OUT.bvh --pcal OUT.pcal  measure an animation against its paths
    padlc preview OUT.bvh -o OUT.gif     a stick-figure picture of the animation
    padlc why OUT.bvh FRAME          which statement, PCAL path and clip made a frame
    padlc pcal FILE.pcal             validate a PCAL file, convert it to JSON
    """


story_arg = click.argument("story", type=click.Path(dir_okay=False, path_type=str))
quiet_opt = click.option("-q", "--quiet", is_flag=True, help="Do not print warnings.")


def scene_options(fn: F) -> F:
    """Options that change how the scene is read and rasterised."""
    fn = click.option("--cell", type=FiniteRange(min=pcal_options.MIN_CELL,
                                                 max=pcal_options.MAX_CELL), default=None,
                      help="Grid cell size in scene units (default 1, as in the paper, or half "
                      "the narrowest character's width where that is finer).")(fn)
    fn = click.option("--up", type=click.Choice(["y", "z"]), default=None,
                      help="Up axis of mesh scenes (glTF is y; default y).")(fn)
    fn = click.option("--footprints", type=click.Choice(["surface", "hull"]), default=None,
                      help="Mesh scenes: 'surface' (default) finds where a character can walk "
                      "from the triangles (rooms, doors, headroom, steps); 'hull' blocks each "
                      "object's convex footprint.")(fn)
    fn = click.option("--ground-plane", type=click.Choice(["auto", "always", "never"]),
                      default=None,
                      help="Mesh scenes without terrain: lay a ground plane at the scene's "
                      "foot.  'auto' (default): unless the story's positions all stand on "
                      "the scene's own floors (a level, a room: nothing outside is floor).")(fn)
    fn = click.option("--terrain-pattern", "terrain", multiple=True, metavar="GLOB",
                      help="Names of walkable terrain objects in mesh scenes (repeatable; "
                      "default ground*, terrain*, floor*).")(fn)
    return fn


def _config(cell: float | None, up: str | None, terrain: tuple[str, ...],
            candidates: int | None = None, octile: bool = False,
            max_detour: float | None = None, correction: str | None = None,
            footprints: str | None = None, timing: str | None = None,
            crowd: str | None = None, ground_plane: str | None = None) -> Config:
    cfg = DEFAULT
    plan = cfg.plan
    if crowd is not None:
        plan = replace(plan, crowd=crowd)
    if timing is not None:
        plan = replace(plan, timing=timing)
    if cell is not None:
        plan = replace(plan, cell=cell)
    if candidates is not None:
        plan = replace(plan, candidates=candidates)
    if octile:
        plan = replace(plan, connectivity=8)
    if max_detour is not None:
        plan = replace(plan, max_detour=max_detour)
    if correction is not None:
        plan = replace(plan, correction=correction)
    scene = cfg.scene
    if up is not None:
        scene = replace(scene, up=up)
    if terrain:
        scene = replace(scene, terrain_patterns=tuple(terrain))
    if footprints is not None:
        scene = replace(scene, footprints=footprints)
    if ground_plane is not None:
        scene = replace(scene, ground_plane=ground_plane)
    return replace(cfg, plan=plan, scene=scene)


@cli.command("compile")
@story_arg
@click.option("-o", "--output", required=True, metavar="OUT",
              help="Where to write the PCAL file ('-' for standard output).")
@click.option("--format", "fmt", type=click.Choice(["pcal", "json"]), default="pcal",
              show_default=True, help="Output format.")
@click.option("--seed", type=click.IntRange(min=0, max=pcal_format.MAX_INT), default=0,
              show_default=True,
              help="Seed of the planner's tie-breaking between equal candidates.")
@click.option("--candidates", "-n", type=click.IntRange(min=1, max=64), default=None,
              help="Candidate paths per statement (multi-path A*; default 3).")
@click.option("--octile", is_flag=True, help="8-connected search with diagonal moves.")
@click.option("--max-detour", type=FiniteRange(min=0), default=None, metavar="X",
              help="Choose only among goal-reaching candidates at most X times as long as "
              "the shortest (default 1.5; 0: the paper's rule, all of them).")
@click.option("--correction", type=click.Choice(["clearance", "paper"]), default=None,
              help="Path correction: 'clearance' (default: a search that keeps its distance "
              "from walls, the rotation pose needed only where the path turns) or 'paper' "
              "(Algorithm 3 literally, over a shortest path).")
@click.option("--timing", type=click.Choice(["natural", "even"]), default=None,
              help="Timing along the paths: 'natural' (default: ramps from rest and to a "
              "stop, natural speeds, rounded corners, an early arrival waits) or 'even' (the "
              "paper's constant speed over the whole window).")
@click.option("--crowd", type=click.Choice(["spacetime", "off"]), default=None,
              help="Subjects and each other: 'spacetime' (default: every subject keeps clear "
              "of every other at every frame, by waiting, changing speed or a detour inside "
              "its statement's frames) or 'off' (each subject planned alone, as the paper).")
@click.option("--speeds-from", "speeds_from", default=None, metavar="DIR",
              help="Set the walk and run speed ranges from a clip database's own clips "
              "(what they cover played at 0.8-1.25x; DIR, or 'builtin' for the built-in "
              "library), instead of the defaults; recorded in the PCAL.")
@click.option("--explain", is_flag=True, help="Print the candidate table of each statement "
              "and the conflicts between subjects and how each was resolved.")
@click.option("--plot", type=click.Path(dir_okay=False), default=None, metavar="MAP",
              help="Draw the plan to MAP (.png or .svg): see --plot-view.")
@click.option("--plot-view", type=click.Choice(["map", "spacetime"]), default="map",
              show_default=True,
              help="What --plot draws: 'map' (the grid, candidates and chosen paths) or "
              "'spacetime' (paths coloured by frame, waits, the closest approach, and distance "
              "along each path against frame).")
@click.option("--plot-subject", "plot_subjects", multiple=True, metavar="NAME",
              help="With --plot-view spacetime: draw only this subject (repeat for more; "
              "default: every subject).")
@scene_options
@quiet_opt
@user_errors
def compile_cmd(story: str, output: str, fmt: str, seed: int, candidates: int | None,
                octile: bool, max_detour: float | None, correction: str | None,
                timing: str | None, crowd: str | None, speeds_from: str | None,
                explain: bool, plot: str | None,
                plot_view: str, plot_subjects: tuple[str, ...], cell: float | None,
                up: str | None, footprints: str | None, ground_plane: str | None,
                terrain: tuple[str, ...], quiet: bool) -> None:
    """Plan STORY and write its paths as PCAL."""
    if plot is not None and Path(plot).suffix.lower() not in (".png", ".svg"):
        raise click.BadParameter("the map must be a .png or .svg file", param_hint="--plot")
    if plot is None and (plot_view != "map" or plot_subjects):
        raise click.UsageError("--plot-view and --plot-subject need --plot FILE")
    if plot_subjects and plot_view != "spacetime":
        raise click.BadParameter("--plot-subject is for --plot-view spacetime",
                                 param_hint="--plot-subject")
    check_writable(output)
    if plot is not None:
        check_writable(plot)
    outputs = [("output", output), ("map", plot)]
    check_distinct(outputs, input_files(story))
    from . import pipeline
    from .batch.jobs import scene_inputs

    config = _config(cell, up, terrain, candidates, octile, max_detour, correction, footprints,
                     timing, crowd, ground_plane)
    speed_notes: tuple[str, ...] = ()
    if speeds_from is not None:
        if speeds_from != "builtin" and not Path(speeds_from).is_dir():
            raise click.BadParameter(f"'{speeds_from}' is not a folder of clips (or 'builtin')",
                                     param_hint="--speeds-from")
        config, speed_notes = pipeline.speeds_from_clips(
            config, None if speeds_from == "builtin" else speeds_from)
    checked = pipeline.read_story(story, config)
    _check_plot_subjects(plot_subjects, checked)
    scene_files = scene_inputs(checked.scene)                  # the scene and what it names
    check_distinct(outputs, [("story", story), *(("scene" if k == 0 else "scene's file", f)
                                                 for k, f in enumerate(scene_files))])
    _print_warnings(checked.warnings, quiet)
    plan = pipeline.compile_story(checked, config, seed)
    _print_warnings(plan.warnings[len(checked.warnings):], quiet)
    pipeline.write_plan(plan, output, fmt)  # type: ignore[arg-type]
    if explain:
        from .plan.report import explain as explain_text
        for note in speed_notes:
            click.echo(f"speeds: {note}", err=output == "-")
        click.echo(explain_text(plan), nl=False, err=output == "-")
    if plot is not None and plot_view == "spacetime":
        from .draw.spacetime import plot_spacetime
        plot_spacetime(plan, plot, subjects=plot_subjects or None)
    elif plot is not None:
        from .draw.map import plot_plan
        plot_plan(plan, plot)


def _check_plot_subjects(names: Sequence[str], story: Story) -> None:
    """Every --plot-subject is a character of the story (before any planning)."""
    from .hints import did_you_mean

    known = [c.name for c in story.characters]
    for n in names:
        if n not in known:
            hint = did_you_mean(n, known)
            raise click.BadParameter(f"the story has no character '{n}' (characters: "
                                     f"{', '.join(known) or 'none'})"
                                     + (f"; {hint}" if hint else ""),
                                     param_hint="--plot-subject")


@cli.command("check")
@story_arg
@scene_options
@quiet_opt
@user_errors
def check_cmd(story: str, cell: float | None, up: str | None, footprints: str | None,
              ground_plane: str | None, terrain: tuple[str, ...], quiet: bool) -> None:
    """Parse and check STORY; print what it understood and how each position
    resolves in the scene, without planning paths."""
    config = _config(cell, up, terrain, footprints=footprints, ground_plane=ground_plane)
    checked = read_story(story, config)
    _print_warnings(checked.warnings, quiet)
    from .plan.planner import load_story_scene
    from .plan.report import resolutions

    resolved = resolutions(checked, load_story_scene(checked, config), config)
    click.echo(describe(checked, resolved), nl=False)


@cli.command("render")
@click.argument("pcal_file", type=click.Path(dir_okay=False, path_type=str))
@click.option("--bvh-db", "db_folder", metavar="DIR", default=None,
              help="Folder of BVH clips: one sub-folder per action (walk/, run/, ...), or a "
              "clips.toml index.  Default: the built-in library.")
@click.option("-o", "--output", metavar="OUT", default=None,
              help="OUT.bvh for one subject; several subjects get OUT_<subject>.bvh, or "
              "<subject>.bvh inside OUT if it is a folder (or ends with '/').  OUT.glb or "
              "OUT.gltf (glTF), OUT.usda, OUT.usdc or OUT.usd (USD): one file of the whole "
              "shot, the scene and every subject.")
@click.option("--report", metavar="REPORT.json", default=None,
              help="Also write the quality report of each subject as JSON.")
@click.option("--cost", type=click.Choice(["paper", "kovar"]), default="paper",
              show_default=True, help="Transition cost: the paper's Eq. 5 or Kovar's alignment.")
@click.option("--window", type=click.IntRange(2, 240), default=10, show_default=True,
              help="Frames compared at a transition (the paper's 10).")
@click.option("--up", "clip_up", type=click.Choice(CLIP_AXES), default=None,
              help="Up axis of the BVH clips (default: found per clip from the motion).")
@click.option("--method", "--synthesis", "synthesis", type=click.Choice(["graph", "matching"]),
              default=None, help="How walks and runs are made: motion matching over every "
              "clip frame (the default, RenderConfig.synthesis) or the motion graph's clips "
              "(the paper's method).")
@click.option("--no-cache", is_flag=True, help="Do not read or write the clip cache.")
@quiet_opt
@user_errors
def render_cmd(pcal_file: str, db_folder: str | None, output: str | None, report: str | None,
               cost: str, window: int, clip_up: str | None, synthesis: str | None,
               no_cache: bool,
               quiet: bool) -> None:
    """Synthesise motion along the paths of PCAL_FILE: one BVH per subject.

    The feet stand on the ground of the story's scene (the story PCAL_FILE names, found
    beside it); without it, on the PCAL's heights."""
    from . import pipeline
    from .motion.provenance import goes_beside, provenance_path, statement_story
    from .motion.render import output_paths, report_json

    _not_a_story(pcal_file, "render")
    planned = pipeline.read_plan(pcal_file)
    doc = planned.document
    if output is not None and output.endswith(("/", os.sep)):
        make_folder(output)                                     # "-o renders/" makes it
    gltf = output is not None and output.lower().endswith(GLTF_SUFFIXES)   # one shot file
    usd = output is not None and output.lower().endswith(USD_SUFFIXES)     # one shot file
    paths = {} if gltf or usd else output_paths(doc, output, pcal_file)
    outs: list[tuple[str, str | Path]] = \
        [("glTF file" if gltf else "USD file", output)] if output and (gltf or usd) else \
        [*((f"BVH of '{n}'", p) for n, p in paths.items()),
         *((f"provenance of '{n}'", provenance_path(p)) for n, p in paths.items()
           if goes_beside(p))]
    for _, p in outs:
        check_writable(p)
    if report is not None:
        check_writable(report)
    if output is not None and usd:
        from .export.usd import require_usd
        require_usd(output)                         # usd-core installed, before any work
    shot = _shot_scene(planned, quiet or report is not None) if gltf or usd else (None, None)
    check_distinct([*outs, ("report", report)],
                   [("PCAL file", pcal_file), ("story", planned.story_path),
                    ("scene", shot[0].scene if shot[0] is not None else None),
                    *_database_files(db_folder)])
    config = replace(planned.config, render=replace(planned.config.render, window=window,
                                                    cost=cost, clip_up=clip_up,
                                                    synthesis=synthesis or
                                                    planned.config.render.synthesis))
    bar = None
    if not quiet and sys.stderr.isatty() and len(doc.subjects) > 1:     # a long render shows
        from tqdm import tqdm  # how far it has got

        bar = tqdm(total=len(doc.subjects), unit="subject", desc="rendering", leave=False,
                   file=sys.stderr)

    def done(name: str) -> None:
        if bar is not None:
            bar.set_postfix_str(name)
            bar.update(1)

    grid, notes = pipeline.render_grid(planned, report is not None)   # the feet's ground
    _print_warnings(notes, quiet)
    try:
        rendering = pipeline.render_document(doc, config, db_folder, cache=not no_cache,
                                             source=pcal_file, progress=done, grid=grid)
    finally:
        if bar is not None:
            bar.close()
    _print_warnings(rendering.warnings, quiet)
    written: Sequence[str | Path]
    if output is not None and gltf:
        from .export import write_gltf
        write_gltf(output, rendering.document, rendering.motions, shot[1], shot[0], pcal_file)
        written = [output]
    elif output is not None and usd:
        from .export import write_usd
        write_usd(output, rendering.document, rendering.motions, shot[1], shot[0], pcal_file)
        written = [output]
    else:
        story = statement_story(planned.story_path, planned.config)   # the statements' lines
        written = pipeline.write_rendering(rendering, paths, config, db_folder, story)
        from .export.scaling import bvh_warnings
        _print_warnings(bvh_warnings(doc, pcal_file), quiet)    # a BVH cannot show `scale`
    for p in written:
        if not quiet:
            click.echo(f"wrote {p}", err=True)
    if report is not None:
        from .motion.report_table import format_report
        _print_warnings(planned.warnings, quiet)
        reps = pipeline.measure_rendering(rendering, grid, config)
        from .plan.proximity import approaches, format_approaches
        near = approaches(planned.document, planned.config)
        write_text(report, report_json(reps, near))
        click.echo(format_report(reps) + format_approaches(near), nl=False, err=True)


@cli.command("stats")
@click.argument("bvh_files", nargs=-1, required=True,
                type=click.Path(dir_okay=False, path_type=str))
@click.option("--pcal", "pcal_file", required=True, metavar="FILE.pcal",
              help="The PCAL file the animation was rendered from.")
@click.option("--subject", default=None, help="Subject of a single BVH (default: from the "
              "file name, or the only subject).")
@click.option("--story", default=None, metavar="STORY.padl",
              help="The story, to count frames where the character enters an obstacle "
              "(default: the story named in the PCAL file, if it exists).")
@click.option("--bvh-db", "db_folder", default=None, metavar="DIR",
              help="The clip database, for the clips' own frame-to-frame motion.")
@click.option("--json", "json_out", default=None, metavar="REPORT.json",
              help="Also write the report as JSON.")
@quiet_opt
@user_errors
def stats_cmd(bvh_files: tuple[str, ...], pcal_file: str, subject: str | None,
              story: str | None, db_folder: str | None, json_out: str | None,
              quiet: bool) -> None:
    """Measure rendered animations against their PCAL paths."""
    from . import pipeline
    from .motion.render import report_json
    from .motion.report_table import format_report

    if subject is not None and len(bvh_files) > 1:
        raise click.UsageError("--subject names the subject of a single BVH file; with "
                               "several, name each file after its subject (NAME.bvh)")
    if json_out is not None:
        check_writable(json_out)
        check_distinct([("report", json_out)], [*input_files(*bvh_files, pcal_file, story),
                                                *_database_files(db_folder)])
    planned = pipeline.read_plan(pcal_file, story=story)
    if json_out is not None:
        check_distinct([("report", json_out)], [("story", planned.story_path)])
    _print_warnings(planned.warnings, quiet)
    doc = planned.document
    files = [(subject or _subject_from_name(doc, f), f) for f in bvh_files]
    reps, warns = pipeline.measure_files(files, planned, db_folder)     # reads the sidecars
    _print_warnings(warns, quiet)
    click.echo(format_report(reps), nl=False)
    from .plan.proximity import approaches, format_approaches
    near = approaches(doc, planned.config)
    click.echo(format_approaches(near), nl=False)
    if json_out is not None:
        write_text(json_out, report_json(reps, near))


def _frames(ctx: click.Context, param: click.Parameter, value: str) -> tuple[int, int]:
    from .why import parse_frames

    try:
        return parse_frames(value)
    except ValueError as exc:
        raise click.BadParameter(str(exc), ctx, param) from None


@cli.command("why")
@click.argument("output", metavar="OUT", type=click.Path(dir_okay=False, path_type=str))
@click.argument("frames", metavar="FRAME", callback=_frames)
@click.option("--subject", default=None, metavar="NAME",
              help="The subject to ask about (default: every subject in OUT).")
@click.option("--json", "as_json", is_flag=True, help="Print the records as JSON.")
@quiet_opt
@user_errors
def why_cmd(output: str, frames: tuple[int, int], subject: str | None, as_json: bool,
            quiet: bool) -> None:
    """Say which statement, PCAL path and clip frame made FRAME (or frames A-B) of OUT,
    or what generated it (idle material, a blend, the foot lock).  OUT: a rendered BVH
    (its OUT.provenance.json is read), a .glb/.gltf or a .usda/.usdc/.usd shot."""
    from .why import why

    text, warns = why(output, frames[0], frames[1], subject, as_json)
    _print_warnings(warns, quiet)
    click.echo(text, nl=False)


def _shot_scene(planned: Planned, quiet: bool) -> tuple[Story | None, Scene | None]:
    """``render -o OUT.glb|.gltf|.usda|.usdc|.usd``: the story and the scene that go into
    the file (read before any work: the scene file is an input the output must not
    replace)."""
    from .plan.planner import load_story_scene

    if planned.story_path is None:
        _print_warnings(planned.warnings, quiet)
        return None, None
    story = read_story(planned.story_path, planned.config)
    return story, load_story_scene(story, planned.config)


def _database_files(folder: str | None) -> list[tuple[str, str | Path | None]]:
    """The files of a clip database, as inputs for :func:`check_distinct`."""
    if folder is None or not Path(folder).is_dir():
        return []
    try:
        return [("clip", p) for p in sorted(Path(folder).rglob("*"))
                if p.suffix.lower() in (".bvh", ".toml")]
    except OSError:
        return []


def _not_a_story(path: str, command: str) -> None:
    if path.endswith(_STORY_SUFFIXES):
        raise click.UsageError(f"{path} is a story: compile it first, then {command} the PCAL "
                               f"file:  padlc {path} -o OUT.pcal && padlc {command} OUT.pcal")


def _subject_from_name(doc: pcal_format.Document, file: str, has_option: bool = True) -> str:
    names = [s.name for s in doc.subjects]
    if len(names) == 1:
        return names[0]
    stem = Path(file).stem
    for n in sorted(names, key=len, reverse=True):
        if stem == n or stem.endswith("_" + n):
            return n
    how = "give --subject, or name" if has_option else "name"
    raise click.UsageError(f"cannot tell which subject {file} shows ({', '.join(names)}); "
                           f"{how} the file after it (NAME.bvh or STEM_NAME.bvh)")


@cli.command("preview")
@click.argument("bvh_files", nargs=-1, required=True,
                type=click.Path(dir_okay=False, path_type=str))
@click.option("-o", "--output", required=True, metavar="OUT",
              help="OUT.gif (animation), OUT.mp4 (needs ffmpeg) or OUT.png (contact sheet).")
@click.option("--pcal", "pcal_file", default=None, metavar="FILE.pcal",
              help="Draw the subjects' planned paths (and name the subjects).")
@click.option("--story", default=None, metavar="STORY.padl",
              help="Draw the story's scene (default: the story named in the PCAL file).")
@click.option("--view", type=click.Choice(["top", "side", "perspective"]),
              default="perspective", show_default=True)
@click.option("--fps", type=FiniteRange(min=pcal_format.MIN_FPS, max=DEFAULT.limits.max_fps),
              default=None, help="Frame rate of the animation (default: real time).")
@click.option("--frames", "max_frames", type=click.IntRange(min=1), default=300,
              show_default=True, help="At most this many frames (evenly spaced).")
@quiet_opt
@user_errors
def preview_cmd(bvh_files: tuple[str, ...], output: str, pcal_file: str | None,
                story: str | None, view: str, fps: float | None, max_frames: int,
                quiet: bool) -> None:
    """A stick-figure picture of rendered animations (several subjects in one)."""
    from .draw.preview import FORMATS, preview
    from .motion.bvh import read_bvh

    if Path(output).suffix.lower() not in FORMATS:
        raise click.BadParameter(f"write {', '.join(FORMATS)}", param_hint="-o")
    check_writable(output)
    check_distinct([("output", output)], input_files(*bvh_files, pcal_file, story))
    from . import pipeline

    planned = pipeline.read_plan(pcal_file, story=story) if pcal_file else None
    if planned is not None:
        check_distinct([("output", output)], [("story", planned.story_path)])
    doc = planned.document if planned is not None else None
    motions = []
    for f in bvh_files:
        name = _subject_from_name(doc, f, has_option=False) if doc is not None else Path(f).stem
        m = read_bvh(f)
        if doc is not None and m.frames != doc.frame_count:
            raise click.UsageError(f"{f} has {m.frames} frames but {pcal_file} has "
                                   f"{doc.frame_count}: was it rendered from another PCAL?")
        motions.append((name, m))
    grid = scene = None
    ss = None
    if planned is not None:
        _print_warnings(planned.warnings, quiet)
        ss = planned.scene()
    elif story is not None:
        ss = pipeline.story_scene(story)
    if ss is not None:
        grid, scene = ss.grid, ss.scene
    preview(motions, output, doc=doc, grid=grid, scene=scene, view=view, fps=fps,
            max_frames=max_frames)


@cli.command("batch")
@click.argument("stories", nargs=-1, required=True, type=click.Path(path_type=str))
@click.option("-o", "--output", "out_dir", required=True, metavar="OUT_DIR",
              help="Folder for the outputs: OUT_DIR/<story>/..., and summary.json.")
@click.option("--render", "do_render", is_flag=True, help="Also render each story to BVH.")
@click.option("--bvh-db", "db_folder", default=None, metavar="DIR",
              help="Clip database for --render (default: the built-in library).")
@click.option("--workers", type=click.IntRange(0, 1024), default=None,
              help="Worker processes (default: one per core; 0: in this process).")
@click.option("--seed", type=click.IntRange(min=0, max=pcal_format.MAX_INT), default=0,
              show_default=True, help="Planner seed, the same for every story.")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Run on a Dask distributed cluster (e.g. tcp://10.0.0.5:8786).")
@click.option("--timeout", type=FiniteRange(min=0), default=None, metavar="S",
              help="Seconds one story may take (default 3600); a story stopped at it is "
              "reported failed, timed out (0: no limit).")
@quiet_opt
@user_errors
def batch_cmd(stories: tuple[str, ...], out_dir: str, do_render: bool, db_folder: str | None,
              workers: int | None, seed: int, scheduler: str | None, timeout: float | None,
              quiet: bool) -> None:
    """Compile (and render) many stories; a failing story does not stop the others.

    STORIES are .padl files or folders searched for them.  Reruns skip stories
    whose outputs are up to date.  Exit status 1 if any story failed; 130 (SIGINT)
    or 143 (SIGTERM) if interrupted: the same command resumes.  With -q, no
    progress and no warning count: the errors and the table only (summary.json
    still records every story's warnings).
    """
    from . import batch

    if db_folder is not None and not do_render:
        raise click.UsageError("--bvh-db is for rendering: add --render")
    timeout = batch.TIMEOUT if timeout is None else timeout
    files: list[str] = []
    for s in stories:
        p = Path(s)
        if p.is_dir():
            files.extend(str(f) for f in sorted(p.rglob("*.padl")))
        else:
            files.append(s)
    if not files:
        raise click.UsageError("no .padl stories found")
    make_folder(out_dir, "create the output folder")
    check_writable(Path(out_dir) / batch.SUMMARY)
    jobs = batch.make_jobs(files, out_dir, do_render, db_folder, seed)
    progress = batch.Progress(len(jobs), quiet=quiet)
    stop: batch.BatchInterrupted | None = None
    try:
        if scheduler is not None:
            results = batch.run_dask(jobs, scheduler, progress, timeout=timeout)
        elif workers == 0:
            results = batch.run_serial(jobs, progress, timeout=timeout)
        else:
            n = workers or os.cpu_count() or 1
            results = batch.run_pool(jobs, min(n, len(jobs)), progress, timeout=timeout)
    except batch.BatchInterrupted as exc:       # its summary.json is written
        stop = exc
    finally:
        progress.close()                        # a progress bar goes before the table
    if stop is not None:
        click.echo(batch.summary_table(stop.results, warnings=not quiet), nl=False)
        click.echo(f"padlc: {stop}; the same command resumes the batch", err=True)
        sys.exit(stop.status)
    batch.write_summary(out_dir, results)
    click.echo(batch.summary_table(results, warnings=not quiet), nl=False)
    if any(r.status == "failed" for r in results):
        sys.exit(1)


@cli.group("clips")
def clips_group() -> None:
    """Clip databases: write the built-in library, list a database, inspect its clips."""


@clips_group.command("list")
@click.argument("folder", required=False, type=click.Path(file_okay=False, path_type=str))
@click.option("--no-cache", is_flag=True, help="Read every clip from its BVH file.")
@user_errors
def clips_list_cmd(folder: str | None, no_cache: bool) -> None:
    """List a clip database's actions and clips (default: the built-in library)."""
    from .motion.database import describe_database, load_database
    from .motion.library import builtin_database

    db = builtin_database() if folder is None else load_database(folder, cache=not no_cache)
    click.echo(describe_database(db), nl=False)


@clips_group.command("info")
@click.argument("folder", required=False, type=click.Path(file_okay=False, path_type=str))
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table",
              show_default=True, help="Output format.")
@click.option("--up", type=click.Choice(CLIP_AXES), default=None,
              help="The clips' up axis (default: found per clip from the motion).")
@click.option("--window", type=click.IntRange(2, 240), default=10, show_default=True,
              help="Frames compared at a transition (as render's --window).")
@click.option("--no-cache", is_flag=True, help="Read every clip from its BVH file.")
@user_errors
def clips_info_cmd(folder: str | None, fmt: str, up: str | None, window: int,
                   no_cache: bool) -> None:
    """What padlc found in each clip: roles, up axis, units, height, speed, graph."""
    import json

    from .motion.clipinfo import describe_info, info_data
    from .motion.render import prepare

    db, graph = prepare(folder, window, cache=not no_cache, up=up)
    if fmt == "json":
        click.echo(json.dumps(info_data(db, graph), indent=2, ensure_ascii=False))
    else:
        click.echo(describe_info(db, graph), nl=False)


@clips_group.command("synth")
@click.argument("out_dir", type=click.Path(file_okay=False, path_type=str))
@click.option("--height", type=click.FloatRange(min=0.01, max=1e5), default=30.0,
              show_default=True, help="Height of the biped, in scene units.")
@click.option("--fps", type=click.FloatRange(min=1, max=1000), default=60.0, show_default=True,
              help="Frame rate of the clips.")
@user_errors
def clips_synth_cmd(out_dir: str, height: float, fps: float) -> None:
    """Write the built-in clip library as BVH files laid out as a database."""
    from .motion.library import write_library

    make_folder(out_dir)
    check_writable(Path(out_dir) / "x.bvh")
    for p in write_library(out_dir, height, fps):
        click.echo(f"wrote {p}")


@cli.command("scene")
@click.argument("scene_file", type=click.Path(dir_okay=False, path_type=str))
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table",
              show_default=True, help="Output format.")
@click.option("--up", type=click.Choice(["y", "z"]), default=None,
              help="Up axis of mesh scenes (glTF is y; default y).")
@click.option("--terrain-pattern", "terrain", multiple=True, metavar="GLOB",
              help="Names of walkable terrain objects in mesh scenes (repeatable).")
@user_errors
def scene_cmd(scene_file: str, fmt: str, up: str | None, terrain: tuple[str, ...]) -> None:
    """List the objects of SCENE_FILE: names to use in a story, kinds, sizes, fronts."""
    import json

    from .scene.describe import describe_scene, scene_records
    from .scene.load import load_scene

    scene = load_scene(scene_file, config=_config(None, up, terrain))
    if fmt == "json":
        click.echo(json.dumps({"scene": scene.name, "objects": scene_records(scene)},
                              indent=2, ensure_ascii=False))
    else:
        click.echo(describe_scene(scene), nl=False)


@cli.command("pcal")
@click.argument("file", type=click.Path(dir_okay=False, path_type=str))
@click.option("-o", "--output", metavar="OUT",
              help="Write the document in canonical form ('-' for standard output).")
@click.option("--format", "fmt", type=click.Choice(["pcal", "json"]), default="pcal",
              show_default=True, help="Format of --output.")
@quiet_opt
@user_errors
def pcal_cmd(file: str, output: str | None, fmt: str, quiet: bool) -> None:
    """Read and validate a PCAL file (text or JSON); summarise or convert it."""
    if output is not None:
        check_writable(output)
        check_distinct([("output", output)], input_files(file))
    doc = pcal_format.read(file)
    if output is not None:
        write_text(output, pcal_format.dumps(doc, fmt))  # type: ignore[arg-type]
        return
    click.echo(f"{file}: PCAL {doc.version}, fps {pcal_format.fmt_number(doc.fps)}, "
               f"{len(doc.subjects)} subjects, {len(doc.paths)} paths, "
               f"{doc.frame_count} frames")
    for s in doc.subjects:
        ps = doc.paths_of(s.id)
        length = sum(p.length for p in ps)
        click.echo(f"  {s.id} {s.name}: {len(ps)} paths, length {length:.2f}")


def main(argv: Sequence[str] | None = None) -> None:
    cli.main(args=list(argv) if argv is not None else None, prog_name="padlc")
