"""Exploring an unknown object: rays chosen from the GPIS posterior, inside a region and nothing else."""

from hapticli.record.explore.planner import ExplorePlanner
from hapticli.record.explore.region import Region

__all__ = ["ExplorePlanner", "Region"]
