"""Writing outputs so that nothing is ever half-written.

Every output goes to a temporary file in the target's own folder and is
renamed over the target only when complete (``os.replace`` is atomic on POSIX
and Windows); an interrupted or failed run leaves the old file, or none.
"""

from __future__ import annotations

import os
import sys
import tempfile
import unicodedata
from pathlib import Path

from .errors import InputError
from .source import Source


def check_writable(path: str | Path) -> None:
    """Fail early, before any work, if ``path`` cannot be written."""
    if str(path) == "-":
        return
    p = Path(path)
    folder = p.parent if str(p.parent) else Path(".")
    try:
        p.is_dir()
        folder.is_dir()
    except (OSError, ValueError) as exc:
        raise InputError.in_file(str(path), None, f"cannot write: {exc}") from None
    if p.is_dir():
        raise InputError.in_file(str(path), None, "is a directory; give a file name")
    if not folder.is_dir():
        raise InputError.in_file(str(path), None, f"cannot write: folder '{folder}' does "
                                 "not exist")
    # Try it: os.access says yes to root and on read-only file systems.
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".probe", dir=folder)
    except OSError as exc:
        raise InputError.in_file(str(path), None, f"cannot write: folder '{folder}': "
                                 f"{exc.strerror or exc}") from None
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
    check_writable(path)
    try:
        _write_bytes(Path(path), data)
    except OSError as exc:      # a full disk, a file system gone read-only meanwhile, ...
        raise InputError.in_file(str(path), None, f"cannot write: {exc.strerror or exc}") \
            from None


def _write_bytes(p: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent or ".")
    try:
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
    """Write a cache entry atomically; a cache that cannot be written is not an error
    (a read-only home runs without it)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes(path, data)
    except (OSError, InputError):
        pass


def make_folder(path: str | Path, what: str = "make the folder") -> None:
    """``mkdir -p``, with a clear error ("cannot <what>: ...") instead of an OSError."""
    try:
        Path(path).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError.in_file(str(path), None, f"cannot {what}: "
                                 f"{exc.strerror or exc}") from None


def read_source(path: str | Path, display: str | None = None) -> Source:
    """Read a UTF-8 text file into a :class:`Source`.

    Raises :class:`padlc.errors.InputError` (never ``OSError``) so the CLI can
    print it like any other user error.
    """
    name = display if display is not None else str(path)
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise InputError.in_file(name, None, "no such file") from None
    except IsADirectoryError:
        raise InputError.in_file(name, None, "is a directory, not a file") from None
    except OSError as exc:
        raise InputError.in_file(name, None, f"cannot read file: {exc.strerror}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise InputError.in_file(name, line, "file is not valid UTF-8 text (byte "
                                 f"0x{data[exc.start]:02x} at offset {exc.start})") from None
    # NFC: an "é" typed as e + combining accent is the same name as the one-character
    # "é" a scene file holds (and a combining mark alone is not a letter to the grammar).
    return Source(name, unicodedata.normalize("NFC", text))
