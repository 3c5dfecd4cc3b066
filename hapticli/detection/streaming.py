"""The contact detector online: fed IMU and joint samples as they arrive, for `record`'s guarded moves.

Same channels (channels.py), same decision logic (events.ContactStateMachine), same threshold derivation
(thresholds.py) and alignment estimate (alignment.py) as the batch detector; only the bookkeeping of a
stream lives here. An IMU sample is evaluated as soon as joint states up to one joint period after its
time have arrived (the arm's own acceleration is differenced over +- one period; joint TPDOs come every
10 ms, so a make fires 10-20 ms after the sample that shows it), so the channels use the same interpolated
joint states as the batch detector; if the joints go quiet for longer than `max_joint_lag`, the last
joint state is held.

IMU times: a sample's stamp steps at every refit of the host's clock mapping, and a stamp stepping back
by more than break_hold held a contact open until the stamps caught up again (live only: a replay sorted
by stamps never steps back). So the detector times IMU samples on a clock that never goes back
(hardware.sample_clock.FrameClock, which decides sample time at every stage).

Before free-air statistics exist: with `thresholds` and `alignment` given, it decides from the first
sample; otherwise it first collects `warmup` seconds of samples (the sensor must hang free and, ideally,
the arm be still), estimates what is missing from them, and only then starts deciding (`ready`).
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from hapticli.config.arm import ArmConfig
from hapticli.detection.alignment import Alignment, estimate_alignment
from hapticli.detection.channels import (
    TipPoses,
    acceleration_step,
    arm_acceleration,
    arm_motion_known,
    contact_acceleration,
    interpolate_joints,
    joint_speed,
    pad_velocity,
    sensor_in_base,
    tilt_angles,
    tip_poses,
    valid_samples,
)
from hapticli.detection.events import ContactEvent, ContactStateMachine
from hapticli.detection.thresholds import Thresholds, robust_noise, thresholds_from_noise
from hapticli.hardware.sample_clock import FrameClock

if TYPE_CHECKING:
    from hapticli.hardware.clock import Clock
    from hapticli.samples import ImuSample, JointSample

# s of still free-air samples before deciding, when thresholds/alignment must be estimated: the BNO055's
# fusion error wanders with a correlation time of about half a second, a shorter look underestimates it
DEFAULT_WARMUP = 3.0
MAX_JOINT_LAG = 0.15  # s: evaluate an IMU sample with held joints if no newer joint sample came by then


@dataclass(frozen=True)
class ChannelSample:
    """One evaluated IMU sample: what the state machine saw and decided (for `record`'s guard, dwell and log)."""

    t: float  # s, on the detector's frame clock
    accel: float  # m/s^2, contact acceleration
    tilt: float  # rad
    joint_speed: float  # rad/s
    in_contact: bool  # after this sample
    events: tuple[ContactEvent, ...]  # what this sample caused
    R_tip: np.ndarray  # (3, 3) the fingertip's orientation (base frame) from the joints at the sample's time
    p_tip: np.ndarray  # (3,) m, the fingertip's position
    R_sensor: np.ndarray  # (3, 3) the sensor's measured orientation in the base frame


class JointHistory:
    """The last `size` joint states (t, q, qdot, pad velocity) as contiguous arrays: the detector reads a
    window of them at every IMU sample, which from a deque of tuples meant copying them into arrays each
    time. Appends fill a buffer of twice the size; when it is full the newest `size` move to its front."""

    def __init__(self, dof: int, size: int = 64) -> None:
        self.size = size
        self._t = np.empty(2 * size)
        self._q = np.empty((2 * size, dof))
        self._qdot = np.empty((2 * size, dof))
        self._v = np.empty((2 * size, 3))
        self._n = 0

    def __len__(self) -> int:
        return min(self._n, self.size)

    def append(self, t: float, q: np.ndarray, qdot: np.ndarray, v_pad: np.ndarray) -> None:
        if self._n == len(self._t):
            for a in (self._t, self._q, self._qdot, self._v):
                a[: self.size] = a[self._n - self.size : self._n]
            self._n = self.size
        self._t[self._n], self._q[self._n], self._qdot[self._n], self._v[self._n] = t, q, qdot, v_pad
        self._n += 1

    @property
    def newest_time(self) -> float:
        return float(self._t[self._n - 1])

    def since(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Views (t, q, qdot, v_pad) of the states from the last one at or before t on (all if none is)."""
        lo = self._n - len(self)
        first = lo + max(0, int(np.searchsorted(self._t[lo : self._n], t)) - 1)
        return self._t[first : self._n], self._q[first : self._n], self._qdot[first : self._n], self._v[first : self._n]


class StreamingDetector:
    """Make/break events from a live stream.

        det = StreamingDetector(arm)                 # or thresholds=..., alignment=... to skip warm-up
        bus.subscribe(det.add_joints)
        for s in link.read(timeout):                 # ImuSample
            for event in det.add_imu(s):
                if event.kind is EventKind.MAKE: stop the arm

    Both add_* methods are thread-safe and return the events that the new sample released (a joint sample
    can release IMU samples that waited for it); `on_event`, if given, is called for each of them too, and
    `on_sample` with a ChannelSample for every IMU sample evaluated once deciding (both under the
    detector's lock: they must not call back into the detector). `last` holds the newest
    ChannelSample. With the host `clock` that the samples arrive on (the recorder's), IMU
    samples are timed by their device time and the lowest transport latency instead of their stamps.
    A make event is decided at the IMU sample where a threshold is crossed (event.t_decided; event.t is the
    estimated touch, the start of the rising edge) and returned as soon as the joint states one period
    later are in. A break event says with `confirmed` whether the contact was real (tilted, or resting
    after an impact spike, for at least min_duration) or chatter, a bump, or the arm's own acceleration.
    """

    def __init__(
        self,
        arm: ArmConfig,
        thresholds: Thresholds | None = None,
        alignment: Rotation | None = None,
        *,
        warmup: float = DEFAULT_WARMUP,
        max_joint_lag: float = MAX_JOINT_LAG,
        on_event: Callable[[ContactEvent], None] | None = None,
        on_sample: Callable[[ChannelSample], None] | None = None,
        clock: Clock | None = None,
    ) -> None:
        self.arm = arm
        self._thresholds = None if thresholds is None else thresholds.validated(arm.sensor.max_bend)
        self._alignment = None if alignment is None else Alignment(alignment, 0.0, 0, 0)
        self.warmup = warmup
        self.max_joint_lag = max_joint_lag
        self.on_event = on_event
        self.on_sample = on_sample
        self._clock = FrameClock(clock)
        self._lock = threading.Lock()
        # (t, q, qdot, pad velocity) of the last joint states: enough for interpolation and the difference
        self._joints = JointHistory(arm.dof)
        self._step = acceleration_step(arm)
        self._delay = (thresholds or Thresholds()).sensor_delay
        self._pending: deque[tuple[float, ImuSample]] = deque()  # (frame-clock time, sample)
        # warm-up samples: (t, orientation, linear acceleration, arm acceleration, poses)
        self._warm: list[tuple[float, np.ndarray, np.ndarray, np.ndarray, TipPoses]] = []
        self._t_warm: float | None = None
        self._machine: ContactStateMachine | None = None
        self.events: list[ContactEvent] = []
        self.last: ChannelSample | None = None  # the newest evaluated sample
        if self._thresholds is not None and self._alignment is not None:
            self._machine = ContactStateMachine(self._thresholds)

    @property
    def ready(self) -> bool:
        """True once the detector decides (thresholds and alignment known)."""
        return self._machine is not None

    @property
    def in_contact(self) -> bool:
        return self._machine is not None and self._machine.in_contact

    @property
    def thresholds(self) -> Thresholds | None:
        return self._thresholds

    @property
    def alignment(self) -> Alignment | None:
        return self._alignment

    def add_joints(self, sample: JointSample) -> list[ContactEvent]:
        with self._lock:
            q = np.array(sample.position, dtype=float)
            qdot = np.array(sample.velocity, dtype=float)
            self._joints.append(float(sample.t), q, qdot, pad_velocity(self.arm, q, qdot)[0])
            return self._drain()

    def add_imu(self, sample: ImuSample) -> list[ContactEvent]:
        """Feed one IMU sample; one without a fusion output (zero quaternion) is ignored."""
        if not valid_samples(sample.orientation, sample.linear_acceleration)[0]:
            return []
        with self._lock:
            self._pending.append((self._clock.time(sample), sample))
            return self._drain()

    def finish(self) -> list[ContactEvent]:
        """End of the stream: evaluate what still waits (held joints) and close an open contact."""
        with self._lock:
            events = self._drain(force=True)
            if self._machine is not None:
                events += self._emit(self._machine.finish())
            return events

    def _drain(self, force: bool = False) -> list[ContactEvent]:
        """Evaluate the waiting IMU samples whose joint states (up to t + one period) have arrived."""
        events: list[ContactEvent] = []
        while self._pending and self._joints:
            t_s, s = self._pending[0]
            t_last = self._joints.newest_time
            newest = self._pending[-1][0]
            if not (t_last >= t_s + self._step or force or newest - t_last > self.max_joint_lag):
                break
            self._pending.popleft()
            events += self._evaluate(t_s, s)
        return events

    def _evaluate(self, t_s: float, s: ImuSample) -> list[ContactEvent]:
        t = np.array([t_s])
        # only the joint states from the last one at or before the earliest time the channels look at
        # (t - delay - step) on: the same interpolation brackets as the whole history
        tj, q, qdot, v_pad = self._joints.since(t_s - self._delay - self._step)
        q_t, qdot_t = interpolate_joints(tj, q, t), interpolate_joints(tj, qdot, t)
        poses = tip_poses(self.arm, q_t)
        speed = float(joint_speed(qdot_t)[0])
        a_arm = arm_acceleration(tj, v_pad, t, self._step, self._delay)
        if self._machine is None:
            self._t_warm = t[0] if self._t_warm is None else self._t_warm
            self._warm.append(
                (t[0], np.asarray(s.orientation, float), np.asarray(s.linear_acceleration, float), a_arm[0], poses)
            )
            if t[0] - self._t_warm >= self.warmup:
                self._finish_warmup()
            return []
        R_sensor = sensor_in_base(self._alignment.rotation, s.orientation)
        tilt = float(tilt_angles(self.arm, poses, R_sensor)[0])
        # held joints (they lag more than max_joint_lag) leave the arm's own acceleration unknown, as a gap does
        known = arm_motion_known(tj, t, self._step, self._delay)[0] and tj[-1] >= t[0] + self._step
        accel = float(contact_acceleration(s.linear_acceleration, R_sensor, a_arm)[0]) if known else 0.0
        events = self._emit(self._machine.update(t[0], accel, tilt, speed))
        in_contact = self._machine.in_contact
        pose = (poses.R_tip[0], poses.p_tip[0], R_sensor[0])
        self.last = ChannelSample(t[0], accel, tilt, speed, in_contact, tuple(events), *pose)
        if self.on_sample is not None:
            self.on_sample(self.last)
        return events

    def _finish_warmup(self) -> None:
        orient = np.stack([w[1] for w in self._warm])
        poses = TipPoses.concatenate([w[4] for w in self._warm])
        if self._alignment is None:
            self._alignment = estimate_alignment(orient, poses.neutral)
        if self._thresholds is None:
            R_sensor = sensor_in_base(self._alignment.rotation, orient)
            tilt = tilt_angles(self.arm, poses, R_sensor)
            lin = np.stack([w[2] for w in self._warm])
            accel = contact_acceleration(lin, R_sensor, np.stack([w[3] for w in self._warm]))
            self._thresholds = thresholds_from_noise(robust_noise(accel), robust_noise(tilt)).validated(
                self.arm.sensor.max_bend
            )
        self._machine = ContactStateMachine(self._thresholds)
        self._warm.clear()

    def _emit(self, events: list[ContactEvent]) -> list[ContactEvent]:
        self.events.extend(events)
        if self.on_event is not None:
            for e in events:
                self.on_event(e)
        return events
