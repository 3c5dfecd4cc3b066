"""Option types shared by commands: vectors, planes."""

from __future__ import annotations

import re

import click
import numpy as np

from hapticli.meshing.surface import HalfSpace

_AXES = {"x": 0, "y": 1, "z": 2}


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
