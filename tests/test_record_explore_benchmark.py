"""benchmarks/exploration.py's choice of shapes: `--shapes` runs the ones named, and names the others."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import exploration


def test_shapes_runs_only_the_ones_named_a_mesh_by_its_stem() -> None:
    every = exploration.shapes(False)
    chosen = exploration.shapes(False, ["halfpipe", "torus"])
    assert [Path(s).stem for s, _ in chosen] == ["halfpipe", "torus"]
    assert chosen == [pair for pair in every if Path(pair[0]).stem in ("halfpipe", "torus")]
    jobs = exploration.jobs(False, 2, 0.002, ["explore"], ["stairs"])
    assert {(j.shape, j.arm, j.method) for j in jobs} == {("stairs", "planar4", "explore")} and len(jobs) == 2


def test_an_unknown_shape_is_refused_naming_the_shapes() -> None:
    with pytest.raises(SystemExit, match=r"--shapes: no shape torsu .*torus"):
        exploration.shapes(False, ["torsu"])
