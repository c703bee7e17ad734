"""The one exception type for problems a user can fix in their input, and how
values and names appear in its messages."""
from __future__ import annotations

import re
import reprlib

# Every character str.splitlines() breaks on: none may reach a message raw.
_LINE_BREAKS = re.compile("[\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029]")
SHOWN_LENGTH = 60  # characters of a value a message repeats; the rest is an ellipsis


class EveryCalcError(ValueError):
    """A message of one sentence that names the key and the fix.

    The command line prints it and exits with code 2; nothing else is caught there,
    so a real bug still shows its traceback.  The message is kept to one line
    whatever it quotes: a line break that slipped through ``shown`` is escaped here.
    """

    def __init__(self, message: str):
        super().__init__(_LINE_BREAKS.sub(lambda m: repr(m.group())[1:-1], str(message)))


def shown(value, limit: int = SHOWN_LENGTH) -> str:
    """``value`` as a message quotes it: repr-style (so a newline stays ``\\n``),
    and cut to ``limit`` characters with an ellipsis (a 20,000-character string, a
    list nested a thousand deep, is not repeated whole)."""
    short = reprlib.Repr()
    short.maxstring = short.maxother = limit
    short.maxlevel, short.maxlist, short.maxdict = 3, 6, 6
    text = short.repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def name(text, limit: int = SHOWN_LENGTH) -> str:
    """A key, section or path as a message names it: as written when it is plain
    printable text no longer than ``limit``, otherwise ``shown``."""
    text = str(text)
    return text if text.isprintable() and 0 < len(text) <= limit else shown(text, limit)
