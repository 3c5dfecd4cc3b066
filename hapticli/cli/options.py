"""Click option types shared by commands: finite numbers, lengths, points and planes (the text parsers are
hapticli.config.values). Light at import: numpy and the meshing layer are imported when a value is
converted, never for --help or shell completion."""

from __future__ import annotations

import math
from typing import Any

import click

from hapticli.config.values import NOT_A_LENGTH, length, parse_plane
from hapticli.errors import InputError


class FiniteFloat(click.FloatRange):
    """A float in a range that is also finite: click's FloatRange lets `nan` through (every comparison with
    it is false) and `inf` past an open end."""

    name = "number"

    def _describe_range(self) -> str:
        return "" if self.min is None and self.max is None else super()._describe_range()

    def convert(self, value, param, ctx):  # type: ignore[override]
        number = super().convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return number


class Length(FiniteFloat):
    """A length, in metres with or without a unit: '0.08', '80mm', '8cm' (every length option takes one).
    Bounds as FloatRange's, in metres."""

    name = "length"

    def convert(self, value, param, ctx):  # type: ignore[override]
        if isinstance(value, str):
            metres = length(value)
            if metres is None:
                self.fail(f"{value!r} {NOT_A_LENGTH}", param, ctx)
            value = metres
        return super().convert(value, param, ctx)


class Point(click.ParamType):
    """X,Y,Z: three comma-separated lengths ('0.1,0,0.05' or '100mm,0,5cm'), as a (3,) array in metres."""

    name = "X,Y,Z"

    def convert(self, value, param, ctx):  # type: ignore[override]
        import numpy as np

        if isinstance(value, np.ndarray):
            return value
        parts = [length(p) for p in str(value).split(",")]
        if len(parts) != 3 or None in parts:
            self.fail(f"'{value}' is not three comma-separated lengths", param, ctx)
        point = np.array(parts, dtype=float)
        if not np.isfinite(point).all():
            self.fail(f"'{value}' is not three finite lengths", param, ctx)
        return point


class Plane(click.ParamType):
    """A support plane: 'z=0' (axis = offset, object on the positive side) or 'nx,ny,nz,d' (n . x >= d);
    the offset a length ('z=5mm')."""

    name = "PLANE"

    def convert(self, value, param, ctx):  # type: ignore[override]
        from hapticli.meshing.surface import HalfSpace

        if isinstance(value, HalfSpace):
            return value
        try:
            return HalfSpace(*parse_plane(str(value), "plane"))
        except InputError:
            self.fail(f"'{value}' is not a plane like 'z=0' or 'nx,ny,nz,d'", param, ctx)


class InputFile(click.Path):
    """A file to read that cannot come from stdin (a session is read by random access, a mesh's format is
    told by its suffix): '-' is refused with that reason instead of being looked for as a file named '-'.
    Takes click.Path's arguments; `what` names the file in the refusal."""

    def __init__(self, what: str, **path_options: Any) -> None:
        super().__init__(**path_options)
        self.what = what

    def convert(self, value, param, ctx):  # type: ignore[override]
        if str(value) == "-":
            self.fail(f"'-' (stdin): {self.what} cannot be read from a stream; name the file", param, ctx)
        return super().convert(value, param, ctx)


def file_metavar(stem: str, suffixes: tuple[str, ...], stream: bool = False) -> str:
    """How every command shows a file option: what it holds and the formats it takes, '-' where it may be
    a stream ('CONTACTS.ply|csv|-')."""
    return f"{stem}.{'|'.join(s.lstrip('.') for s in suffixes)}" + ("|-" if stream else "")
