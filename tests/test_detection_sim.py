"""Detection on sessions the recorder made on the lock-step bench (tests/support/recorded.py: rays at known
surface points, the world's full ground truth): the batch detector, the streaming detector and the CLI."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from support.recorded import STAIRS_RAYS, BenchSession, record_bench
from support.scoring import score

from hapticli.detection.batch import detect, run_machine
from hapticli.detection.events import EventKind
from hapticli.detection.streaming import ChannelSample, StreamingDetector
from hapticli.hardware.clock import Clock
from hapticli.hardware.sample_clock import FRAME_PERIOD
from hapticli.session.writer import SessionWriter


def write_session(rec: BenchSession, path, imu: bool = True, joints: bool = True) -> None:
    """The recording as a session file, through the session layer's writer."""
    names = [j.name for j in rec.arm.joints]
    with SessionWriter(path, {"arm": {"name": rec.arm.name, "toml": rec.arm.source}}) as w:
        if joints:
            for j in rec.joints:
                w.write_joint_state(j.t, names, j.position, j.velocity)
        if imu:
            for s in rec.imu:
                w.write_imu(s)
        for c in rec.truth:
            t_break = c.t_break if np.isfinite(c.t_break) else rec.imu[-1].t
            w.write_ground_truth(c.t_make, t_break, c.point, c.normal)


# ------------------------------------------------------------------------------------------------ tests
TEST_RAYS = (STAIRS_RAYS[0], STAIRS_RAYS[1], STAIRS_RAYS[3], STAIRS_RAYS[5], STAIRS_RAYS[6])


@pytest.fixture(scope="module")
def rec(tmp_path_factory) -> BenchSession:
    return record_bench(tmp_path_factory.mktemp("bench") / "session.mcap", seed=4, yaw_deg=37.0, rays=TEST_RAYS)


@pytest.fixture(scope="module")
def detection(rec):
    return detect(arm=rec.arm, **rec.arrays())


def _truth(rec: BenchSession):
    return (
        np.array([c.t_make for c in rec.truth]),
        np.array([c.point for c in rec.truth]),
        np.array([c.normal for c in rec.truth]),
        np.array([c.clamped for c in rec.truth]),
    )


def test_batch_detection_finds_every_contact_with_accurate_times_normals_and_points(rec, detection):
    t_make, point, normal, clamped = _truth(rec)
    assert len(t_make) == len(TEST_RAYS)
    sc = score(detection.contacts, t_make, point, normal)
    assert sc.precision == 1.0 and sc.recall == 1.0
    assert np.abs(sc.make_error).max() <= 0.02
    fine = ~clamped[sc.pairs[:, 1]]
    # the fusion error is 1 degree RMS: twice that bounds the median, and every unclamped contact
    assert np.median(np.degrees(sc.normal_error[fine])) <= 2.0
    assert np.degrees(sc.normal_error[fine]).max() <= 3.5
    # link-length errors of 1 mm per link and encoder quantisation: a few millimetres
    assert np.median(sc.position_error[fine]) <= 0.005
    # the contact on the pad's rim (tilt beyond the max bend) is flagged and its confidence cut
    conf = detection.contacts.confidence[sc.pairs[:, 0]]
    assert clamped.sum() == 1
    assert conf[~fine].max() < 0.5 <= conf[fine].min()
    assert [e.at_max_bend for e in detection.estimates] == list(clamped[sc.pairs[np.argsort(sc.pairs[:, 0]), 1]])


def test_the_session_marks_the_true_contacts_on_the_pads_rim(rec):
    """The recorder writes the world's truth with how the pad rested: the one ray beyond the spring's bend
    is the one contact on the rim, in the file as in the world."""
    gt = rec.session.ground_truth
    on_rim = [c.on_rim for c in rec.truth]
    assert sum(on_rim) == 1
    np.testing.assert_array_equal(gt.on_rim, on_rim)
    np.testing.assert_allclose(gt.t_make, [c.t_make for c in rec.truth], atol=1e-9)


def test_alignment_recovers_the_sensor_yaw_and_any_yaw_gives_the_same_contacts(rec, detection):
    yaw = detection.alignment.rotation.as_euler("ZYX")[0]
    assert math.degrees(yaw) == pytest.approx(-37.0, abs=0.5)  # base_R_earth undoes the earth frame's yaw
    extra = Rotation.from_euler("z", np.random.default_rng(99).uniform(-np.pi, np.pi))
    arrays = rec.arrays()
    arrays["orientation"] = (extra * Rotation.from_quat(arrays["orientation"])).as_quat()
    turned = detect(arm=rec.arm, **arrays)
    assert len(turned.contacts) == len(detection.contacts)
    np.testing.assert_allclose(turned.contacts.normals, detection.contacts.normals, atol=1e-9)
    np.testing.assert_allclose(turned.contacts.points, detection.contacts.points, atol=1e-9)
    np.testing.assert_allclose(turned.contacts.t, detection.contacts.t)
    # base_R_earth' = base_R_earth * extra^-1: the estimate absorbs exactly the extra turn
    assert (detection.alignment.rotation.inv() * turned.alignment.rotation * extra).magnitude() < 1e-6


def _stream(rec: BenchSession, detector: StreamingDetector, imu: list | None = None) -> list:
    """Replay the recording in arrival order (joint states and IMU samples interleaved by time); `imu`:
    the same samples with other stamps, arriving in the same order."""
    imu = rec.imu if imu is None else imu
    items = sorted(
        [(j.t, 0, j) for j in rec.joints] + [(s.t, 1, x) for s, x in zip(rec.imu, imu, strict=True)],
        key=lambda x: (x[0], x[1]),
    )
    events = []
    for _, kind, sample in items:
        events += detector.add_joints(sample) if kind == 0 else detector.add_imu(sample)
    return events + detector.finish()


def test_streaming_detector_makes_the_batch_decisions(rec, detection):
    streamed = _stream(rec, StreamingDetector(rec.arm, detection.thresholds, detection.alignment.rotation))
    assert [(e.kind, e.t, e.confirmed) for e in streamed] == [(e.kind, e.t, e.confirmed) for e in detection.events]
    assert run_machine(detection.thresholds, detection.channels) == detection.events


def test_streaming_detector_fires_within_a_few_samples_of_the_true_make(rec):
    """The recorder's own online detector (its alignment from the first free-air samples) stopped the arm."""
    t_make = np.array([c.t_make for c in rec.truth])
    online = rec.online()
    makes = [(e, seen) for e, seen in online if e.kind is EventKind.MAKE]
    confirmed = [m for m, (b, _) in zip(makes, online[1::2], strict=True) if b.confirmed]
    assert len(confirmed) == len(t_make)
    for (m, seen), t in zip(confirmed, t_make, strict=True):
        assert abs(m.t - t) <= 0.02
        assert m.t_decided - t <= FRAME_PERIOD + 1e-6  # decided on the first 100 Hz sample after touching
        # ... and the recorder had it once the joint states one period later were in: within three samples
        assert seen - t <= 3 * FRAME_PERIOD + 1e-6


def _stepped(t: np.ndarray, seed: int = 5, size: float = 0.08) -> np.ndarray:
    """Stamps through a host clock mapping that steps once a second after the first one (refits)."""
    blocks = np.floor((t - t[0]) / 1.0).astype(int)
    steps = np.random.default_rng(seed).uniform(-size, size, blocks.max() + 1)
    steps[0] = 0.0
    return t + steps[blocks]


def test_stepping_imu_stamps_give_the_same_contacts(rec, detection):
    arrays = rec.arrays()
    arrays["t_imu"] = _stepped(arrays["t_imu"])
    gyro = np.array([s.angular_velocity for s in rec.imu])
    seq = np.array([s.seq for s in rec.imu]) % 65536
    rebuilt = detect(arm=rec.arm, **arrays, angular_velocity=gyro, seq=seq)
    assert rebuilt.timebase is not None and rebuilt.timebase.steps >= 5
    assert len(rebuilt.contacts) == len(detection.contacts)
    np.testing.assert_allclose(rebuilt.contacts.t, detection.contacts.t, atol=0.003)
    np.testing.assert_allclose(rebuilt.contacts.normals, detection.contacts.normals, atol=0.01)


def test_a_stamp_stepping_back_does_not_hold_a_contact_and_every_sample_is_reported(rec, detection):
    t = np.array([s.t for s in rec.imu])
    first_break = next(e.t for e in detection.events if e.kind is EventKind.BREAK)
    stamps = np.where(t >= first_break - 0.05, t - 0.5, t)  # the mapping steps back 0.5 s just before a break
    stepped = [replace(s, t=x) for s, x in zip(rec.imu, stamps, strict=True)]
    seen: list[ChannelSample] = []
    detector = StreamingDetector(rec.arm, detection.thresholds, detection.alignment.rotation, on_sample=seen.append)
    streamed = _stream(rec, detector, stepped)  # stamps that lie, arriving in order
    clean = _stream(rec, StreamingDetector(rec.arm, detection.thresholds, detection.alignment.rotation))
    assert [(e.kind, e.confirmed) for e in streamed[:2]] == [(e.kind, e.confirmed) for e in clean[:2]]
    assert abs(streamed[1].t - clean[1].t) < 0.02  # broken when it broke, not 0.5 s later
    assert np.all(np.diff([s.t for s in seen]) >= 0.8 * FRAME_PERIOD - 1e-9)  # the detector's clock never steps back
    assert len(seen) == len(rec.imu)  # thresholds and alignment given: every sample is decided on
    assert [e for s in seen for e in s.events] == streamed[: sum(len(s.events) for s in seen)]
    assert seen[-1] == detector.last
    for s in seen:  # in_contact is the state after the sample: a make opens it, a break closes it
        if s.events:
            assert s.in_contact == (s.events[-1].kind is EventKind.MAKE)


class _ArrivalClock(Clock):
    """The host clock at each frame's arrival: its true time plus a transport latency of 2-60 ms."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += seconds


def test_with_the_host_clock_the_streaming_detector_times_samples_by_device_time(rec, detection):
    """Stamps that step by up to 80 ms each second do not matter when the detector has the arrival clock."""
    t = np.array([s.t for s in rec.imu])
    stepped = [replace(s, t=x) for s, x in zip(rec.imu, _stepped(t), strict=True)]
    latency = 0.002 + np.random.default_rng(8).exponential(0.01, len(t)).clip(0.0, 0.058)
    clock = _ArrivalClock()
    detector = StreamingDetector(rec.arm, detection.thresholds, detection.alignment.rotation, clock=clock)
    items = sorted(
        [(j.t, 0, j) for j in rec.joints] + [(s.t, 1, k) for k, s in enumerate(rec.imu)], key=lambda x: (x[0], x[1])
    )
    streamed = []
    for _, kind, item in items:
        if kind == 0:
            streamed += detector.add_joints(item)
        else:
            clock.t = t[item] + latency[item]
            streamed += detector.add_imu(stepped[item])
    streamed += detector.finish()
    clean = _stream(rec, StreamingDetector(rec.arm, detection.thresholds, detection.alignment.rotation))
    assert [(e.kind, e.confirmed) for e in streamed] == [(e.kind, e.confirmed) for e in clean]
    makes = [e.kind is EventKind.MAKE for e in clean]
    dt = np.abs(np.array([e.t for e in streamed]) - np.array([e.t for e in clean]))
    assert dt[makes].max() <= 0.0025  # the lowest latency, 2 ms, is all that is left
    assert dt.max() <= FRAME_PERIOD + 0.0025  # a release may fall one sample later


# -------------------------------------------------------------------------------------------- the CLI
@pytest.fixture(scope="module")
def session_file(rec):
    return rec.path


def _cli(*args: str):
    from click.testing import CliRunner

    from hapticli.cli.main import cli

    return CliRunner().invoke(cli, [str(a) for a in args])


def _one_line_error(result, *words: str) -> None:
    assert result.exit_code == 2, result.output
    assert isinstance(result.exception, SystemExit)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    for w in words:
        assert w in lines[0]


def test_cli_writes_ply_csv_and_stdout_and_the_plot(rec, session_file, tmp_path):
    from hapticli.io.contacts import read_contacts

    ply, csv, png = tmp_path / "c.ply", tmp_path / "c.csv", tmp_path / "fig.png"
    result = _cli("-v", "detect", session_file, "-o", ply, "--plot", png)
    assert result.exit_code == 0, result.output
    assert "sensor earth -> base: yaw" in result.stderr  # -v reports the alignment
    contacts = read_contacts(ply)
    assert ply.read_bytes().startswith(b"ply\nformat binary_little_endian")
    assert len(contacts) == len(rec.truth)
    t_make = np.array([c.t_make for c in rec.truth])
    np.testing.assert_allclose(contacts.t, t_make, atol=0.02)
    assert ((contacts.confidence > 0) & (contacts.confidence <= 1)).all()
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert _cli("detect", session_file, "-o", csv).exit_code == 0
    checksum, header = csv.read_text().splitlines()[:2]  # hapticli's files carry a CRC-32 comment line first
    assert checksum.startswith("# hapticli crc32 ") and header == "x,y,z,nx,ny,nz,t,confidence"
    np.testing.assert_allclose(read_contacts(csv).points, contacts.points, atol=1e-8)
    stdout = _cli("detect", session_file, "-o", "-")
    assert stdout.exit_code == 0 and stdout.stdout.splitlines()[1] == "x,y,z,nx,ny,nz,t,confidence"
    assert len(stdout.stdout.splitlines()) == 2 + len(contacts)
    # --min-confidence drops the contact whose pad rested on its rim
    strict = tmp_path / "strict.csv"
    assert _cli("detect", session_file, "-o", strict, "--min-confidence", "0.5").exit_code == 0
    assert len(read_contacts(strict)) == len(contacts) - 1


def test_cli_thresholds_by_option(session_file, tmp_path):
    from hapticli.io.contacts import read_contacts

    # an acceleration threshold above every impact and a tilt threshold of 25 degrees leave the contacts of
    # the rays that come in further off the normal than that (all planar rays on flat faces)
    out = tmp_path / "tilt_only.csv"
    result = _cli("detect", session_file, "-o", out, "--accel-threshold", "500", "--tilt-make", "25")
    assert result.exit_code == 0, result.output
    steep = sum(abs(r.tilt_deg) > 25.0 for r in TEST_RAYS)
    assert len(read_contacts(out)) == steep < len(TEST_RAYS)


@pytest.mark.parametrize(
    "args, words",
    [
        (("--tilt-make", "60"), ("maximum bend",)),
        (("--tilt-make", "2", "--tilt-break", "3"), ("above the break",)),
        (("--accel-threshold", "-1"), ("positive",)),
        (("--min-duration", "nan"), ("finite",)),
        (("--min-confidence", "2"), ("min-confidence",)),
    ],
)
def test_cli_refuses_nonsensical_thresholds(session_file, tmp_path, args, words):
    out = tmp_path / "never.ply"
    _one_line_error(_cli("detect", session_file, "-o", out, *args), *words)
    assert not out.exists()


def test_cli_bad_sessions(rec, session_file, tmp_path):
    no_imu, no_joints, cut = tmp_path / "no_imu.mcap", tmp_path / "no_joints.mcap", tmp_path / "cut.mcap"
    write_session(rec, no_imu, imu=False)
    write_session(rec, no_joints, joints=False)
    data = session_file.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    _one_line_error(_cli("detect", no_imu, "-o", tmp_path / "a.ply"), "/fingertip/imu")
    _one_line_error(_cli("detect", no_joints, "-o", tmp_path / "b.ply"), "/joint_states")
    _one_line_error(_cli("detect", cut, "-o", tmp_path / "c.ply"), "hapticli recover")
    _one_line_error(_cli("detect", tmp_path / "missing.mcap", "-o", tmp_path / "d.ply"))


def test_cli_session_without_contact_gives_an_empty_file_and_a_warning(tmp_path):
    from hapticli.io.contacts import read_contacts

    free = record_bench(tmp_path / "free.mcap", seed=2, rays=()).path
    out = tmp_path / "none.ply"
    result = _cli("detect", free, "-o", out)
    assert result.exit_code == 0, result.output
    assert "WARNING: " in result.stderr and "no contact" in result.stderr
    assert len(read_contacts(out)) == 0


def test_samples_before_the_fusion_starts_are_left_out(rec, detection):
    """A BNO055 reports an all-zero quaternion until its fusion runs."""
    arrays = rec.arrays()
    arrays["orientation"][:50] = 0.0
    started = detect(arm=rec.arm, **arrays)
    assert len(started.channels.t) == len(detection.channels.t) - 50
    assert len(started.contacts) == len(detection.contacts)
    cos = np.einsum("ij,ij->i", started.contacts.normals, detection.contacts.normals)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 0.2


def test_touches_shorter_than_two_frames_are_not_resolvable():
    from support.scoring import resolvable

    t_make = np.array([1.0, 2.0, 3.0, 4.0])
    t_break = t_make + np.array([0.008, 0.0199, 0.02, 0.3])
    np.testing.assert_array_equal(resolvable(t_make, t_break), [False, False, True, True])
