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


def test_a_kept_session_rescores_to_the_rows_it_gave_and_an_unkept_one_is_gone(tmp_path: Path) -> None:
    job = exploration.Job("explore", "halfpipe", "planar4", 1, 5)
    rows = exploration.run(job, str(tmp_path), keep=True)
    session = tmp_path / "explore_halfpipe_1.mcap"
    assert [r["touches"] for r in rows] == [5] and rows[0]["chamfer_pct"] > 0
    assert exploration.rescore(session) == rows  # the same session, detected and scored again
    assert exploration.kept_sessions([tmp_path], ["explore"], ["halfpipe"], 2) == [session]
    for methods, seeds in ((["spread"], 3), (["explore"], 1)):  # another method; seeds below 1 only
        with pytest.raises(SystemExit, match="--rescore: no kept sessions"):
            exploration.kept_sessions([tmp_path], methods, None, seeds)
    elsewhere = tmp_path / "unkept"
    elsewhere.mkdir()
    timed = ("record_s", "next_ray_s")  # the only fields a second recording may change
    again = exploration.run(job, str(elsewhere))
    assert [{k: v for k, v in r.items() if k not in timed} for r in again] == [
        {k: v for k, v in r.items() if k not in timed} for r in rows
    ]
    assert not list(elsewhere.iterdir())
