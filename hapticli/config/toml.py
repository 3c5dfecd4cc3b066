"""Reading TOML files and typed values from them, with errors that say where the problem is.

Strict: a key a table may not have is an error with the closest known key (a typo must not fall back to a
default silently), and every number read is finite (`inf` and `nan` are valid TOML, never a valid setting).
`where` names the file and the table in every message: 'arm.toml: joints[2]'.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hapticli.errors import ConfigError


def read_toml(path: str | Path) -> tuple[dict[str, Any], str]:
    """Parse a TOML file; return the table and the text (kept for session metadata)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: cannot read: {exc}") from None
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:  # message carries "(at line L, column C)"
        raise ConfigError(f"{p}: TOML error: {exc}") from None


def check_keys(table: Mapping[str, Any], allowed: Iterable[str], where: str) -> None:
    """Refuse the first key of `table` that is not in `allowed`, suggesting the closest allowed one."""
    allowed = list(allowed)
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
            hint = f"did you mean '{close[0]}'?" if close else f"known: {', '.join(sorted(allowed))}"
            raise ConfigError(f"{where}: unknown key '{key}' ({hint})")


def in_range(
    value: float, where: str, low: float | None = None, high: float | None = None, *, open_low: bool = False
) -> float:
    """`value` if it lies in [low, high] (or (low, high] with open_low); else an error naming `where`."""
    if (low is not None and (value <= low if open_low else value < low)) or (high is not None and value > high):
        above = None if low is None else f"{'>' if open_low else '>='} {low:.12g}"
        below = None if high is None else f"<= {high:.12g}"
        raise ConfigError(f"{where}: must be {' and '.join(filter(None, (above, below)))}, got {value!r}")
    return value


def get(table: Mapping[str, Any], key: str, where: str, kind: type | tuple[type, ...], default: Any = ...) -> Any:
    """table[key] checked against `kind`; `where` names the table in the error (e.g. 'joints[2]')."""
    if key not in table:
        if default is ...:
            raise ConfigError(f"{where}: missing key '{key}'")
        return default
    value = table[key]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        name = kind.__name__ if isinstance(kind, type) else "/".join(k.__name__ for k in kind)
        raise ConfigError(f"{where}.{key}: expected {name}, got {value!r}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{where}.{key}: must be a finite number, got {value!r}")
    return value


def get_vector(table: Mapping[str, Any], key: str, where: str, size: int, default: Any = ...) -> np.ndarray:
    """A list of `size` numbers as a float array."""
    value = get(table, key, where, list, default)
    if len(value) != size or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        raise ConfigError(f"{where}.{key}: expected {size} numbers, got {value!r}")
    if not all(math.isfinite(v) for v in value):
        raise ConfigError(f"{where}.{key}: expected {size} finite numbers, got {value!r}")
    return np.asarray(value, dtype=float)
