"""A ray the planner may choose, with why: the point it expects to touch, the std there, its score."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hapticli.record.plan import ApproachRay


@dataclass(frozen=True)
class Aim:
    ray: ApproachRay
    target: np.ndarray  # (3,) m, base frame: where the ray is expected to meet the surface
    std: float  # m, the posterior std of f at the target (nan before there is a posterior)
    score: float  # the acquisition's score (higher first; nan for the first touches)
    phase: str  # "first": from the region alone; "posterior": chosen on the GPIS

    def fields(self) -> dict[str, object]:
        """The aim as event fields (no NaN: JSON has none)."""
        fields: dict[str, object] = {"phase": self.phase, "target": self.target, "ray_start": self.ray.start}
        fields |= {"direction": self.ray.direction, "max_travel": self.ray.max_travel}
        if np.isfinite(self.score):
            fields |= {"score": self.score, "std": self.std}
        return fields
