"""A per-gap table chosen on validation, kept as a small JSON file beside the model it was chosen for.

The mirror check (humangen.agreement) and the reversal (humangen.reversal) each keep one: {"format", "table" (one
list of numbers per gap), "meta" (the digests of what it was chosen with)}. Written atomically; read back with the
caller's own check of the table, and every problem an error naming the file.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

from .atomic import write_text


def file_digest(path) -> str:
    """sha256 of a file's bytes: a choice file records the files (the matching database, the mirror check) it was
    chosen with."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def save(path, fmt: str, table, meta: dict | None = None) -> Path:
    """Write `table` (already checked: a list of tuples of numbers) under format `fmt`, with `meta`, atomically."""
    info = {"format": fmt, "table": [[float(v) for v in row] for row in table], "meta": dict(meta or {})}
    path = Path(path)
    write_text(path, json.dumps(info, indent=1, default=str) + "\n")
    return path


def load(path, fmt: str, what: str, check) -> tuple[list, dict]:
    """(check(table), meta) from save's file of format `fmt` (`what`: "agreement table", ...); a missing,
    unreadable or malformed one is an error naming it."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: {what} not found")
    try:
        info = json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not a readable {what} ({type(e).__name__}: {e})") from None
    if not isinstance(info, dict) or info.get("format") != fmt:
        article = "an" if what[0] in "aeiou" else "a"
        raise ValueError(f"{path}: not {article} {what} (format "
                         f"{info.get('format') if isinstance(info, dict) else None!r}, expected {fmt!r})")
    try:
        table = check(info.get("table"))
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None
    meta = info.get("meta", {})
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: its meta must be a mapping, got {type(meta).__name__}")
    return table, meta
