"""Values written as text in options and files: lengths with units, fractions, planes.

One parser each, so that `--tau 2mm` on the command line and `tau = "2mm"` in a study file mean the same.
"""

from __future__ import annotations

import re

import numpy as np

from hapticli.errors import InputError

_AXES = {"x": 0, "y": 1, "z": 2}

_UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "µm": 1e-6}
_NUMBER = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_LENGTH = re.compile(rf"^\s*({_NUMBER})\s*(m|cm|mm|um|µm)?\s*$")


def parse_length(text: str, what: str) -> float:
    """'2mm', '0.2 cm', '0.002' (metres) -> metres."""
    match = _LENGTH.match(text)
    if not match:
        raise InputError(f"{what}: {text!r} is not a length (e.g. '2mm', '0.5cm', '0.002')")
    return float(match.group(1)) * _UNITS[match.group(2) or "m"]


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
    positive one, '-z=0' the negative) or 'nx,ny,nz,d' (n normalised)."""
    body = str(text).replace(" ", "").lower()
    bad = InputError(f"{what}: '{text}' is not a plane like 'z=0' or 'nx,ny,nz,d'")
    m = re.fullmatch(r"(-?)([xyz])=(.+)", body)
    try:
        if m:
            normal = np.zeros(3)
            normal[_AXES[m.group(2)]] = -1.0 if m.group(1) else 1.0
            return normal, float(m.group(3)) * normal[_AXES[m.group(2)]]
        parts = [float(p) for p in body.split(",")]
    except ValueError:
        raise bad from None
    if len(parts) != 4 or not np.all(np.isfinite(parts)) or np.linalg.norm(parts[:3]) == 0:
        raise bad
    n = np.array(parts[:3])
    return n / np.linalg.norm(n), parts[3] / np.linalg.norm(n)
