"""The option tables of a study file ([variant.NAME], [detect], [evaluate]), checked and made plain.

A table names the library's own parameters (ReconstructOptions fields, Thresholds fields, the evaluation
settings), not command-line flags. Values are checked on the client before any work starts and kept as
plain JSON data (lengths in metres, planes as [nx, ny, nz, d]): that data is what the cache keys hash and
what the workers turn back into library objects.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Mapping
from dataclasses import fields
from typing import Any

import numpy as np

from hapticli.config.values import parse_fraction, parse_length, parse_plane
from hapticli.detection.thresholds import Thresholds
from hapticli.errors import ConfigError, InputError
from hapticli.evaluation.reference import SUPPORT_BAND, Reference
from hapticli.evaluation.result import EvaluationSettings
from hapticli.evaluation.support import AxisPlane, SupportPlane
from hapticli.gpis.hyper import Hyper
from hapticli.meshing.surface import HalfSpace
from hapticli.reconstruction import ReconstructOptions

Check = Callable[[Any, str], Any]


def unknown_key(key: str, known: list[str], where: str) -> ConfigError:
    """'unknown key' with the nearest known key, if one is close."""
    near = difflib.get_close_matches(key, known, n=1)
    hint = f" (did you mean '{near[0]}'?)" if near else f" (known: {', '.join(sorted(known))})"
    return ConfigError(f"{where}: unknown key '{key}'{hint}")


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _positive(value: Any, where: str) -> float:
    if _number(value, where) <= 0:
        raise ConfigError(f"{where}: must be positive, got {value!r}")
    return float(value)


def _length(value: Any, where: str) -> float:
    """A length in metres: a number, or text with a unit ('2mm')."""
    try:
        metres = parse_length(value, where) if isinstance(value, str) else _number(value, where)
    except InputError as exc:
        raise ConfigError(str(exc)) from None
    if not metres > 0:
        raise ConfigError(f"{where}: must be a positive length, got {value!r}")
    return metres


def _plane(value: Any, where: str) -> list[float]:
    if not isinstance(value, str):
        raise ConfigError(f"{where}: expected a plane like 'z=0', got {value!r}")
    try:
        normal, offset = parse_plane(value, where)
    except InputError as exc:
        raise ConfigError(str(exc)) from None
    return [*normal.tolist(), float(offset)]


def _section(value: Any, where: str) -> list[float]:
    plane = _plane(value, where)
    try:
        AxisPlane.from_half_space(HalfSpace(np.array(plane[:3]), plane[3]))
    except InputError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return plane


def _of(kind: type) -> Check:
    def check(value: Any, where: str) -> Any:
        if isinstance(value, bool) != (kind is bool) or not isinstance(value, kind):
            raise ConfigError(f"{where}: expected {kind.__name__}, got {value!r}")
        return value

    return check


def _count(least: int) -> Check:
    def check(value: Any, where: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise ConfigError(f"{where}: expected an integer >= {least}, got {value!r}")
        return value

    return check


def _points(value: Any, where: str) -> list[list[float]]:
    if not isinstance(value, list) or not all(isinstance(p, list) and len(p) == 3 for p in value):
        raise ConfigError(f"{where}: expected a list of [x, y, z] points, got {value!r}")
    return [[_number(v, where) for v in p] for p in value]


def _fraction(value: Any, where: str) -> float:
    try:
        return parse_fraction(value if isinstance(value, str) else repr(_number(value, where)), where)
    except InputError as exc:
        raise ConfigError(str(exc)) from None


def _field_check(f: Any) -> Check:
    """The type check of a ReconstructOptions or Hyper field (lengths and planes by name); the values are
    checked by ReconstructOptions.check, the library's own."""
    special = {
        "support": _plane,
        "interior": _points,
        "depth": _length,
        "length_scale": _length,
        "value_noise": _length,
    }
    if f.name in special:
        return special[f.name]
    return {"bool": _of(bool), "bool | None": _of(bool), "int": _count(0), "str": _of(str)}.get(f.type, _number)


# a variant's keys: the fields of ReconstructOptions, with Hyper's (kernel, margin, ...) beside them
RECONSTRUCT: dict[str, Check] = {
    f.name: _field_check(f) for cls in (ReconstructOptions, Hyper) for f in fields(cls) if f.name != "hyper"
}
DETECT: dict[str, Check] = {f.name: _number for f in fields(Thresholds)} | {"min_confidence": _fraction}
EVALUATE: dict[str, Check] = {
    "samples": _count(1),
    "seed": _count(0),
    "tau": _length,
    "tau_relative": _fraction,
    "support": _plane,
    "support_band": lambda v, w: 0.0 if v == 0 else _length(v, w),
    "plane": _section,
    "profile_samples": _count(2),
}


def checked(table: Any, schema: Mapping[str, Check], where: str) -> dict[str, Any]:
    """The table's values checked against the schema, as plain data (keys in the schema's order)."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: expected a table, got {table!r}")
    for key in table:
        if key not in schema:
            raise unknown_key(key, list(schema), where)
    return {key: schema[key](table[key], f"{where}.{key}") for key in schema if key in table}


def reconstruct_plain(variant: Mapping[str, Any]) -> dict[str, Any]:
    """Every ReconstructOptions and Hyper field (defaults filled in) as plain data: two spellings of the
    same options are one cache key."""
    defaults = ReconstructOptions()
    plain = {
        name: getattr(defaults.hyper if name in Hyper.__dataclass_fields__ else defaults, name) for name in RECONSTRUCT
    }
    return plain | {"support": None, "interior": []} | dict(variant)


def _half_space(plain: list[float]) -> HalfSpace:
    return HalfSpace(np.array(plain[:3]), float(plain[3]))


def reconstruct_options(plain: Mapping[str, Any]) -> ReconstructOptions:
    """ReconstructOptions from reconstruct_plain's data."""
    hyper = Hyper(**{name: plain[name] for name in Hyper.__dataclass_fields__})
    rest = {k: v for k, v in plain.items() if k not in Hyper.__dataclass_fields__}
    return ReconstructOptions(
        **{
            **rest,
            "hyper": hyper,
            "support": None if plain["support"] is None else _half_space(plain["support"]),
            "interior": [np.array(p, dtype=float) for p in plain["interior"]],
        }
    )


def checked_variant(table: Any, where: str) -> dict[str, Any]:
    """A [variant.NAME] table checked by the library's own checks (ReconstructOptions.check)."""
    variant = checked(table, RECONSTRUCT, where)
    try:
        reconstruct_options(reconstruct_plain(variant)).check()
    except InputError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return variant


def evaluation_settings(plain: Mapping[str, Any], reference: Reference) -> EvaluationSettings:
    """EvaluationSettings against a session's reference, with `hapticli evaluate`'s session defaults: its
    table as support plane, its planar arm's plane as section plane."""
    plane, support = plain.get("plane"), plain.get("support")
    band = plain.get("support_band", SUPPORT_BAND)
    return EvaluationSettings(
        **{k: plain[k] for k in ("samples", "seed", "tau", "tau_relative", "profile_samples") if k in plain},
        support=SupportPlane(reference.table if support is None else _half_space(support), band),
        plane=reference.arm_plane if plane is None else AxisPlane.from_half_space(_half_space(plane)),
    )
