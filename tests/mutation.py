"""Random edits of valid inputs, shared by the readers' property tests.

``text_mutator(chunks, ops, numbers, tokens)`` gives a hypothesis strategy
factory ``mutate(text, max_mutations=4)`` applying 1..max_mutations edits:
character-level (delete, insert a chunk, duplicate, swap, truncate, repeat, NUL
bytes), numeric (replace a number by one of ``numbers``) and token-level
(delete, duplicate, swap, replace by one of ``tokens`` or another token).
Each reader's tests choose their own vocabulary and set of ``ops``.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

from hypothesis import strategies as st

REPEATS = st.sampled_from([2, 3, 10, 50, 200, 1000])
WIDTH = st.integers(1, 12)
NULS = st.integers(1, 3)
TOKEN = re.compile(r"\w+|\s+|.", re.S)
NUMBER_SPOT = re.compile(r"[+-]?\d+(\.\d+)?([eE][+-]?\d+)?")


def text_mutator(chunks: st.SearchStrategy[str], ops: st.SearchStrategy[str],
                 numbers: st.SearchStrategy[str], tokens: st.SearchStrategy[str]
                 ) -> Callable[..., Any]:
    @st.composite
    def mutate(draw: st.DrawFn, text: str, max_mutations: int = 4) -> str:
        """Apply 1..max_mutations random edits to ``text``."""
        for _ in range(draw(st.integers(1, max_mutations))):
            n = len(text)
            op = draw(ops)
            i = draw(st.integers(0, n))
            j = min(n, i + draw(WIDTH))
            if op == "delete":
                text = text[:i] + text[j:]
            elif op == "insert":
                text = text[:i] + draw(chunks) + text[i:]
            elif op == "duplicate":
                text = text[:j] + text[i:j] + text[j:]
            elif op == "swap" and n >= 2:
                a, b = sorted((min(i, n - 1), draw(st.integers(0, n - 1))))
                if a < b:
                    text = text[:a] + text[b] + text[a + 1:b] + text[a] + text[b + 1:]
            elif op == "truncate":
                text = text[:i]
            elif op == "repeat":
                text = text[:j] + text[i:j] * draw(REPEATS) + text[j:]
            elif op == "nul":
                text = text[:i] + "\x00" * draw(NULS) + text[i:]
            elif op == "number":
                spots = [m.span() for m in NUMBER_SPOT.finditer(text)]
                if spots:
                    a, b = spots[draw(st.integers(0, len(spots) - 1))]
                    text = text[:a] + draw(numbers) + text[b:]
            elif op.startswith("tok_"):
                toks = TOKEN.findall(text)
                if not toks:
                    continue
                k = draw(st.integers(0, len(toks) - 1))
                if op == "tok_delete":
                    del toks[k]
                elif op == "tok_duplicate":
                    toks.insert(k, toks[k])
                elif op == "tok_swap":
                    m = draw(st.integers(0, len(toks) - 1))
                    toks[k], toks[m] = toks[m], toks[k]
                elif draw(st.booleans()):
                    toks[k] = draw(tokens)
                else:
                    toks[k] = toks[draw(st.integers(0, len(toks) - 1))]
                text = "".join(toks)
        return text

    return mutate
