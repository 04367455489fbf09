"""Where a key of a TOML file is written: TOML parsers give values, not line numbers,
so errors in study files find the line of a key path themselves."""

from __future__ import annotations

import re
from pathlib import Path

from guidedrl.errors import ConfigError

_KEY_PART = re.compile(r"""\s*("(?:[^"\\]|\\.)*"|'[^']*'|[A-Za-z0-9_-]+)\s*""")


def _split_key(text: str) -> list[str] | None:
    """``a."b.c".d`` -> ``["a", "b.c", "d"]``; None when ``text`` is not a TOML key."""
    parts, pos = [], 0
    while True:
        m = _KEY_PART.match(text, pos)
        if not m:
            return None
        parts.append(m.group(1).strip("\"'"))
        pos = m.end()
        if pos == len(text):
            return parts
        if text[pos] != ".":
            return None
        pos += 1


def find_line(text: str, keys: tuple[str, ...]) -> int | None:
    """1-based line where the key path ``keys`` is defined (a table header or a
    ``key = value`` line); for a path that is not written out, its closest written parent."""
    table: list[str] = []
    best, best_len = None, 0
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        header = re.fullmatch(r"\[\[?(.+?)\]\]?\s*(#.*)?", line)
        if header:
            parts = _split_key(header.group(1))
            if parts is not None:
                table, path = parts, parts
            else:
                continue
        else:
            key, sep, _ = line.partition("=")
            parts = _split_key(key) if sep else None
            if parts is None:
                continue
            path = table + parts
        n = len(path)
        if tuple(path) == keys[:n] and n > best_len:
            best, best_len = lineno, n
            if n == len(keys):
                return lineno
    return best


class Where:
    """Formats ``file:line: key.path: reason`` for errors about one study file."""

    def __init__(self, path: Path, text: str):
        self.path, self.text = path, text

    def error(self, keys: tuple[str, ...], reason: str) -> ConfigError:
        line = find_line(self.text, keys) if keys else None
        loc = f"{self.path}:{line}" if line else str(self.path)
        key = ".".join(keys)
        return ConfigError(f"{loc}: {key}: {reason}" if key else f"{loc}: {reason}")
