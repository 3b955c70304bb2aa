"""Reading inputs with bounds, and writing outputs so that nothing is ever half-written.

Reads (:func:`read_capped`, :func:`read_source`): the path is opened without
blocking and checked with ``fstat`` before a byte is read; only regular files
are read (a FIFO, a device, a socket or a folder is refused by name, a
symbolic link loop is called one), and at most ``cap + 1`` bytes are read, so
``/dev/zero`` or a 200 MB story costs at most the cap.

Writes (:func:`write_bytes`, :func:`write_text`), the rules for every output:

- A regular file (or a new one) is written to a temporary file in the target's
  own folder, ``.<name>.<random>.tmp``, and renamed over the target only when
  complete (``os.replace`` is atomic on POSIX; the rename happens while the
  temporary file is still open and locked, which Windows refuses): an interrupted or
  failed run leaves the old file, or none.  Temporary files of that pattern
  left by a killed run (no live writer holds their lock) are removed the next
  time that output is written.
- A symbolic link is followed: the file it points to is replaced, the link stays
  (as a shell's ``>`` does).  A link loop is an error.
- A character device (``/dev/null``, a terminal) or a FIFO is written through,
  never replaced: ``-o /dev/null`` keeps the null device even as root.  A FIFO
  that no process reads is an error, not a hang.  Block devices and sockets are
  refused.
- A path ending in ``/`` names a folder, for every command: commands that write
  one file refuse it (as they refuse an existing folder), ``render`` writes one
  BVH per subject inside it.
- :func:`check_distinct`: no output may be the same file as an input or as
  another output (same inode, or the same path for files yet to be made); a
  command checks it before any work.
"""

from __future__ import annotations

import errno
import os
import re
import stat
import sys
import tempfile
import time
import unicodedata
from collections.abc import Iterable
from pathlib import Path

from .errors import InputError
from .source import Source

try:                                    # POSIX; elsewhere stale temp files go by age only
    import fcntl
except ImportError:                     # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

#: Bytes a story or a PCAL file may have (``Config.limits.max_input_bytes``' default).
DEFAULT_CAP = 64 * 1024 * 1024
#: A stale temporary file is one nobody holds locked and older than this (seconds):
#: a writer takes its lock right after creating the file.
STALE_AFTER = 5.0


# reading -------------------------------------------------------------------------------

def _kind(mode: int) -> str | None:
    """What a non-regular file is, for a message (None: a regular file)."""
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "is a directory, not a file"
    if stat.S_ISFIFO(mode):
        return "is a FIFO (named pipe), not a file"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "is a device, not a file"
    if stat.S_ISSOCK(mode):
        return "is a socket, not a file"
    return "is not a regular file"


def _open_error(name: str, path: str | Path, exc: OSError, what: str) -> InputError:
    if exc.errno == errno.ELOOP:
        return InputError.in_file(name, None, "is a symbolic link loop")
    if exc.errno == errno.ENOENT:
        if os.path.islink(path):
            return InputError.in_file(name, None, "is a broken symbolic link (to "
                                      f"'{os.readlink(path)}')")
        return InputError.in_file(name, None, "no such file")
    if exc.errno == errno.EISDIR:
        return InputError.in_file(name, None, "is a directory, not a file")
    if exc.errno == errno.ENAMETOOLONG:
        return InputError.in_file(name, None, "the file name is too long")
    return InputError.in_file(name, None, f"cannot read {what}: {exc.strerror or exc}")


def read_capped(path: str | Path, cap: int, what: str = "file",
                display: str | None = None) -> bytes:
    """The bytes of the regular file at ``path``, at most ``cap`` of them.

    Opened without blocking (a FIFO never hangs) and checked with ``fstat`` on the
    open file (no race between the check and the read); at most ``cap + 1`` bytes
    are read, and more than ``cap`` is an error.  ``what`` names the file in
    messages ("story", "clip", ...).  Raises :class:`InputError`, never ``OSError``.
    """
    name = display if display is not None else str(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) \
        | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except (OSError, ValueError) as exc:     # ValueError: a NUL in the name
        if isinstance(exc, ValueError):
            raise InputError.in_file(name, None, "the file name holds a NUL character") \
                from None
        raise _open_error(name, path, exc, what) from None
    try:
        kind = _kind(os.fstat(fd).st_mode)
        if kind is not None:
            raise InputError.in_file(name, None, kind)
        chunks: list[bytes] = []
        got = 0
        while got <= cap:
            chunk = os.read(fd, min(cap + 1 - got, 1 << 24))
            if not chunk:
                break
            chunks.append(chunk)
            got += len(chunk)
    except OSError as exc:
        raise _open_error(name, path, exc, what) from None
    finally:
        os.close(fd)
    if got > cap:
        raise InputError.in_file(name, None, f"{what} is larger than the limit of {cap:,} "
                                 "bytes")
    return b"".join(chunks)


def read_source(path: str | Path, display: str | None = None, cap: int = DEFAULT_CAP,
                what: str = "file") -> Source:
    """Read a UTF-8 text file (at most ``cap`` bytes) into a :class:`Source`.

    Raises :class:`padlc.errors.InputError` (never ``OSError``) so the CLI can
    print it like any other user error.
    """
    name = display if display is not None else str(path)
    data = read_capped(path, cap, what, name)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise InputError.in_file(name, line, "file is not valid UTF-8 text (byte "
                                 f"0x{data[exc.start]:02x} at offset {exc.start})") from None
    # NFC: an "é" typed as e + combining accent is the same name as the one-character
    # "é" a scene file holds (and a combining mark alone is not a letter to the grammar).
    return Source(name, unicodedata.normalize("NFC", text))


_SCHEME = re.compile(r"[A-Za-z][A-Za-z0-9+.-]*:")


def resolve_reference(base: str | Path, ref: str, display: str, what: str = "file",
                      uri: bool = False, allow_outside: bool = False) -> Path:
    """The file a scene or an index names (a glTF buffer URI, a TOML ``file =``, a
    clips.toml entry), resolved by one rule: relative to ``base`` (the naming
    file's folder), and never above it (symbolic links included) unless
    ``allow_outside``; an absolute path only with ``allow_outside``; no URLs
    (``http://``, ``file:``: padlc reads local files only).  ``uri``: ``ref`` is
    percent-encoded, as glTF URIs are.  Raises :class:`InputError` naming
    ``display`` (the naming file)."""
    from urllib.parse import unquote

    shown = ref if len(ref) <= 80 else ref[:77] + "..."
    if _SCHEME.match(ref) and not re.match(r"[A-Za-z]:[\\/]", ref):   # not C:\
        raise InputError.in_file(display, None, f"{what} '{shown}' is a URL; padlc reads "
                                 "local files only", "download it next to the file that "
                                 "names it and give its relative path")
    name = unquote(ref) if uri else ref
    if "\0" in name:
        raise InputError.in_file(display, None, f"{what} name holds a NUL character")
    path = Path(name)
    if path.is_absolute() and not allow_outside:
        raise InputError.in_file(display, None, f"{what} '{shown}' is an absolute path",
                                 "name it relative to the file that names it")
    full = path if path.is_absolute() else Path(base) / path
    if not allow_outside:
        root = os.path.realpath(base)
        real = os.path.realpath(full)
        if os.path.commonpath([root, real]) != root:
            raise InputError.in_file(display, None, f"{what} '{shown}' is outside the "
                                     f"folder '{base}'", "padlc reads only files in the "
                                     "folder of the file that names them, or below it")
    return full


# which file an output is ------------------------------------------------------------------

def names_folder(path: str | Path) -> bool:
    """Whether ``path`` is written as a folder (it ends in a separator)."""
    s = str(path)
    return s.endswith(("/", os.sep)) and s != "-"


def _identity(path: str | Path) -> tuple[object, ...] | None:
    """What makes two paths the same file: (device, inode) of an existing file,
    else the resolved path; None for standard output."""
    if str(path) == "-":
        return None
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return ("path", os.path.realpath(os.path.abspath(path)))
    return ("inode", st.st_dev, st.st_ino)


def _write_through(path: str | Path) -> bool:
    """Whether ``path`` exists as a file written through, not replaced (a device, a FIFO)."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return False
    return stat.S_ISCHR(mode) or stat.S_ISFIFO(mode)


def check_distinct(outputs: Iterable[tuple[str, str | Path | None]],
                   inputs: Iterable[tuple[str, str | Path | None]] = ()) -> None:
    """Refuse (before any work) an output that is the same file as an input or as
    another output.  Each entry is (what it is, for the message; path); None
    paths and standard output are skipped.  Two outputs written through
    (``/dev/null`` twice) are allowed: nothing is replaced."""
    ins: dict[tuple[object, ...], tuple[str, str]] = {}
    for what, p in inputs:
        if p is not None and (key := _identity(p)) is not None:
            ins.setdefault(key, (what, str(p)))
    outs: dict[tuple[object, ...], tuple[str, str]] = {}
    for what, p in outputs:
        if p is None or (key := _identity(p)) is None:
            continue
        other = ins.get(key)
        if other is None and key in outs and not _write_through(p):
            other = outs[key]
        if other is not None:
            msg = (f"the {what} is also the {other[0]}"
                   if os.path.abspath(other[1]) == os.path.abspath(p) else
                   f"the {what} is the same file as the {other[0]} '{other[1]}'")
            raise InputError.in_file(str(p), None, msg + ": padlc does not write over its "
                                     "inputs or one output over another",
                                     "give each output a file of its own")
        outs.setdefault(key, (what, str(p)))


def input_files(*paths: str | Path | None) -> list[tuple[str, str | Path | None]]:
    """``[("input", p), ...]`` for :func:`check_distinct`."""
    return [("input", p) for p in paths]


# writing -----------------------------------------------------------------------------------

def _stat_output(path: str | Path) -> os.stat_result | None:
    """The output's own stat (links followed), None if it does not exist yet."""
    try:
        return os.stat(path)
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:
        if isinstance(exc, OSError) and exc.errno == errno.ELOOP:
            raise InputError.in_file(str(path), None, "cannot write: is a symbolic link "
                                     "loop") from None
        raise InputError.in_file(str(path), None, f"cannot write: {exc}") from None


def _target(path: str | Path) -> Path:
    """The file an output really replaces: a symbolic link's (final) target."""
    p = Path(path)
    return Path(os.path.realpath(p)) if os.path.islink(p) else p


def check_writable(path: str | Path) -> None:
    """Fail early, before any work, if ``path`` cannot be written (see the module's
    rules: folders, links, devices, FIFOs)."""
    if str(path) == "-":
        return
    if names_folder(path):
        raise InputError.in_file(str(path), None, "names a folder (it ends in '/'); give a "
                                 "file name")
    st = _stat_output(path)
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise InputError.in_file(str(path), None, "is a directory; give a file name")
        if stat.S_ISCHR(st.st_mode) or stat.S_ISFIFO(st.st_mode):
            return                                  # written through, never replaced
        if not stat.S_ISREG(st.st_mode):
            kind = "a block device" if stat.S_ISBLK(st.st_mode) else \
                "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file"
            raise InputError.in_file(str(path), None, f"cannot write: is {kind}",
                                     "padlc writes regular files, character devices such as "
                                     "/dev/null, and FIFOs")
    p = _target(path)
    folder = p.parent if str(p.parent) else Path(".")
    try:
        folder_ok = folder.is_dir()
    except (OSError, ValueError) as exc:
        raise InputError.in_file(str(path), None, f"cannot write: {exc}") from None
    if not folder_ok:
        raise InputError.in_file(str(path), None, f"cannot write: folder '{folder}' does "
                                 "not exist")
    # Try it: os.access says yes to root and on read-only file systems.
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".probe", dir=folder)
    except (OSError, ValueError) as exc:
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
        raise InputError.in_file(str(path), None, f"cannot write: folder '{folder}': "
                                 f"{why}") from None
    os.close(fd)
    os.unlink(probe)


def write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8, "\\n" line ends) to ``path`` atomically; ``-`` is stdout."""
    if str(path) == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    write_bytes(path, text.encode("utf-8"))


def write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` by the module's rules (atomic for regular files)."""
    check_writable(path)
    try:
        if _write_through(path):
            _write_through_to(Path(path), data)
        else:
            _write_bytes(_target(path), data)
    except OSError as exc:      # a full disk, a file system gone read-only meanwhile, ...
        if exc.errno == errno.ENXIO:
            raise InputError.in_file(str(path), None, "cannot write: no process is reading "
                                     "this FIFO") from None
        raise InputError.in_file(str(path), None, f"cannot write: {exc.strerror or exc}") \
            from None


def _write_through_to(p: Path, data: bytes) -> None:
    """Write into a character device or a FIFO in place.  Opened without blocking: a
    FIFO without a reader fails at once (ENXIO) instead of waiting for ever."""
    fd = os.open(p, os.O_WRONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    try:
        if fcntl is not None:                       # blocking again for the writes
            flags = fcntl.fcntl(fd, fcntl.F_GETFL)
            fcntl.fcntl(fd, fcntl.F_SETFL, flags & ~os.O_NONBLOCK)
        view = memoryview(data)
        while view:
            n = os.write(fd, view)
            view = view[n:]
    finally:
        os.close(fd)


def _temp_pattern(name: str) -> re.Pattern[str]:
    # mkstemp's random part: 8 characters of [a-z0-9_]
    return re.compile(r"\." + re.escape(name) + r"\.[a-z0-9_]{8}\.(?:tmp|probe)\Z")


def clean_stale_temps(target: Path, now: float | None = None) -> list[Path]:
    """Remove the temporary files a killed writer of ``target`` left beside it
    (``.<name>.<random>.tmp``/``.probe``, ours, older than :data:`STALE_AFTER`
    and not locked by a live writer).  Returns what it removed."""
    folder = target.parent if str(target.parent) else Path(".")
    pattern = _temp_pattern(target.name)
    now = time.time() if now is None else now
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for e in entries:
        if not pattern.match(e.name):
            continue
        try:
            st = e.stat(follow_symlinks=False)
            if not stat.S_ISREG(st.st_mode) or now - st.st_mtime < STALE_AFTER or (
                    hasattr(os, "geteuid") and st.st_uid != os.geteuid()):
                continue
            if e.name.endswith(".tmp") and not _unlocked(e.path, now - st.st_mtime):
                continue
            os.unlink(e.path)
            removed.append(Path(e.path))
        except OSError:
            continue
    return removed


def _unlocked(path: str, age: float) -> bool:
    """Whether no live writer holds the temporary file at ``path`` (its lock)."""
    if fcntl is None:                               # pragma: no cover - Windows
        return age > 3600
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    finally:
        os.close(fd)
    return True


def _write_bytes(p: Path, data: bytes) -> None:
    clean_stale_temps(p)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent or ".")
    try:
        if fcntl is not None:       # held until the rename: a live writer's file is not stale
            fcntl.flock(fd, fcntl.LOCK_EX)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
            # mkstemp creates the file 0600; give outputs the usual umask permissions.
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
            os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


# the on-disk cache ------------------------------------------------------------------

def cache_dir() -> Path | None:
    """padlc's cache folder: ``$PADLC_CACHE/padlc``, else ``$XDG_CACHE_HOME/padlc``, else
    ``~/.cache/padlc``; None when ``PADLC_NO_CACHE`` is set to anything but ``0``."""
    if os.environ.get("PADLC_NO_CACHE", "0") not in ("", "0"):
        return None
    base = os.environ.get("PADLC_CACHE") or os.environ.get("XDG_CACHE_HOME")
    return Path(base) / "padlc" if base else Path.home() / ".cache" / "padlc"


def store_cache(path: Path, data: bytes) -> None:
    """Write a cache entry atomically (a temporary file renamed into place); a
    cache that cannot be written is not an error (a read-only home runs without
    it).  Not the output writer: no probe and no scan of the folder for stale
    temporary files -- a cold load writes one entry per clip into a folder of
    thousands."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())        # a crash leaves no entry with a zeroed body
        os.replace(tmp, path)
        tmp = None
    except OSError:
        pass
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def make_folder(path: str | Path, what: str = "make the folder") -> None:
    """``mkdir -p``, with a clear error ("cannot <what>: ...") instead of an OSError."""
    try:
        Path(path).mkdir(parents=True, exist_ok=True)
    except (OSError, ValueError) as exc:
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
        raise InputError.in_file(str(path), None, f"cannot {what}: {why}") from None
