"""Click option types shared by commands: vectors and planes (the text parsers are hapticli.config.values)."""

from __future__ import annotations

import math

import click
import numpy as np

from hapticli.config.values import parse_plane
from hapticli.errors import InputError
from hapticli.meshing.surface import HalfSpace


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
        try:
            return HalfSpace(*parse_plane(str(value), "plane"))
        except InputError:
            self.fail(f"'{value}' is not a plane like 'z=0' or 'nx,ny,nz,d'", param, ctx)
