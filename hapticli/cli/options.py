"""Option types and parsers shared by commands: vectors, planes, lengths with units, fractions."""

from __future__ import annotations

import math
import re

import click
import numpy as np

from hapticli.errors import InputError
from hapticli.meshing.surface import HalfSpace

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


class FiniteFloat(click.FloatRange):
    """A float in a range that is also finite: click's FloatRange lets `nan` through (every comparison with
    it is false) and `inf` past an open end."""

    def convert(self, value, param, ctx):  # type: ignore[override]
        number = super().convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return number


class Vector3(click.ParamType):
    """X,Y,Z as three comma-separated numbers."""

    name = "X,Y,Z"

    def convert(self, value, param, ctx):  # type: ignore[override]
        if isinstance(value, np.ndarray):
            return value
        try:
            v = np.array([float(p) for p in str(value).split(",")])
        except ValueError:
            self.fail(f"'{value}' is not three comma-separated numbers", param, ctx)
        if v.shape != (3,) or not np.isfinite(v).all():
            self.fail(f"'{value}' is not three finite comma-separated numbers", param, ctx)
        return v


class Plane(click.ParamType):
    """A support plane: 'z=0' (axis = offset, object on the positive side) or 'nx,ny,nz,d' (n . x >= d)."""

    name = "PLANE"

    def convert(self, value, param, ctx):  # type: ignore[override]
        if isinstance(value, HalfSpace):
            return value
        text = str(value).replace(" ", "").lower()
        m = re.fullmatch(r"(-?)([xyz])=(.+)", text)
        try:
            if m:
                normal = np.zeros(3)
                normal[_AXES[m.group(2)]] = -1.0 if m.group(1) else 1.0
                return HalfSpace(normal, float(m.group(3)) * normal[_AXES[m.group(2)]])
            parts = [float(p) for p in text.split(",")]
        except ValueError:
            self.fail(f"'{value}' is not a plane like 'z=0' or 'nx,ny,nz,d'", param, ctx)
        if len(parts) != 4 or np.linalg.norm(parts[:3]) == 0:
            self.fail(f"'{value}' is not a plane like 'z=0' or 'nx,ny,nz,d'", param, ctx)
        n = np.array(parts[:3])
        return HalfSpace(n / np.linalg.norm(n), parts[3] / np.linalg.norm(n))
