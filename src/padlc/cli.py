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
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, TypeVar

import click

from . import pcal as pcal_format
from .errors import Diagnostic, PadlcError
from .fileio import check_writable, write_text
from .padl import read_story
from .padl.describe import describe

F = TypeVar("F", bound=Callable[..., Any])
_STORY_SUFFIXES = (".padl",)


def _version() -> str:
    try:
        return version("padlc")
    except PackageNotFoundError:
        return "0+unknown"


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
@click.version_option(_version(), prog_name="padlc")
def cli() -> None:
    """padlc: compile a story's path description (PADL) into planned,
    collision-free paths (PCAL) and character animation (BVH).

    \b
    padlc STORY.padl -o OUT.pcal     plan the story (same as 'padlc compile')
    padlc check STORY.padl           show what the story says, without planning
    padlc pcal FILE.pcal             validate a PCAL file, convert it to JSON
    """


story_arg = click.argument("story", type=click.Path(dir_okay=False, path_type=str))
quiet_opt = click.option("-q", "--quiet", is_flag=True, help="Do not print warnings.")


@cli.command("compile")
@story_arg
@click.option("-o", "--output", required=True, metavar="OUT",
              help="Where to write the PCAL file ('-' for standard output).")
@click.option("--format", "fmt", type=click.Choice(["pcal", "json"]), default="pcal",
              show_default=True, help="Output format.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the planner's tie-breaking between equal candidates.")
@quiet_opt
@user_errors
def compile_cmd(story: str, output: str, fmt: str, seed: int, quiet: bool) -> None:
    """Plan STORY and write its paths as PCAL."""
    check_writable(output)
    checked = read_story(story)
    _print_warnings(checked.warnings, quiet)
    raise PadlcError(Diagnostic(
        "error", "planning is not available yet in this version of padlc; "
        "nothing was written", None,
        f"'padlc check {story}' shows what the story says", story))


@cli.command("check")
@story_arg
@quiet_opt
@user_errors
def check_cmd(story: str, quiet: bool) -> None:
    """Parse and check STORY; print what it understood, without planning."""
    checked = read_story(story)
    _print_warnings(checked.warnings, quiet)
    click.echo(describe(checked), nl=False)


@cli.command("pcal")
@click.argument("file", type=click.Path(dir_okay=False, path_type=str))
@click.option("-o", "--output", metavar="OUT",
              help="Write the document in canonical form ('-' for standard output).")
@click.option("--format", "fmt", type=click.Choice(["pcal", "json"]), default="pcal",
              show_default=True, help="Format of --output.")
@user_errors
def pcal_cmd(file: str, output: str | None, fmt: str) -> None:
    """Read and validate a PCAL file (text or JSON); summarise or convert it."""
    if output is not None:
        check_writable(output)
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
