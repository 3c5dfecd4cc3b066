"""The recording thread: every IMU sample and joint state written as it arrives, /tf, and the live detector.

One thread reads the sensor link and the joint states the bus delivered, in time order: each joint state is
written (and every `tf_period` the arm's links as /tf), each IMU sample is written, and both are fed to the
StreamingDetector. A make event during a guarded move (or the pad tilting past the make threshold while a
contact begun in travel is still open) sets the move's Guard, which the plan thread polls. The thread's
state lives here and nowhere else; the plan thread reads it (latest channels, the pad's last motion) and
raise_failure() hands it what the thread met.
"""

from __future__ import annotations

import contextlib
import math
import threading
from collections import deque
from types import TracebackType
from typing import Protocol

import numpy as np

from hapticli.config.arm import ArmConfig
from hapticli.detection.events import ContactEvent, EventKind
from hapticli.detection.streaming import ChannelSample, StreamingDetector
from hapticli.detection.thresholds import robust_noise
from hapticli.errors import HardwareError, OutputError
from hapticli.hardware.clock import Clock
from hapticli.hardware.joints import JointBus
from hapticli.hardware.sensor import SensorLink
from hapticli.hardware.sequence import SequenceTracker
from hapticli.kinematics.chain import link_poses
from hapticli.kinematics.rotations import matrix_quat_xyzw
from hapticli.kinematics.spring import pad_pose
from hapticli.record.events import EventLog, channels_fields, channels_text
from hapticli.record.settings import RecordSettings
from hapticli.samples import ImuSample, JointSample
from hapticli.session.schema import BASE_FRAME, IMU_FRAME
from hapticli.session.writer import SessionWriter

SETTLE_SIGMAS = 5.0  # the settle threshold is at least this many free-air gyro sigmas above its median

# t_make, t_break, point (3,), normal (3,), whether the pad rested on its rim
TrueContact = tuple[float, float, np.ndarray, np.ndarray, bool]


class TruthSource(Protocol):
    """True contacts from a simulation."""

    def drain(self) -> list[TrueContact]:
        """Contacts that have ended since the last call."""

    def finish(self) -> list[TrueContact]:
        """Contacts that have ended, and an open one closed now (the end of the session)."""


def tf_transforms(arm: ArmConfig, q: np.ndarray) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """The arm's links and fingertip in the base frame, as /tf transforms (each a child of the base)."""
    names = [f"{j.name}_link" for j in arm.joints] + ["fingertip"]
    R, p = link_poses(arm, q)
    return [(BASE_FRAME, name, pos, quat) for name, pos, quat in zip(names, p, matrix_quat_xyzw(R), strict=True)]


def sensor_mount_transform(arm: ArmConfig) -> tuple[str, str, np.ndarray, np.ndarray]:
    """The unbent sensor body in the fingertip frame, for /tf_static."""
    R, p = pad_pose(arm.sensor, np.eye(3), np.zeros(3))
    return ("fingertip", IMU_FRAME, p, matrix_quat_xyzw(R))


class Guard:
    """The contact a guarded move stops for: armed by the plan thread, set by the recording thread."""

    def __init__(self) -> None:
        self._touched = threading.Event()
        self.since = math.inf  # session time since which detector events count
        self.make_time = 0.0  # the detector's make time of the contact
        self.make_sample: ChannelSample | None = None  # the channels that decided it

    def arm(self, t: float) -> None:
        self.since = t
        self._touched.clear()

    @property
    def touched(self) -> bool:
        return self._touched.is_set()

    def touch(self, t: float, sample: ChannelSample | None) -> None:
        self.make_time = t
        self.make_sample = sample
        self._touched.set()


class RecordingStreams:
    """The recording thread and its state; a context manager: entering starts it (frames queued before are
    dropped: a serial port buffers them from the moment it opens, they would arrive all at once, stale),
    leaving stops it and writes what is still queued, then closes the detector and the truth."""

    def __init__(
        self,
        arm: ArmConfig,
        joints: JointBus,
        sensor: SensorLink,
        writer: SessionWriter,
        clock: Clock,
        detector: StreamingDetector,
        settings: RecordSettings,
        truth: TruthSource | None = None,
    ) -> None:
        self.arm, self.joints, self.sensor, self.writer, self.clock = arm, joints, sensor, writer, clock
        self.detector = detector
        self.settings = settings
        self.truth = truth
        self.guard = Guard()
        self.events = EventLog(writer, clock)
        self.settle_rate = settings.settle_rate  # rad/s, raised by settle_threshold() to the free-air noise
        self.last_motion_t = -math.inf  # the last IMU sample whose angular speed was above the settle rate
        # the session's frames by their sequence numbers, from the first one written (its `received` is the
        # number of IMU samples): what the sensor buffered before the session is flushed, and a gap after it
        # is not the session's (`hapticli info` counts the recorded sequence the same way)
        self.frames = SequenceTracker()
        self.joint_count = 0
        self._names = tuple(j.name for j in arm.joints)
        self._joint_queue: deque[JointSample] = deque()
        self._warm_gyro: list[float] = []
        self._last_tf = -math.inf
        self._quit = threading.Event()
        self._fault: HardwareError | None = None
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None

    def __enter__(self) -> RecordingStreams:
        self.sensor.read(0.0)
        self.joints.subscribe(self._joint_queue.append)
        self._thread = threading.Thread(target=self._loop, name="recorder-streams", daemon=True)
        self._thread.start()
        self.writer.write_tf(self.clock.now(), [sensor_mount_transform(self.arm)], static=True)
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._quit.set()
        if self._thread is not None:
            self._thread.join()
        with contextlib.suppress(OutputError):  # a writer that failed says so again when it is closed
            with contextlib.suppress(HardwareError):
                self._drain(self.sensor.read(0.0))
            self._drain([])
            self.detector.finish()
            if self.truth is not None:
                for contact in self.truth.finish():
                    self.writer.write_ground_truth(*contact)

    @property
    def latest(self) -> ChannelSample | None:
        """The detector's newest evaluated sample."""
        return self.detector.last

    def raise_failure(self) -> None:
        """Raise what the recording thread met: a hardware fault, or a bug (which must not pass silently)."""
        if self._fault is not None:
            raise self._fault
        if isinstance(self._error, OutputError):  # the session cannot be written: not a bug
            raise self._error
        if self._error is not None:
            raise RuntimeError("recording thread failed") from self._error

    def settle_threshold(self) -> float:
        """Once the detector is ready: the settle rate, at least SETTLE_SIGMAS free-air gyro sigmas above
        the warm-up's median (robust), so that the sensor's own noise never reads as motion."""
        if self._warm_gyro:
            noise = robust_noise(np.array(self._warm_gyro))
            self.settle_rate = max(self.settings.settle_rate, noise.median + SETTLE_SIGMAS * noise.sigma)
        return self.settle_rate

    # -- the thread ----------------------------------------------------------------------------------

    def _loop(self) -> None:
        try:
            while not self._quit.is_set():
                self._drain(self.sensor.read(0.02))
        except HardwareError as exc:
            self._fault = exc
        except Exception as exc:  # a bug must not pass silently in a thread
            self._error = exc

    def _drain(self, imu: list[ImuSample]) -> None:
        """Write and detect the samples that arrived, in time order (joints first at equal times); write
        finished true contacts."""
        joints = []
        while self._joint_queue:
            joints.append(self._joint_queue.popleft())
        stream: list[tuple[float, int, ImuSample | JointSample]] = [(s.t, 0, s) for s in joints]
        stream += [(s.t, 1, s) for s in imu]
        stream.sort(key=lambda e: (e[0], e[1]))
        for _, kind, sample in stream:
            if kind == 0:
                self._on_joints(sample)  # type: ignore[arg-type]
            else:
                self._on_imu(sample)  # type: ignore[arg-type]
        if self.truth is not None:
            for contact in self.truth.drain():
                self.writer.write_ground_truth(*contact)

    def _on_joints(self, s: JointSample) -> None:
        self.writer.write_joint_state(s.t, self._names, s.position, s.velocity)
        self.joint_count += 1
        if s.t - self._last_tf >= self.settings.tf_period:
            self.writer.write_tf(s.t, tf_transforms(self.arm, np.asarray(s.position, dtype=float)))
            self._last_tf = s.t
        self._on_events(self.detector.add_joints(s))

    def _on_imu(self, s: ImuSample) -> None:
        self.writer.write_imu(s)
        self.frames.add(s.seq)
        rate = float(np.linalg.norm(s.angular_velocity))
        if not self.detector.ready:
            self._warm_gyro.append(rate)
        elif rate > self.settle_rate:
            self.last_motion_t = s.t
        self._on_events(self.detector.add_imu(s))

    def _on_events(self, events: list[ContactEvent]) -> None:
        guard = self.guard
        for e in events:
            last = self.detector.last
            confirmed = {"confirmed": e.confirmed} if e.kind is EventKind.BREAK else {}
            self.events(
                f"detector_{e.kind}",
                f"at t={e.t:.3f} s{channels_text(last)}" + (f", confirmed {e.confirmed}" if confirmed else ""),
                e.t_decided,
                at=e.t,
                seen=self.clock.now(),  # when the recorder learned of it: the live detector's latency
                **channels_fields(last),
                **confirmed,
            )
            if e.kind is EventKind.MAKE and e.t >= guard.since and not guard.touched:
                guard.touch(e.t, self.detector.last)
        last = self.detector.last
        thresholds = self.detector.thresholds
        if (
            last is not None
            and thresholds is not None
            and last.t >= guard.since
            and last.tilt > thresholds.tilt_make
            and not guard.touched
        ):
            # the state machine may still be in a contact that began during travel (no new make edge):
            # the pad tilting beyond the make threshold during the guarded move is contact all the same
            guard.touch(last.t, last)
