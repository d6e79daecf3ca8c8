"""Strings that records and bundles carry (an agent's name, its error text, a version), made safe for
the medium that shows them: one function per medium, used by every writer of that medium.

An agent controls these strings, so any of them may hold terminal escapes, bidi overrides that
reorder what a reader sees, other invisible format characters, line breaks, or lone surrogates
(which no UTF-8 file or terminal can encode). :func:`visible` turns each such character into its
``\\x1b`` / ``\\u202e`` / ``\\ud800`` spelling, so nothing is hidden and everything can be encoded;
:func:`terminal`, :func:`markdown` and :func:`html_text` build on it.
"""

from __future__ import annotations

import html
import re
import unicodedata
from typing import Any

__all__ = ["html_text", "markdown", "terminal", "visible"]

#: Unicode categories shown by their escape: controls, format characters (bidi overrides and
#: isolates, zero-width characters), surrogates, line and paragraph separators.
_HIDDEN = frozenset({"Cc", "Cf", "Cs", "Zl", "Zp"})
#: Markdown punctuation that starts markup inside a line (emphasis, html, entities, images,
#: strike-through, table cells, math); ``_`` only at a word's edge (``floor_plan`` is no emphasis),
#: brackets only as a link's ``](`` / ``][`` / ``]:``. Backticks stay: a code span only makes text
#: literal, and a table cell's own code (a hash) is one.
_MARKDOWN = re.compile(r"[\\*<>!~&|$]|(?<![A-Za-z0-9])_|_(?![A-Za-z0-9])|\](?=[(\[:])")


def _escape(ch: str) -> str:
    n = ord(ch)
    return f"\\x{n:02x}" if n < 0x100 else f"\\u{n:04x}" if n < 0x10000 else f"\\U{n:08x}"


def visible(value: Any, keep: str = "") -> str:
    """``str(value)`` with every hidden character (``_HIDDEN``) but those in ``keep`` spelt as its
    escape; plain text comes back unchanged."""
    text = str(value)
    if text.isprintable() and text.isascii():
        return text
    return "".join(_escape(c) if c not in keep and unicodedata.category(c) in _HIDDEN else c for c in text)


def terminal(value: Any) -> str:
    """Text for a terminal: no escape sequence, no bidi override; line breaks and tabs kept."""
    return visible(value, keep="\n\t")


def markdown(value: Any) -> str:
    """Text for one markdown line (a heading, a table cell): hidden characters and line breaks spelt
    out, markup characters backslash-escaped, so it reads as the same plain text on any renderer."""
    return _MARKDOWN.sub(lambda m: "\\" + m.group(0), visible(value))


def html_text(value: Any) -> str:
    """Text or an attribute value for HTML: hidden characters spelt out (line breaks and tabs kept),
    ``& < > " '`` escaped."""
    return html.escape(visible(value, keep="\n\t"), quote=True)
