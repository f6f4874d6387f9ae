"""Text bound for a terminal: control characters escaped so that a file cannot drive it.

A step name or a task text comes from a file somebody else wrote; printed raw, an escape
sequence in it could move the cursor, retitle the window or hide the lines before it."""

from __future__ import annotations

import unicodedata


def printable(text: str) -> str:
    """`text` with every control character (C0, DEL, C1, and Unicode's other "C" categories
    except newline and tab) written as a Python escape, e.g. ESC -> ``\\x1b``."""
    out = []
    for ch in text:
        if ch in "\n\t" or unicodedata.category(ch)[0] != "C":
            out.append(ch)
        else:
            out.append(ch.encode("unicode_escape").decode("ascii"))
    return "".join(out)
