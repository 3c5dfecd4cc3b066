"""Detected contacts against a simulated session's ground truth: precision, recall and errors.

A detection matches a true contact when their make times are within `tolerance`; pairs are taken
greedily by the smallest time difference, one to one. The errors are those of the matched pairs.

A true touch shorter than two sensor frames (`resolvable`) cannot be a detected contact: one sample or
none falls inside it, and the detector requires a minimum contact duration against chatter by design.
Such brushes (the pad grazing the surface as the arm halts or retracts) are counted, and reported, apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hapticli.io.contacts import Contacts

MATCH_TOLERANCE = 0.1  # s between detected and true make times for a match
CONFIDENT = 0.5  # the errors are also given over contacts at least this confident (pad not on its rim)
MIN_RESOLVABLE = 0.02  # s: two frames at the BNO055's 100 Hz


def resolvable(t_make: np.ndarray, t_break: np.ndarray, min_duration: float = MIN_RESOLVABLE) -> np.ndarray:
    """Mask of the true touches long enough to be detected as contacts at all."""
    return (np.asarray(t_break, float) - np.asarray(t_make, float)) >= min_duration


@dataclass(frozen=True)
class Score:
    detected: int
    truth: int
    pairs: np.ndarray  # (K,2) int: (detection index, truth index)
    make_error: np.ndarray  # (K,) s, detected minus true make time
    normal_error: np.ndarray  # (K,) rad
    position_error: np.ndarray  # (K,) m, distance
    position_error_normal: np.ndarray  # (K,) m, signed, along the true normal (+ = outside the surface)
    confidence: np.ndarray  # (K,) the matched detections' confidence (NaN if the contacts have none)

    @property
    def matched(self) -> int:
        return len(self.pairs)

    @property
    def precision(self) -> float:
        return self.matched / self.detected if self.detected else (1.0 if self.truth == 0 else 0.0)

    @property
    def recall(self) -> float:
        return self.matched / self.truth if self.truth else 1.0

    def summary(self) -> dict[str, float]:
        """The numbers the benchmark table prints (NaN where there is no matched pair)."""

        def stat(values: np.ndarray, f, scale: float) -> float:
            return float(f(values)) * scale if len(values) else math.nan

        abs_make = np.abs(self.make_error)
        sure = self.confidence >= CONFIDENT
        return {
            "precision": self.precision,
            "recall": self.recall,
            "make_err_median_ms": stat(abs_make, np.median, 1e3),
            "make_err_max_ms": stat(abs_make, np.max, 1e3),
            "normal_err_median_deg": stat(self.normal_error, np.median, 180 / math.pi),
            "normal_err_p90_deg": stat(self.normal_error, lambda v: np.percentile(v, 90), 180 / math.pi),
            "confident": float(sure.sum()),
            "normal_err_confident_median_deg": stat(self.normal_error[sure], np.median, 180 / math.pi),
            "pos_err_confident_median_mm": stat(self.position_error[sure], np.median, 1e3),
            "pos_err_median_mm": stat(self.position_error, np.median, 1e3),
            "pos_err_p90_mm": stat(self.position_error, lambda v: np.percentile(v, 90), 1e3),
            "pos_err_normal_median_mm": stat(self.position_error_normal, np.median, 1e3),
        }


def match_by_time(t_detected: np.ndarray, t_true: np.ndarray, tolerance: float = MATCH_TOLERANCE) -> np.ndarray:
    """One-to-one (detection, truth) index pairs with |dt| <= tolerance, nearest first."""
    dt = np.abs(np.asarray(t_detected, float)[:, None] - np.asarray(t_true, float)[None, :])
    cand = np.argwhere(dt <= tolerance)
    order = np.argsort(dt[cand[:, 0], cand[:, 1]], kind="stable")
    used_d: set[int] = set()
    used_t: set[int] = set()
    pairs = []
    for i, j in cand[order]:
        if i not in used_d and j not in used_t:
            used_d.add(int(i))
            used_t.add(int(j))
            pairs.append((int(i), int(j)))
    return np.array(sorted(pairs), dtype=int).reshape(-1, 2)


def score(
    contacts: Contacts,
    t_make: np.ndarray,
    point: np.ndarray,
    normal: np.ndarray,
    tolerance: float = MATCH_TOLERANCE,
) -> Score:
    """Score detected contacts (with times) against true make times, points and unit normals."""
    if contacts.t is None:
        raise ValueError("contacts without times cannot be matched to ground truth")
    point = np.asarray(point, float).reshape(-1, 3)
    normal = np.asarray(normal, float).reshape(-1, 3)
    pairs = match_by_time(contacts.t, t_make, tolerance)
    i, j = pairs[:, 0], pairs[:, 1]
    n_true = normal[j]
    n_true = n_true / np.linalg.norm(n_true, axis=1, keepdims=True) if len(j) else n_true
    n_det = contacts.normals[i] / np.linalg.norm(contacts.normals[i], axis=1, keepdims=True) if len(i) else n_true
    diff = contacts.points[i] - point[j]
    return Score(
        detected=len(contacts),
        truth=len(t_make),
        pairs=pairs,
        make_error=contacts.t[i] - np.asarray(t_make, float)[j],
        normal_error=np.arccos(np.clip(np.einsum("ij,ij->i", n_det, n_true), -1.0, 1.0)),
        position_error=np.linalg.norm(diff, axis=1),
        position_error_normal=np.einsum("ij,ij->i", diff, n_true),
        confidence=np.full(len(i), np.nan) if contacts.confidence is None else contacts.confidence[i],
    )
