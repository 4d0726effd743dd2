"""Reading JSON from untrusted files: bounded size and depth, every fault a ValueError.

Python's ``json`` module raises ``UnicodeDecodeError``, ``JSONDecodeError``,
``RecursionError`` (deeply nested arrays) or ``ValueError`` (integers of more
than 4300 digits) on malformed input; here each becomes a ``ValueError``
naming the file and the fault, and a file larger than :data:`MAX_JSON_BYTES`
or nested deeper than :data:`MAX_JSON_DEPTH` is refused before it is parsed
or used, and so is one holding more than :data:`MAX_JSON_VALUES` values (Python's objects
would take 30-60 times the text's memory).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ._limits import over_limit

__all__ = ["read_json", "parse_json", "MAX_JSON_BYTES", "MAX_JSON_DEPTH", "MAX_JSON_VALUES"]

#: Largest JSON document read (a result file is a few kilobytes).
MAX_JSON_BYTES = 64 << 20
#: Deepest nesting of arrays and objects accepted (a result file nests 4 levels).
MAX_JSON_DEPTH = 64
#: Most values (counted as the commas, ``[`` and ``{`` of the text, an upper bound) a JSON
#: document may hold: a result of a 1000-channel plant has about 2 10^6 (``Ty`` and ``Tu``).
#: Python's objects cost 30-60 times the text: 42 MB of ``{}`` took 2 GB; this bound keeps a
#: document within about 250 MB.
MAX_JSON_VALUES = 4_000_000


def _depth_ok(value: Any) -> bool:
    """True when ``value`` nests at most :data:`MAX_JSON_DEPTH` levels (iterative walk)."""
    stack: list[tuple[Any, int]] = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if depth > MAX_JSON_DEPTH:
            return False
        if isinstance(item, dict):
            stack.extend((v, depth + 1) for v in item.values())
        elif isinstance(item, list):
            stack.extend((v, depth + 1) for v in item)
    return True


def parse_json(text: str | bytes, p: Path, what: str = "") -> Any:
    """Parse ``text`` (from file ``p``; ``what``: e.g. "its 'meta' entry") or raise ValueError."""
    where = f"{str(p)!r}{': ' + what if what else ''}"
    if len(text) > MAX_JSON_BYTES:
        raise over_limit(p, what or "the JSON text", len(text), MAX_JSON_BYTES)
    if isinstance(text, bytes):
        n_values = text.count(b",") + text.count(b"[") + text.count(b"{")
    else:
        n_values = text.count(",") + text.count("[") + text.count("{")
    if n_values > MAX_JSON_VALUES:
        raise ValueError(f"{where} holds about {n_values:,} JSON values, more than "
                         f"{MAX_JSON_VALUES:,} (a result file holds a few thousand): corrupt, or "
                         "not a result file")
    try:
        if isinstance(text, bytes):
            text = text.decode("utf-8")
        value = json.loads(text)
    except UnicodeDecodeError as exc:
        raise ValueError(f"{where} is not UTF-8 JSON ({exc})") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{where} is not valid JSON (line {exc.lineno}, column "
                         f"{exc.colno}: {exc.msg}); truncated?") from None
    except RecursionError:
        raise ValueError(f"{where} is not usable JSON: nested too deeply") from None
    except ValueError as exc:  # e.g. an integer beyond Python's 4300-digit conversion limit
        raise ValueError(f"{where} is not usable JSON ({exc})") from None
    if not _depth_ok(value):
        raise ValueError(f"{where} is not usable JSON: nested deeper than {MAX_JSON_DEPTH} "
                         "levels")
    return value


def read_json(p: Path) -> Any:
    """The JSON document in file ``p`` (size checked before reading)."""
    size = p.stat().st_size
    if size > MAX_JSON_BYTES:
        raise over_limit(p, "the JSON file", size, MAX_JSON_BYTES)
    return parse_json(p.read_bytes(), p)
