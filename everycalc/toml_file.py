"""A mechanism file's bytes -> TOML data, checked before the parser sees them.

Whatever the file holds (binary data, 100 MB, brackets nested thousands deep),
reading it is one EveryCalcError line and a bounded amount of work.
"""
from __future__ import annotations

import os
import re
import tomllib
from pathlib import Path

from .errors import EveryCalcError, name, shown

MAX_FILE_BYTES = 100_000  # a mechanism file is about 1 kB
MAX_NESTING = 8           # [ and { inside each other; the schema needs 2 (stages = [[12, 40], [14, 40]])


def read_toml(path: str | Path) -> dict:
    """The file's TOML as a dict; anything that is not a small UTF-8 TOML file is one
    EveryCalcError line, checked on the bytes before the parser sees them."""
    if not isinstance(path, (str, os.PathLike)):
        raise EveryCalcError(f"give the path of a mechanism .toml file, got {shown(path)}.")
    where = name(path, limit=300)
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise EveryCalcError(f"{where}: no such file; give the path of a mechanism .toml file.") from None
    except IsADirectoryError:
        raise EveryCalcError(f"{where} is a folder; give the path of a mechanism .toml file.") from None
    except (OSError, ValueError) as e:  # permission, a name too long, a NUL in the path
        why = e.strerror if isinstance(e, OSError) and e.strerror else str(e)
        raise EveryCalcError(f"{where} cannot be read ({why}); give the path of a mechanism .toml file.") from None
    if len(raw) > MAX_FILE_BYTES:
        raise EveryCalcError(f"{where} is larger than {MAX_FILE_BYTES // 1000} kB; a mechanism file is a few "
                             f"lines of TOML: is it the right file?")
    try:
        text = raw.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as e:
        raise EveryCalcError(f"{where} is not UTF-8 text (byte 0x{raw[e.start]:02x} at offset {e.start}); a "
                             f"mechanism file is TOML text: is it the right file?") from None
    depth, line = _nesting(text)
    if depth > MAX_NESTING:
        raise EveryCalcError(f"{where}: line {line}: brackets nested {depth} deep; a mechanism file needs at "
                             f"most 2, as in stages = [[12, 40], [14, 40]].")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise EveryCalcError(f"{where}: TOML syntax error: {e}.") from None


# What to skip while counting brackets: a TOML string, each kind, or a comment.
_SKIP = {'"""': re.compile(r'(?:\\.|[^\\])*?"""', re.S), "'''": re.compile(r".*?'''", re.S),
         '"': re.compile(r'(?:\\.|[^\\"\n])*"'), "'": re.compile(r"[^'\n]*'"), "#": re.compile(r"[^\n]*")}
_OPENING = re.compile("\"\"\"|'''|[\"'#\\[\\]{}]")


def _nesting(text: str) -> tuple[int, int]:
    """The deepest nesting of [ and { outside strings and comments, and the line where it
    is first reached: one pass, so a thousand brackets deep costs nothing to refuse."""
    depth = deepest = where = pos = 0
    while m := _OPENING.search(text, pos):
        tok, pos = m.group(), m.end()
        if tok in _SKIP:
            end = _SKIP[tok].match(text, pos)
            if end is None:
                break  # an unterminated string: the parser says where
            pos = end.end()
        elif tok in "[{":
            depth += 1
            if depth > deepest:
                deepest, where = depth, m.start()
        else:
            depth = max(depth - 1, 0)
    return deepest, text.count("\n", 0, where) + 1
