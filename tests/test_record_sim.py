"""The recorder on the simulated bench, end to end: real CAN/serial code paths, sessions read back.

Each test runs a short simulated session (a few rays, ~10 s wall): a contact, a miss and an unreachable ray
in one plan; the 6-DOF arm on a shared mesh; a drive fault; Ctrl-C during a move; the same seed twice.
The plan tests run on both benches: the emulated one (threads on a scaled clock, CAN and a pty) and the
lock-step one (sim/lockstep.py), which must record the same kind of session.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh
from support.shared import shared_mesh

from hapticli.config.arm import load_arm
from hapticli.errors import HardwareError
from hapticli.record.benches import record_simulated
from hapticli.record.plan import ApproachRay, Plan
from hapticli.record.rays import Outcome, RayOutcome
from hapticli.record.spread import spread_rays
from hapticli.session.reader import load_session, lost_frames
from hapticli.sim.config import load_sim_config
from hapticli.sim.world import object_in_base

REPO = Path(__file__).resolve().parents[1]
TIME_SCALE = 2.0  # below the ~2.5 this 2-core machine sustains, for margin when other tests run too
TILT = np.radians(18.0)


BENCHES = ["emulated", "lockstep"]


def _sim(obj: str = "stairs", seed: int = 0, bench: str = "emulated", arm: str = "planar4"):
    return load_sim_config(
        None,
        seed=seed,
        overrides={"object": {"name": obj}, "time_scale": TIME_SCALE, "lockstep": bench == "lockstep"},
        arm_defaults=load_arm(arm).sim_defaults,
    )


def _record(tmp_path: Path, arm_name: str, sim, plan: Plan, name: str = "s.mcap", during=None):
    path = tmp_path / name
    return path, record_simulated(path, load_arm(arm_name), sim, None, plan, during=during)


def _ray(start, direction, travel=0.05) -> ApproachRay:
    d = np.asarray(direction, dtype=float)
    return ApproachRay(np.asarray(start, dtype=float), d / np.linalg.norm(d), travel, 0.02)


# onto the stairs' top (z = 0.10 at x = 0.225..0.275 with the default placement), 18 degrees off vertical
TOP = _ray([0.25 - 0.03 * np.sin(TILT), 0.0, 0.10 + 0.03 * np.cos(TILT)], [np.sin(TILT), 0.0, -np.cos(TILT)])
# onto the third riser (x = 0.225, z = 0.05..0.10, facing the arm) and the first tread (z = 0.03 at
# x = 0.175..0.20), as the default plan's rays: between these the finger turns by 90 degrees and dives low
RISER = _ray([0.225 - 0.03 * np.cos(TILT), 0.0, 0.075 + 0.03 * np.sin(TILT)], [np.cos(TILT), 0.0, -np.sin(TILT)])
TREAD = _ray([0.19 - 0.03 * np.sin(TILT), 0.0, 0.03 + 0.03 * np.cos(TILT)], [np.sin(TILT), 0.0, -np.cos(TILT)])
MISS = _ray([0.15, 0.0, 0.20], [np.sin(TILT), 0.0, -np.cos(TILT)], travel=0.04)  # free air before the object
FAR = _ray([0.90, 0.0, 0.10], [0.0, 0.0, -1.0])  # out of the planar arm's reach


def _true_contacts_of_recorded(s) -> list[tuple[np.ndarray, np.ndarray]]:
    """For each contact the recorder reported (stamped with the detector's make time), the true contact
    (point, normal) it detected: the one whose interval is nearest, at most the detector's onset window."""
    gt = s.ground_truth
    assert gt is not None
    out = []
    for e in s.events:
        if e.kind == "contact":
            gap = np.maximum(gt.t_make - e.t, 0.0) + np.maximum(e.t - gt.t_break, 0.0)
            k = int(np.argmin(gap))
            assert gap[k] <= 0.1, f"{e.text}: no true contact within 0.1 s of its make"
            out.append((gt.point[k], gt.normal[k]))
    return out


@pytest.mark.parametrize("bench", BENCHES)
def test_frames_lost_before_the_session_are_not_the_sessions(tmp_path: Path, bench: str) -> None:
    """The recorder flushes what the sensor buffered before the session began; frames lost between that and
    the first frame it records are not the session's, as `hapticli info` reads the recorded sequence (a
    bench slow to start filled the emulated line and dropped them: the summary said 11-18 lost, the
    session's frames had no gap). On the lock-step bench the drops fall wholly before the first recorded
    frame; on the emulated one a few frames already on their way may be recorded before the gap."""

    def lose_frames_at_the_start(b) -> None:
        b.clock.sleep(0.05)  # a few frames on the line before the session, which the flush reads
        b.arduino.drop_next(20)

    path, summary = _record(
        tmp_path, "planar4", _sim(bench=bench), Plan((MISS,), 0.02, 0.18, "test"), during=lose_frames_at_the_start
    )
    seq = load_session(path).imu.seq
    assert summary.lost_frames == lost_frames(seq)  # the summary counts what the session holds
    if bench == "lockstep":  # on the emulated bench the pty may still deliver a few frames sent before the drops
        assert lost_frames(seq) == 0


@pytest.mark.parametrize("bench", BENCHES)
def test_contact_miss_and_unreachable_recorded_and_read_back(tmp_path: Path, bench: str) -> None:
    sim = _sim(bench=bench)
    plan = Plan((TOP, MISS, FAR), 0.02, 0.18, "test plan")
    path, summary = _record(tmp_path, "planar4", sim, plan)
    assert (summary.contacts, summary.misses, summary.unreachable) == (1, 1, 1)
    assert summary.fault is None and not summary.stopped

    s = load_session(path)
    kinds = [e.kind for e in s.events]
    for kind in ("start", "ready", "contact", "miss", "unreachable", "end"):
        assert kind in kinds
    assert any(kind == "detector_make" for kind in kinds)
    # the outcomes as fields: which ray, where the pad stopped, why a ray was not tried
    outcome = {e.kind: e.fields for e in s.events if e.kind in ("contact", "miss", "unreachable")}
    assert [outcome[k]["ray"] for k in ("contact", "miss", "unreachable")] == [0, 1, 2]
    contact = next(e for e in s.events if e.kind == "contact")
    assert contact.fields["t_make"] == contact.t and contact.fields["tilt"] > np.radians(6.0)
    np.testing.assert_allclose(contact.fields["pad_position"], TOP.point(contact.fields["travelled"]), atol=1e-3)
    assert outcome["miss"]["travelled"] == pytest.approx(MISS.max_travel, abs=0.002)
    assert "reach" in outcome["unreachable"]["reason"]
    # the recorder stopped on a true contact on the top, where the ray aims, with the top's normal
    ((point, normal),) = _true_contacts_of_recorded(s)
    np.testing.assert_allclose(point, [0.25, 0.0, 0.10], atol=0.006)
    np.testing.assert_allclose(normal, [0.0, 0.0, 1.0], atol=1e-6)
    # streams, frames and metadata
    # every IMU sample the link delivered is in the file; the sequence numbers miss exactly the lost ones
    assert len(s.imu.t) == summary.imu_samples > 500
    seq = np.sort(s.imu.seq)
    assert seq[-1] - seq[0] + 1 - len(seq) == summary.lost_frames
    assert s.joints.names == ("shoulder", "elbow", "wrist", "finger") and len(s.joints.t) > 500
    assert s.topics["/tf"] > 100 and s.topics["/tf_static"] == 1
    assert s.arm().name == "planar4"
    assert s.metadata["sim"]["seed"] == "0" and s.metadata["sim"]["object"] == "stairs"
    assert s.metadata["plan"]["rays"] == "3"
    reference = trimesh.load(trimesh.util.wrap_as_stream(s.reference_mesh), file_type="stl")
    np.testing.assert_allclose(reference.bounds, object_in_base(sim).bounds, atol=1e-6)


def _travel_touches(s) -> list[np.ndarray]:
    """True touches that began outside every ray's approach (from its 'approach' event to its 'retracted'
    event): the pad hitting the object or the table in travel."""
    windows, start = [], None
    for e in s.events:
        if e.kind == "approach":
            start = e.t
        elif e.kind == "retracted" and start is not None:
            windows.append((start, e.t))
            start = None
    gt = s.ground_truth
    assert gt is not None
    return [p for t, p in zip(gt.t_make, gt.point, strict=True) if not any(a <= t <= b for a, b in windows)]


@pytest.mark.parametrize("bench", BENCHES)
def test_travel_between_rays_never_touches_the_object_or_the_table(tmp_path: Path, bench: str) -> None:
    plan = Plan((TOP, RISER, TREAD), 0.02, None, "test plan")  # the safe height from the object's box
    path, summary = _record(tmp_path, "planar4", _sim(bench=bench), plan)
    assert summary.unreachable == 0 and summary.fault is None
    s = load_session(path)
    assert [e.kind for e in s.events].count("approach") == 3
    assert _travel_touches(s) == []
    assert summary.contacts == 3
    assert float(s.metadata["plan"]["toml"].split("safe_height = ")[1].split()[0]) > 0.10 + 0.03


def test_arm6_explores_a_shared_mesh(tmp_path: Path) -> None:
    """On the lock-step bench: six drive threads and the Arduino on two cores cannot keep a scaled clock."""
    mesh_path = shared_mesh("YcbMustardBottle.stl")
    sim = _sim(str(mesh_path), bench="lockstep", arm="arm6")
    assert sim.object.position[0] == 0.32  # arm6's own [sim] table
    arm = load_arm("arm6")
    plan = spread_rays(object_in_base(sim), arm, 3)
    path, summary = _record(tmp_path, "arm6", sim, plan)
    # every ray the travel planner can reach ends in a contact (for one of these three it finds no straight
    # travel: see the 100-contact numbers in docs/benchmarks.md)
    assert summary.contacts == 3 - summary.unreachable >= 2 and summary.misses == 0 and summary.fault is None
    s = load_session(path)
    # the halt never pulls the pad back off a shallow contact: no make without a lasting tilt, no brief touch
    assert not [e.text for e in s.events if e.kind == "unconfirmed"]
    assert np.all(s.ground_truth.t_break - s.ground_truth.t_make > 0.08)
    assert len(s.joints.names) == 6
    reference = trimesh.load(trimesh.util.wrap_as_stream(s.reference_mesh), file_type="stl")
    points = np.array([p for p, _ in _true_contacts_of_recorded(s)])
    _, distance, _ = trimesh.proximity.closest_point(reference, points)
    assert np.all(distance < 0.002)  # the recorder stopped on the object, not in free air


@pytest.mark.parametrize("bench", BENCHES)
def test_drive_fault_stops_the_arm_and_keeps_the_session(tmp_path: Path, bench: str) -> None:
    def fault_soon(b) -> None:  # 4 s in: wall time on the real-time bench, simulated time in lock-step
        if bench == "lockstep":
            b.clock.every(1e3, lambda _t: b.drives[1].inject_fault(), first=b.clock.now() + 4.0)
        else:
            threading.Timer(4.0, b.drives[1].inject_fault).start()

    plan = Plan((TOP, TOP, TOP), 0.02, 0.18, "test plan")
    path, summary = _record(tmp_path, "planar4", _sim(bench=bench), plan, during=fault_soon)
    assert isinstance(summary.fault, HardwareError)
    assert "node 2" in str(summary.fault)
    s = load_session(path)
    assert any(e.kind == "fault" for e in s.events)
    assert len(s.joints.t) > 100 and len(s.imu.t) > 100


def test_same_seed_gives_the_same_contacts(tmp_path: Path) -> None:
    plan = Plan((TOP,), 0.02, 0.18, "test plan")
    paths = [_record(tmp_path, "planar4", _sim(seed=7), plan, f"s{k}.mcap")[0] for k in range(2)]
    sessions = [load_session(p) for p in paths]
    a, b = (_true_contacts_of_recorded(s) for s in sessions)
    assert len(a) == len(b) == 1
    for (pa, na), (pb, nb) in zip(a, b, strict=True):
        np.testing.assert_allclose(pa, pb, atol=0.0015)  # where the pad touched, to sampling jitter
        np.testing.assert_allclose(na, nb, atol=1e-9)
    assert sessions[0].metadata["sim"] == sessions[1].metadata["sim"]  # the same true arm, noise, object
    contacts = [[e.fields["ray"] for e in s.events if e.kind == "contact"] for s in sessions]
    assert contacts[0] == contacts[1] == [0]


@pytest.mark.parametrize("bench", [["--time-scale", str(TIME_SCALE)], ["--lockstep"]], ids=BENCHES)
def test_sigint_during_a_move_leaves_a_complete_session(tmp_path: Path, bench: list[str]) -> None:
    out = tmp_path / "s.mcap"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "hapticli", "record", "--sim", "stairs", "--contacts", "4", *bench, "-o", str(out)],
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    try:
        assert proc.stderr is not None
        for line in proc.stderr:  # the first ray done: the arm is on its way to the second
            if "ray 1/4" in line:
                break
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "stopped by SIGINT" in err
    s = load_session(out)
    kinds = [e.kind for e in s.events]
    assert "stopped" in kinds and "end" in kinds
    assert kinds.count("contact") >= 1


def test_lockstep_same_seed_gives_the_same_session_sample_for_sample(tmp_path: Path) -> None:
    plan = Plan((TOP, MISS), 0.02, 0.18, "test plan")
    sessions = [
        load_session(_record(tmp_path, "planar4", _sim(seed=7, bench="lockstep"), plan, f"s{k}.mcap")[0])
        for k in range(2)
    ]
    a, b = sessions
    assert len(a.imu.t) == len(b.imu.t) > 500 and len(a.joints.t) == len(b.joints.t) > 500
    np.testing.assert_array_equal(a.imu.t, b.imu.t)
    np.testing.assert_array_equal(a.imu.orientation, b.imu.orientation)
    np.testing.assert_array_equal(a.imu.linear_acceleration, b.imu.linear_acceleration)
    np.testing.assert_array_equal(a.joints.t, b.joints.t)
    np.testing.assert_array_equal(a.joints.position, b.joints.position)
    events = [[(e.kind, e.text, e.fields) for e in s.events if e.kind != "end"] for s in sessions]  # 'end': wall time
    assert events[0] == events[1]


def test_lockstep_sensor_unplugged_stops_the_arm_and_keeps_the_session(tmp_path: Path) -> None:
    """A pulled cable at a known simulated instant: the fault is reported and everything before it kept."""

    def unplug_at_5s(bench) -> None:
        bench.clock.every(5.0, lambda _t: bench.sensor.unplug(), first=bench.clock.now() + 5.0)

    plan = Plan((TOP, TOP, TOP), 0.02, 0.18, "test plan")
    path, summary = _record(tmp_path, "planar4", _sim(bench="lockstep"), plan, during=unplug_at_5s)
    assert isinstance(summary.fault, HardwareError)
    assert "connection lost" in str(summary.fault)
    s = load_session(path)
    assert any(e.kind == "fault" for e in s.events)
    assert 400 < len(s.imu.t) <= 501  # 100 Hz for 5 simulated seconds, nothing after the cable was pulled
    assert s.imu.t[-1] - s.imu.t[0] <= 5.0 + 1e-6


def test_a_halt_keeps_the_pad_on_a_shallow_contact(tmp_path: Path) -> None:
    """A ray onto the bottle's shoulder (arm6, object at 0.25): halting at the reported position plus the
    braking distance put the set-point behind the pad, which the drives then pulled back off the surface
    after 43 ms. The halt leads by the state's age and a count, so the pad stays pressed until the retract."""
    mesh_path = shared_mesh("YcbMustardBottle.stl")
    sim = load_sim_config(None, seed=0, overrides={"object": {"name": str(mesh_path), "position": [0.25, 0.0]}})
    arm = load_arm("arm6")
    spread = spread_rays(object_in_base(sim), arm, 100, 0)
    plan = dataclasses.replace(spread, rays=(spread.rays[12],))
    path, summary = _record(tmp_path, "arm6", sim, plan)
    assert summary.contacts == 1
    gt = load_session(path).ground_truth
    assert len(gt.t_make) == 1 and gt.t_break[0] - gt.t_make[0] > 0.2


class _AfterAMiss:
    """A planner that looks at what the rays found: MISS first, and TOP only once MISS has missed."""

    origin = "test planner"
    planned = 2

    def __init__(self) -> None:
        self.seen: list[list[RayOutcome]] = []

    def travel_height(self) -> float:
        return 0.18

    def next_ray(self, outcomes, events):
        self.seen.append(list(outcomes))
        events("choice", f"ray {len(outcomes)}", ray=len(outcomes))  # its own decisions go into the session
        if not outcomes:
            return MISS
        if len(outcomes) == 1 and outcomes[0].kind is Outcome.MISS:
            return TOP
        return None


def test_a_planner_chooses_each_ray_from_the_outcomes_so_far(tmp_path: Path) -> None:
    planner = _AfterAMiss()
    path, summary = _record(tmp_path, "planar4", _sim(bench="lockstep"), planner)
    assert (summary.contacts, summary.misses, summary.planned) == (1, 1, 2)
    assert [len(s) for s in planner.seen] == [0, 1, 2]
    miss, contact = planner.seen[-1]
    assert (miss.kind, miss.index, contact.kind, contact.index) == (Outcome.MISS, 0, Outcome.CONTACT, 1)
    start, end = miss.free_segment()  # the free air the pad crossed: the whole ray
    np.testing.assert_allclose(start, MISS.start)
    np.testing.assert_allclose(end, MISS.point(MISS.max_travel), atol=0.002)
    np.testing.assert_allclose(contact.pad_position, TOP.point(contact.travelled), atol=1e-3)
    s = load_session(path)
    assert s.metadata["plan"] == {"origin": "test planner", "rays": "2"}
    made = next(e for e in s.events if e.kind == "contact")
    assert made.t == pytest.approx(contact.make_time, abs=1e-6) and made.fields["ray"] == 1
    assert [e.fields["ray"] for e in s.events if e.kind == "choice"] == [0, 1, 2]
    np.testing.assert_allclose(made.fields["point"], contact.point)  # the tool's estimate, live
    assert contact.normal[2] > 0.9  # TOP meets the stairs' top face
