"""Numbers as text, the one way every stage writes them.

Core module (no stage imports).  PCAL's writer (:func:`padlc.pcal.fmt_number`) writes
numbers the same way and refuses the non-finite ones (PCAL holds finite numbers only).
"""

from __future__ import annotations

import math

#: Integral values below this magnitude are written as integers (``10``, not ``10.0``);
#: above it, ``repr`` (``1e+16``): an integer with more digits than a float holds is noise.
INT_LIMIT = 1e16


def fmt_number(x: float, digits: int | None = None) -> str:
    """``x`` as locale-free text: ``10``, ``-2.5``, ``1e-07``, ``inf``; never ``-0``.

    ``digits`` None: exact (the shortest text that reads back as the same float);
    otherwise rounded to that many significant digits, for display (``0.333333``).
    """
    x = float(x)
    if x == 0:
        return "0"                      # also -0.0
    if x.is_integer() and abs(x) < INT_LIMIT:
        return str(int(x))
    if not math.isfinite(x) or digits is None:
        return repr(x)
    return f"{x:.{digits}g}"
