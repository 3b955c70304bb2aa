"""The installed padlc's version, for ``--version``, PCAL messages, stamps and reports.

Core module (no stage imports).
"""

from __future__ import annotations

import functools


@functools.cache
def padlc_version() -> str:
    """The version of the installed padlc distribution; ``0+unknown`` when it is not installed
    (run from a source tree without ``pip install``)."""
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("padlc")
    except PackageNotFoundError:
        return "0+unknown"
