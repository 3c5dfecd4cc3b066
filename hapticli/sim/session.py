"""One simulated recording: the sim file's object planned for and recorded on its bench.

`hapticli record --sim` and the paper study (benchmarks/paper.py, many sessions in one process) both
record through here, so a study's session is exactly what the command writes for the same seed.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import trimesh

from hapticli.config.arm import ArmConfig
from hapticli.record.plan import Plan
from hapticli.record.recorder import RecordSettings, RecordSummary
from hapticli.record.session import record_session
from hapticli.record.stopping import StopRequest
from hapticli.sim.bench import simulated_bench
from hapticli.sim.config import SimConfig


def record_simulated(
    path: str | Path,
    arm: ArmConfig,
    sim: SimConfig,
    mesh: trimesh.Trimesh,
    plan: Plan,
    *,
    stop: StopRequest | None = None,
    report: Callable[[str], None] | None = None,
    replace: bool = False,
) -> RecordSummary:
    """Record `plan` on the bench `sim` describes, with `mesh` (base frame) as the object, into `path`
    (an existing file there only if `replace`, see record_session)."""
    settings = RecordSettings(retract_speed=sim.retract_speed)
    with simulated_bench(arm, sim, mesh=mesh) as bench:
        return record_session(
            path,
            arm,
            bench.joints,
            bench.sensor,
            bench.clock,
            plan,
            settings=settings,
            sim_metadata=bench.metadata(),
            truth=bench.truth,
            reference_stl=bench.reference_stl(),
            stop=stop,
            report=report,
            replace=replace,
        )
