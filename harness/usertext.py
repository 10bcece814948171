"""Text that came from a user or a plugin (names, option values, exception messages), made safe
for the places hillbench shows it: a one-line message, a terminal with rich markup, Markdown.

One place for each rule: :func:`clip` bounds its length, :func:`control_characters` finds what a
name must not hold (checked at validation), :func:`md_escape` keeps it
text in ``report.md`` (``suite/progress.rich_escape`` on a terminal, where rich lives).
"""

from __future__ import annotations

import unicodedata

#: the most characters of user text one message shows
CLIP_CHARS = 500
#: the most characters of a plugin's error message stored with a failed trial
ERROR_CHARS = 4000


def clip(text: str, limit: int = CLIP_CHARS) -> str:
    """``text`` cut to ``limit`` characters, saying how much was cut."""
    text = str(text)
    if len(text) <= limit:
        return text
    return f"{text[:limit]}… ({len(text) - limit} more characters)"


def control_characters(text: str) -> list[str]:
    """The control and format characters in ``text`` (newlines, ESC, bidi overrides...), as
    escapes (``'\\x1b'``), in order of appearance, each once."""
    found: list[str] = []
    for ch in str(text):
        if _is_control(ch):
            esc = ch.encode("unicode_escape").decode("ascii")
            if esc not in found:
                found.append(esc)
    return found


def _is_control(ch: str) -> bool:
    return unicodedata.category(ch) in ("Cc", "Cf", "Zl", "Zp")


def visible(text: str) -> str:
    """``text`` with every control character shown as its escape (``\\n``, ``\\x1b``): a
    terminal then prints it and nothing else (no cursor moves, no OSC links, no bell)."""
    return "".join(
        ch.encode("unicode_escape").decode("ascii") if _is_control(ch) else ch for ch in str(text)
    )


def md_escape(text: str) -> str:
    """``text`` as literal Markdown text: no raw HTML (``<``, ``>``, ``&`` as entities), no line
    break (control characters shown as escapes, so no heading or list can start), no link
    (``](`` escaped). The report's own marks (``**bold**``, `` `code` ``) are left alone."""
    text = visible(text).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return text.replace("](", "\\](")
