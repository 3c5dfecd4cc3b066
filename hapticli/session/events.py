"""The recorder's events with machine-readable fields, as rcl_interfaces/msg/Log messages on /events.

Why Log and not diagnostic_msgs/DiagnosticStatus key-values: /events is a timeline that people read, and
every ROS tool shows a Log as one (Foxglove's Log panel, rqt_console, `ros2 topic echo`), where a
DiagnosticArray panel keeps only the newest status of each name; sessions recorded before fields existed
read the same way. KeyValue holds strings only; JSON keeps numbers, booleans and vectors typed and is
parsed by the standard library.

So a Log's `name` is the event's kind and its `msg` the human text on one line, followed, when the event
has fields, by a newline and the fields as one JSON object:

    ray 3: contact made (|a| 6.4 m/s^2, tilt 18.0 deg) after 32.3 mm; pad (unbent) at [...] m
    {"ray": 3, "t_make": 8.615, "travelled": 0.0323, "pad_position": [0.2333, 0.0, 0.0977], ...}

The text never holds a newline (encode_message joins its lines), so the first newline always starts the
fields. A Log from another tool whose message does not end in a JSON object reads as text, without fields.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

Fields = Mapping[str, Any]


@dataclass(frozen=True)
class Event:
    """One /events message: when (s, session clock), what kind, the text people read, the fields programs
    read (numbers, strings, booleans, lists of numbers; empty for events without any)."""

    t: float
    kind: str
    text: str
    fields: Fields = field(default_factory=dict)


def _plain(value: Any) -> Any:
    """A JSON value for a field: arrays as (nested) lists, numpy scalars as Python numbers, NaN as null."""
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise TypeError(f"event field value {value!r} is not a number, string, boolean or array")


def encode_message(text: str, fields: Fields | None = None) -> str:
    """The Log `msg` of an event: its text on one line, then its fields as JSON (if any)."""
    line = " ".join(text.splitlines())
    if not fields:
        return line
    return line + "\n" + json.dumps(_plain(fields), allow_nan=False)


def decode_message(msg: str) -> tuple[str, dict[str, Any]]:
    """(text, fields) of a Log `msg`; a message without a JSON object after its first line has no fields."""
    text, newline, rest = msg.partition("\n")
    if newline and rest.startswith("{"):
        try:
            fields = json.loads(rest)
        except ValueError:
            fields = None
        if isinstance(fields, dict):
            return text, fields
    return msg, {}
