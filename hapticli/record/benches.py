"""A bench wired to the recorder: the session file opened with its metadata, the detector, the rays run.

Real and simulated hardware both come to record_session with a JointBus, a SensorLink and a Clock; a
simulation adds its truth source, reference mesh and 'sim' metadata. record_simulated brings up the bench a
sim file describes and records on it: `hapticli record --sim` and the paper study (many sessions in one
process) both record through it, so a study's session is exactly what the command writes for the same
seed. The file is written in place (SessionWriter): a run that is stopped or meets a hardware fault still
ends with a complete, readable file of everything recorded; one that recorded no sample leaves none.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import trimesh

from hapticli.config.arm import ArmConfig
from hapticli.detection.streaming import StreamingDetector
from hapticli.detection.thresholds import Thresholds
from hapticli.hardware.clock import Clock
from hapticli.hardware.joints import JointBus
from hapticli.hardware.sensor import SensorLink
from hapticli.record.plan import Plan
from hapticli.record.rays import RaySource
from hapticli.record.reach import STANDOFF
from hapticli.record.recorder import Recorder
from hapticli.record.settings import RecordSettings, RecordSummary
from hapticli.record.stopping import StopRequest
from hapticli.record.streams import TruthSource
from hapticli.session.writer import SessionWriter

if TYPE_CHECKING:
    from hapticli.sim.bench import SimulatedBench
    from hapticli.sim.config import SimConfig


def session_metadata(
    arm: ArmConfig, rays: RaySource, settings: RecordSettings, sim: dict[str, str] | None = None
) -> dict[str, dict[str, str]]:
    """Metadata records: the arm file, the sensor mounting, the plan (a fixed one as its plan file), the
    recorder settings (and the sim). The tool version is added by the writer."""
    s = arm.sensor
    records = {
        "arm": {"name": arm.name, "toml": arm.source, **({"urdf": arm.urdf} if arm.urdf is not None else {})},
        "sensor": {
            "port": s.port,
            "baudrate": str(s.baudrate),
            "spring_length": repr(s.spring_length),
            "max_bend_deg": repr(float(np.degrees(s.max_bend))),
            "mount_rpy": repr(s.mount_rpy.tolist()),
            "face_axis": repr(s.face_axis.tolist()),
        },
        "plan": {"origin": rays.origin, "rays": str(rays.planned)},
        "record": {k: repr(v) for k, v in asdict(settings).items()},
    }
    if isinstance(rays, Plan):
        records["plan"]["toml"] = rays.to_toml()
    if sim is not None:
        records["sim"] = sim
    return records


def record_session(
    path: str | Path,
    arm: ArmConfig,
    joints: JointBus,
    sensor: SensorLink,
    clock: Clock,
    plan: RaySource,
    *,
    settings: RecordSettings | None = None,
    sim_metadata: dict[str, str] | None = None,
    truth: TruthSource | None = None,
    reference_stl: bytes | None = None,
    stop: StopRequest | None = None,
    report: Callable[[str], None] | None = None,
    replace: bool = False,
) -> RecordSummary:
    """Record the rays of `plan` (a fixed Plan, or a planner choosing each ray from the outcomes so far) into
    the session file at `path`; the summary says how it went (and carries a fault). With a reference mesh
    (the simulated object) a Plan without its own safe height travels over the object's bounding box. An
    existing file at `path` is refused unless `replace`, and replaced only by a session that recorded
    samples: a run that fails before its first one leaves it untouched."""
    settings = settings or RecordSettings()
    if reference_stl is not None and isinstance(plan, Plan):
        reference = trimesh.load(trimesh.util.wrap_as_stream(reference_stl), file_type="stl")
        plan = plan.with_object(float(reference.bounds[1, 2]), STANDOFF)
    metadata = session_metadata(arm, plan, settings, sim_metadata)
    with SessionWriter(path, metadata, replace=replace) as writer:
        if reference_stl is not None:
            writer.attach_reference(reference_stl)
        # fixed thresholds for guarded moves (the detector's documented defaults): thresholds derived from a
        # few seconds of a still arm's noise would fire on the arm's own motion; the alignment is estimated
        detector = StreamingDetector(
            arm, Thresholds(), warmup=settings.detector_warmup, max_joint_lag=settings.max_joint_lag
        )
        recorder = Recorder(
            arm, joints, sensor, writer, clock, detector, settings=settings, truth=truth, stop=stop, report=report
        )
        summary = recorder.run(plan)
        writer.close(keep=writer.samples)
        return summary


def record_simulated(
    path: str | Path,
    arm: ArmConfig,
    sim: SimConfig,
    mesh: trimesh.Trimesh | None,
    plan: RaySource,
    *,
    stop: StopRequest | None = None,
    report: Callable[[str], None] | None = None,
    during: Callable[[SimulatedBench], None] | None = None,
    replace: bool = False,
) -> RecordSummary:
    """Record `plan` on the bench `sim` describes, with `mesh` (base frame; None: the sim file's object)
    as the object, into `path` (an existing file there only if `replace`, see record_session). `during` is
    handed the bench before the recording starts (to inject a fault at some time, or to keep the world's
    full ground truth)."""
    from hapticli.sim.bench import simulated_bench  # the simulator only for simulated sessions

    settings = RecordSettings(retract_speed=sim.retract_speed)
    with simulated_bench(arm, sim, mesh=mesh) as bench:
        if during is not None:
            during(bench)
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
