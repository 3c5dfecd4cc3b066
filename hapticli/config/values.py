"""Values written as text in options and files: lengths with units, fractions, planes.

One parser each, so that `--tau 2mm` on the command line and `tau = "2mm"` in a study file mean the same.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

from hapticli.errors import InputError

if TYPE_CHECKING:
    import numpy as np

_AXES = {"x": 0, "y": 1, "z": 2}

_UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "µm": 1e-6}
_NUMBER = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_LENGTH = re.compile(rf"^\s*({_NUMBER})\s*(m|cm|mm|um|µm)?\s*$")


NOT_A_LENGTH = "is not a length (e.g. '80mm', '8cm', or '0.08' in metres)"


def length(text: str) -> float | None:
    """'80mm', '8 cm', '0.08' (metres) -> metres; None if `text` is not a length."""
    match = _LENGTH.match(text)
    return float(match.group(1)) * _UNITS[match.group(2) or "m"] if match else None


def parse_length(text: str, what: str) -> float:
    """length(text), or an error naming `what`."""
    metres = length(text)
    if metres is None:
        raise InputError(f"{what}: {text!r} {NOT_A_LENGTH}")
    return metres


def parse_fraction(text: str, what: str) -> float:
    """'1%' or '0.01' -> 0.01, in (0, 1]."""
    body = text.strip()
    scale = 0.01 if body.endswith("%") else 1.0
    try:
        value = float(body.rstrip("%")) * scale
    except ValueError:
        raise InputError(f"{what}: {text!r} is not a fraction (e.g. '1%' or '0.01')") from None
    if not 0.0 < value <= 1.0:
        raise InputError(f"{what}: {text!r} must lie in (0, 100%]")
    return value


def parse_plane(text: str, what: str) -> tuple[np.ndarray, float]:
    """A plane as the half-space n . x >= d, (unit n, d): 'z=0' (axis = offset, the kept side is the
    positive one, '-z=0' the negative) or 'nx,ny,nz,d' (n normalised); the offset a length ('z=5mm')."""
    import numpy as np  # here, not at import: the CLI reads this module for --help

    body = str(text).replace(" ", "").lower()
    bad = InputError(f"{what}: '{text}' is not a plane like 'z=0' or 'nx,ny,nz,d'")
    m = re.fullmatch(r"(-?)([xyz])=(.+)", body)
    try:
        if m:
            normal = np.zeros(3)
            normal[_AXES[m.group(2)]] = -1.0 if m.group(1) else 1.0
            return normal, parse_length(m.group(3), what) * normal[_AXES[m.group(2)]]
        *direction, offset = body.split(",")
        parts = [float(p) for p in direction] + [parse_length(offset, what)]
    except (ValueError, InputError):
        raise bad from None
    if len(parts) != 4 or not np.all(np.isfinite(parts)) or np.linalg.norm(parts[:3]) == 0:
        raise bad
    n = np.array(parts[:3])
    return n / np.linalg.norm(n), parts[3] / np.linalg.norm(n)
