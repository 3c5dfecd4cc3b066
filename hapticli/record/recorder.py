"""The exploration loop: guarded moves along a plan's rays, recording everything into a session.

The recorder only knows the small hardware interfaces (JointBus, SensorLink, Clock), the session writer
and the contact detector, so it drives a real arm and the simulated bench through the same code. Per ray:
the travel to its start (straight pad legs via the plan's safe height, hapticli.record.travel) and
inverse kinematics along the whole ray are solved first (an unreachable ray is skipped and logged, not a
crash, and the arm does not move), then the travel, a short still pause in free air, then the guarded
approach (events 'approach' at its start and 'retracted' at its end bracket the time the pad may touch):
joint set-points streamed along the straight line at the ray's slow speed
while the StreamingDetector watches the live IMU and joint streams; on a make event the arm brakes to a
halt, dwells until the sensor has settled, and the contact counts if the pad stayed tilted the way the
detector confirms contacts (otherwise the approach goes on: an impact without contact); then it retracts
along the ray. Reaching the ray's maximum travel without contact is a miss. A recording thread writes
every IMU sample and joint state (plus /tf) as they arrive and feeds the detector; the plan thread only
moves the arm and writes events.

A stop request (Ctrl-C, SIGTERM) halts the arm, retracts along the ray when it was on one (a second request
skips that), and returns; a HardwareError halts the arm as far as it still answers and returns it in the
summary. Either way everything recorded so far is in the session, whose owner then closes it.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from hapticli.config.arm import ArmConfig
from hapticli.detection.events import EventKind
from hapticli.detection.streaming import StreamingDetector
from hapticli.errors import HardwareError, OutputError
from hapticli.hardware.clock import Clock
from hapticli.hardware.joints import JointBus, JointSample
from hapticli.hardware.sensor import ImuSample, SensorLink
from hapticli.kinematics.chain import Unreachable, forward, link_poses
from hapticli.kinematics.rotations import matrix_quat_xyzw
from hapticli.kinematics.spring import pad_pose
from hapticli.record.path import MAX_JOINT_STEP, PATH_STEP, JointPath, RayPath, solve_ray
from hapticli.record.plan import ApproachRay, Plan
from hapticli.record.stopping import StopRequest
from hapticli.record.travel import plan_travel
from hapticli.session.schema import BASE_FRAME, IMU_FRAME
from hapticli.session.writer import SessionWriter


@dataclass(frozen=True)
class RecordSettings:
    """How the arm moves between and along rays (session-clock seconds, SI units)."""

    travel_speed: float = 0.9  # fraction of each joint's max velocity for joint-space moves
    travel_speed_pad: float = 0.25  # m/s of the pad on the straight legs between rays
    retract_speed: float = 0.05  # m/s back along a ray after a contact or a miss
    tick: float = 0.01  # s between checks of the plan thread
    free_air_pause: float = 0.2  # s still at each ray's start: free-air samples for the earth->base alignment
    settle_rate: float = 0.05  # rad/s: the pad has settled once |angular velocity| stays below this ...
    settle_time: float = 0.2  # ... for this long (longer than the detector's minimum contact duration)
    max_dwell: float = 1.0  # s: give up waiting for the pad to settle
    free_wait: float = 0.3  # s to wait at a ray's start for the detector to leave a contact begun in travel
    detector_warmup: float = 3.0  # s of still free-air samples for the detector's noise and alignment: the
    # fusion error wanders slowly (BNO055: ~1 deg over ~0.5 s), a shorter look underestimates it
    max_joint_lag: float = 0.15  # s an IMU sample may wait for the joint state of its time (TPDOs can come
    # late on a busy host; evaluating with held joints during a move would read as a tilt)
    warmup_timeout: float = 10.0  # s for the detector's free-air warm-up before the first move
    move_margin: float = 3.0  # s beyond the expected duration before a move counts as stalled
    tf_period: float = 0.02  # s between /tf messages (joint states are all written)
    position_tolerance_counts: int = 3  # encoder counts: a joint within this of its set-point has arrived


MIN_JOINT_SPEED = 0.02  # rad/s: a joint that barely moves on a segment must still close its residual error
MAX_UNCONFIRMED = 3  # makes without tilt (impacts, the arm's own jerks) after which a ray is given up
SET_POINT_LEAD = 0.3  # s of travel that the set-point is ahead of the pad: the drives never reach it and
# brake before the next one comes (a stop-and-go is an acceleration the detector could take for an impact)
TRAVEL_LEAD = 0.1  # s: unguarded moves keep their set-points closer, so the pad stays near its line
MAX_CHORD = 0.2  # rad any joint may be from an unguarded move's next set-point: a host too busy to send
# set-points in time slows the move down instead of cutting a long joint-space chord off the pad's line
TRAVEL_SET_POINT_PERIOD = 0.05  # s between an unguarded move's set-points at most: each is several SDO
# transfers per drive, and a host busy with them starves the sensor stream (the catch-up velocities keep
# the joints together between them)
RAMP_TIME = 0.15  # s over which a streamed move reaches its speed: a step to full speed would be an
# acceleration spike of its own, which the detector could take for an impact


def _ramped_distance(speed: float, elapsed: float) -> float:
    """Distance covered after `elapsed` s when the speed rises linearly over RAMP_TIME, then stays (with
    speed 1: how far along its own timing a streamed move should be)."""
    if elapsed < RAMP_TIME:
        return 0.5 * speed * elapsed * elapsed / RAMP_TIME
    return speed * (elapsed - 0.5 * RAMP_TIME)


class TruthSource(Protocol):
    """True contacts from a simulation, (t_make, t_break, point (3,), normal (3,)) each."""

    def drain(self) -> list[tuple[float, float, np.ndarray, np.ndarray]]:
        """Contacts that have ended since the last call."""

    def finish(self) -> list[tuple[float, float, np.ndarray, np.ndarray]]:
        """Contacts that have ended, and an open one closed now (the end of the session)."""


@dataclass
class RecordSummary:
    planned: int
    contacts: int = 0
    misses: int = 0
    unreachable: int = 0
    stopped: str = ""  # the signal that stopped the plan early, or ""
    fault: HardwareError | None = None
    session_seconds: float = 0.0
    wall_seconds: float = 0.0
    imu_samples: int = 0
    joint_samples: int = 0
    lost_frames: int = 0

    def line(self) -> str:
        """The progress line: contacts made of planned, misses, elapsed."""
        return (
            f"contacts {self.contacts}/{self.planned}, misses {self.misses}, "
            f"unreachable {self.unreachable}, elapsed {self.wall_seconds:.1f} s "
            f"(session {self.session_seconds:.1f} s)"
        )


class _Stopped(Exception):
    """Internal: a stop request seen by the plan thread."""


def _channels_text(last: tuple[float, float, float] | None) -> str:
    """The detector's channels at its newest sample, for event texts."""
    return "" if last is None else f" (|a| {last[1]:.1f} m/s^2, tilt {np.degrees(last[2]):.1f} deg)"


def tf_transforms(arm: ArmConfig, q: np.ndarray) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """The arm's links and fingertip in the base frame, as /tf transforms (each a child of the base)."""
    names = [f"{j.name}_link" for j in arm.joints] + ["fingertip"]
    R, p = link_poses(arm, q)
    return [(BASE_FRAME, name, pos, quat) for name, pos, quat in zip(names, p, matrix_quat_xyzw(R), strict=True)]


def sensor_mount_transform(arm: ArmConfig) -> tuple[str, str, np.ndarray, np.ndarray]:
    """The unbent sensor body in the fingertip frame, for /tf_static."""
    R, p = pad_pose(arm.sensor, np.eye(3), np.zeros(3))
    return ("fingertip", IMU_FRAME, p, matrix_quat_xyzw(R))


class Recorder:
    """Runs plans on one arm; construct with the opened devices, then call run(plan) once."""

    def __init__(
        self,
        arm: ArmConfig,
        joints: JointBus,
        sensor: SensorLink,
        writer: SessionWriter,
        clock: Clock,
        detector: StreamingDetector,
        *,
        settings: RecordSettings | None = None,
        truth: TruthSource | None = None,
        stop: StopRequest | None = None,
        report: Callable[[str], None] | None = None,
    ) -> None:
        self.arm, self.joints, self.sensor, self.writer, self.clock = arm, joints, sensor, writer, clock
        self.detector = detector
        self.settings = settings or RecordSettings()
        self.truth = truth
        self.stop = stop or StopRequest()
        self.report = report or (lambda _line: None)
        self._names = tuple(j.name for j in arm.joints)
        self._tolerance = np.array([self.settings.position_tolerance_counts / j.counts_per_radian for j in arm.joints])
        self._vmax = np.array([j.max_velocity for j in arm.joints])
        self._count = np.array([1.0 / j.counts_per_radian for j in arm.joints])  # rad per encoder count
        self._amax = np.array([j.max_acceleration for j in arm.joints])
        self._joint_queue: deque[JointSample] = deque()
        self._quit = threading.Event()
        self._fault: HardwareError | None = None
        self._error: BaseException | None = None
        self._contact = threading.Event()
        self._make_time = 0.0
        self._guard_from = np.inf  # session time since which detector events count for the guarded move
        self._make_channels: tuple[float, float, float] | None = None  # (t, accel, tilt) that decided it
        self._last_motion_t = -np.inf  # last IMU sample whose angular speed was above the settle rate
        self._settle_rate = self.settings.settle_rate
        self._warm_gyro: list[float] = []
        self._last_tf = -np.inf
        self._thread: threading.Thread | None = None
        self._on_ray: tuple[RayPath, int] | None = None  # the ray the pad is on, and the last set-point index
        self._imu_count = 0
        self._joint_count = 0

    # -- the plan ------------------------------------------------------------------------------------

    def run(self, plan: Plan) -> RecordSummary:
        summary = RecordSummary(planned=len(plan.rays))
        wall0, t0 = time.monotonic(), self.clock.now()

        def refresh() -> None:
            summary.wall_seconds = time.monotonic() - wall0
            summary.session_seconds = self.clock.now() - t0

        # frames queued before the session started (a serial port buffers them from the moment it opens) are
        # not part of it: they would arrive all at once, stale
        self.sensor.read(0.0)
        self.joints.subscribe(self._joint_queue.append)
        self._thread = threading.Thread(target=self._record_loop, name="recorder-streams", daemon=True)
        self._thread.start()
        self.writer.write_tf(self.clock.now(), [sensor_mount_transform(self.arm)], static=True)
        self._event("start", f"plan {plan.origin}: {len(plan.rays)} rays")
        try:
            self.joints.enable()
            self._warm_up()
            for i, ray in enumerate(plan.rays):
                outcome = self._explore(i, ray, plan)
                if outcome == "contact":
                    summary.contacts += 1
                elif outcome == "miss":
                    summary.misses += 1
                else:
                    summary.unreachable += 1
                refresh()
                self.report(f"record: ray {i + 1}/{len(plan.rays)} {outcome}; {summary.line()}")
        except _Stopped:
            summary.stopped = self.stop.reason
            self._event("stopped", f"{self.stop.reason}: stopping the arm")
            self._safe_stop()
        except HardwareError as exc:
            summary.fault = exc
            self._event("fault", str(exc))
            self._halt_quietly()
        except OutputError:  # the session cannot be written (a full disk): stop the arm, then report it
            self._halt_quietly()
            raise
        finally:
            with contextlib.suppress(OutputError):  # a writer that failed says so again at the next write
                self._finish_streams()
        refresh()
        summary.imu_samples, summary.joint_samples = self._imu_count, self._joint_count
        frames = self.sensor.stats.sequence
        summary.lost_frames = frames.lost
        self._event("end", f"{summary.line()}; {summary.imu_samples} IMU samples, {frames}")
        return summary

    def _warm_up(self) -> None:
        """Hold still in free air until the detector has its noise levels and earth->base alignment."""
        deadline = self.clock.now() + self.settings.warmup_timeout
        while not self.detector.ready:
            self._check()
            if self.clock.now() > deadline:
                raise HardwareError(
                    f"sensor {getattr(self.sensor, 'port_url', '')}: no usable IMU stream "
                    f"within {self.settings.warmup_timeout:g} s (is the Arduino sending?)"
                )
            self.clock.sleep(self.settings.tick)
        gyro = np.array(self._warm_gyro)
        if gyro.size:  # settle threshold at least 5x the free-air gyro noise (robust)
            noise = float(np.median(gyro) + 5 * 1.4826 * np.median(np.abs(gyro - np.median(gyro))))
            self._settle_rate = max(self.settings.settle_rate, noise)
        self._event("ready", f"detector ready: {self.detector.thresholds}; settle below {self._settle_rate:.3f} rad/s")

    def _explore(self, i: int, ray: ApproachRay, plan: Plan) -> str:
        """One ray: 'contact', 'miss' or 'unreachable'."""
        q_now = self._position()
        R, p = forward(self.arm, q_now)
        try:  # everything solved before the arm moves: a ray that cannot be reached safely is not tried
            legs = plan_travel(self.arm, q_now, pad_pose(self.arm.sensor, R, p)[1], R[:, 2], ray, plan.travel_height())
            q_start = legs[-1].q[-1] if legs else q_now
            path = solve_ray(self.arm, ray, q_start)
            if np.max(np.abs(path.q[0] - q_start)) > MAX_JOINT_STEP:
                raise Unreachable("the ray's start is reached in another IK branch than the travel's end")
        except Unreachable as exc:
            self._event("unreachable", f"ray {i}: {exc}")
            return "unreachable"
        if not path.complete:
            self._event(
                "unreachable", f"ray {i}: reachable for {path.length * 1000:.0f} of {ray.max_travel * 1000:.0f} mm only"
            )
        for leg in legs:
            self._stream(leg, 0, len(leg.s) - 1, self.settings.travel_speed_pad, guarded=False)
        self._travel(path.q[0])  # the same pose to within IK tolerance: only closes the residual
        self._on_ray = (path, 0)
        self._event("approach", f"ray {i}: at its start {np.round(ray.start, 4).tolist()} m")
        self._pause(self.settings.free_air_pause)
        self._wait_free(i)
        index, outcome = 0, "miss"
        for _ in range(MAX_UNCONFIRMED + 1):
            index = self._stream(path, index, len(path.s) - 1, ray.speed, guarded=True)
            if not self._contact.is_set():
                break
            t_make, channels = self._make_time, self._make_channels
            confirmed = self._dwell()
            R, p = forward(self.arm, self._position())
            pad = pad_pose(self.arm.sensor, R, p)[1]
            travelled = float((pad - ray.start) @ ray.direction)
            if confirmed:
                self.writer.write_event(
                    t_make,
                    "contact",
                    f"ray {i}: contact made{_channels_text(channels)} "
                    f"after {travelled * 1000:.1f} mm; pad (unbent) at "
                    f"{np.round(pad, 4).tolist()} m",
                )
                outcome = "contact"
                break
            # the detector's own test of a real contact (a confirmed break): the pad stays tilted
            self.writer.write_event(
                t_make,
                "unconfirmed",
                f"ray {i}: make{_channels_text(channels)} after "
                f"{travelled * 1000:.1f} mm without the pad tilting; going on",
            )
            index = int(np.argmin(np.linalg.norm(path.q - self._position(), axis=1)))
        if outcome == "miss":
            self._event("miss", f"ray {i}: no contact within {path.length * 1000:.0f} mm of travel")
        self._retract()
        return outcome

    # -- motions -------------------------------------------------------------------------------------

    def _position(self) -> np.ndarray:
        return np.clip(np.asarray(self.joints.latest().position, dtype=float), self.arm.lower, self.arm.upper)

    def _travel(self, q: np.ndarray) -> None:
        """A synchronous joint move (every joint arrives together) at the travel speed; waits for it."""
        q_now = self._position()
        dq = np.abs(q - q_now)
        duration = float(np.max(dq / (self.settings.travel_speed * self._vmax)))
        if duration < 1e-6:
            return
        velocity = np.clip(dq / duration, MIN_JOINT_SPEED, self._vmax)
        self.joints.move_to(q, velocity)
        self._wait_reached(q, duration)

    def _wait_reached(self, q: np.ndarray, expected: float) -> None:
        deadline = self.clock.now() + expected + self.settings.move_margin
        while True:
            self._check()
            if self._arrived(q):
                return
            if self.clock.now() > deadline:
                worst = int(np.argmax(np.abs(np.asarray(self.joints.latest().position) - q)))
                joint = self.arm.joints[worst]
                raise HardwareError(
                    f"joint {joint.name} (node {joint.node_id}) did not reach its set-point "
                    f"within {expected + self.settings.move_margin:.1f} s"
                )
            self.clock.sleep(self.settings.tick)

    def _stream(self, path: JointPath, i_from: int, i_to: int, speed: float, guarded: bool) -> int:
        """Move the pad along the path from index i_from to i_to at `speed` (m/s), by time. Each segment
        between samples gets the time the pad needs at `speed` or, where the joints turn fast (near a
        singularity), the time the fastest joint needs at the travel fraction of its max velocity; every
        tick the set-point is the sample SET_POINT_LEAD (TRAVEL_LEAD unguarded) ahead of where the pad
        should be by now, with joint velocities that bring every joint there together, so the pad stays on
        its line and a slow bus (a set-point is several SDO transfers per drive) only makes the set-points
        coarser, never the move slower or the guard blind. A guarded move halts as soon as the detector
        reports contact. Returns the index of the last set-point sent."""
        if guarded:
            self._guard_from = self.clock.now()
            self._contact.clear()
        order = np.arange(i_from, i_to + 1) if i_to >= i_from else np.arange(i_from, i_to - 1, -1)
        q_path = path.q[order]
        pace = np.maximum(
            np.abs(np.diff(path.s[order])) / speed,
            np.max(np.abs(np.diff(q_path, axis=0)) / (self.settings.travel_speed * self._vmax), axis=1, initial=0.0),
        )
        T = np.concatenate([[0.0], np.cumsum(pace)])  # s from the first sample to each one
        lead = max(PATH_STEP / speed, SET_POINT_LEAD if guarded else TRAVEL_LEAD)
        j = 0
        t_start = last_sent = self.clock.now()
        while j < len(order) - 1:
            self._check(allow_stop=guarded)
            if guarded and self._contact.is_set():
                self._halt()
                return int(order[j])
            now = self.clock.now()
            due = min(_ramped_distance(1.0, now - t_start) + lead, T[-1])
            k = max(int(np.searchsorted(T, due, side="right")) - 1, j)
            if k != j and not guarded:  # never a long chord: the drives interpolate in joint space
                q_now = self._position()
                far = np.max(np.abs(q_path[j + 1 : k + 1] - q_now), axis=1) > MAX_CHORD
                if far.any():
                    k = j + max(1, int(np.argmax(far)))
            if k != j and (guarded or k == len(order) - 1 or now - last_sent >= TRAVEL_SET_POINT_PERIOD):
                last_sent = now
                if guarded:  # the path's own rate: steady joint speeds, no jerks the detector could take
                    velocity = np.abs(q_path[k] - q_path[j]) / max(T[k] - T[j], 1e-9)
                else:  # every joint from where it is to the set-point by the time it is due: no joint
                    # lags (set-points come only as fast as the bus carries them), the pad stays on its line
                    due_k = T[k] - (due - lead)
                    velocity = np.abs(q_path[k] - q_now) / max(due_k, self.settings.tick)
                    # behind its time (a slow host): as fast as the drives go, all joints still together
                    velocity *= min(1.0, float(np.min(self._vmax / np.maximum(velocity, 1e-12))))
                self.joints.move_to(q_path[k], np.clip(velocity, MIN_JOINT_SPEED, self._vmax))
                j = k
                if isinstance(path, RayPath):  # a stop retracts along a ray; travel legs are in free air
                    self._on_ray = (path, int(order[j]))
            if j < len(order) - 1:
                self.clock.sleep(self.settings.tick)
        index = int(order[j])
        # the last set-point: wait for the arm to get there (still guarded)
        deadline = self.clock.now() + self.settings.move_margin
        while not self._arrived(path.q[index]):
            self._check(allow_stop=guarded)
            if guarded and self._contact.is_set():
                self._halt()
                return index
            if self.clock.now() > deadline:
                if not guarded:  # close the rest as a joint move (which knows a stall from a slow joint)
                    self._travel(path.q[index])
                return index
            self.clock.sleep(self.settings.tick)
        return index

    def _arrived(self, q: np.ndarray) -> bool:
        """Every joint within a few encoder counts of q."""
        return bool(np.all(np.abs(np.asarray(self.joints.latest().position) - q) <= self._tolerance))

    def _halt(self) -> None:
        """Stop as soon as the drives can: the set-point is where each joint comes to rest braking at its
        maximum deceleration from its current velocity (a set-point at the current position would be
        passed and then returned to: the pad would lift off and touch again). The reported state is up to
        a TPDO period old and in whole encoder counts, so the set-point also leads by the way travelled
        since and by one count in the direction of motion: a set-point behind the true position would
        pull the pad back off a contact only a fraction of a millimetre deep."""
        s = self.joints.latest()
        v = np.asarray(s.velocity, dtype=float)
        lag = max(self.clock.now() - s.t, 0.0)
        lead = v * lag + v * np.abs(v) / (2.0 * self._amax) + np.sign(v) * self._count
        q_stop = np.asarray(s.position, dtype=float) + lead
        self.joints.move_to(np.clip(q_stop, self.arm.lower, self.arm.upper), self._vmax)

    def _dwell(self) -> bool:
        """Wait until the pad has stopped turning (or max_dwell): the orientation is then the surface's.
        True when the contact is confirmed the way the detector confirms one: the tilt stayed above its
        break threshold for at least its minimum contact duration."""
        t_halt = self.clock.now()
        thresholds = self.detector.thresholds
        tilted, last_t = 0.0, None
        while True:
            self._check()
            last = self.detector.last
            if last is not None and thresholds is not None and last[0] != last_t:
                if last_t is not None and last[2] > thresholds.tilt_break:
                    tilted += max(last[0] - last_t, 0.0)
                last_t = last[0]
            # settled in the detector's own time: it evaluates samples up to max_joint_lag late
            quiet_since = max(t_halt, self._last_motion_t)
            seen = -np.inf if last_t is None else last_t
            if self.clock.now() - t_halt >= self.settings.max_dwell or seen - quiet_since >= self.settings.settle_time:
                return thresholds is not None and tilted >= thresholds.min_duration
            self.clock.sleep(self.settings.tick)

    def _retract(self) -> None:
        """Back along the ray to its start, from the path sample nearest to where the arm is (the last
        set-point lies ahead of it); not interruptible by a first stop request (it is the safe way out)."""
        if self._on_ray is None:
            return
        path, _ = self._on_ray
        index = int(np.argmin(np.linalg.norm(path.q - self._position(), axis=1)))
        self._stream(path, index, 0, self.settings.retract_speed, guarded=False)
        self._on_ray = None
        self._event("retracted", "back at the ray's start")

    def _pause(self, seconds: float) -> None:
        t_end = self.clock.now() + seconds
        while self.clock.now() < t_end:
            self._check()
            self.clock.sleep(min(self.settings.tick, t_end - self.clock.now()))

    def _wait_free(self, i: int) -> None:
        """Before a guarded move the detector must be out of contact (a make during travel has ended)."""
        deadline = self.clock.now() + self.settings.free_wait
        while self.detector.in_contact and self.clock.now() < deadline:
            self._check()
            self.clock.sleep(self.settings.tick)
        if self.detector.in_contact:
            self._event(
                "warning", f"ray {i}: detector still in contact at the ray's start{_channels_text(self.detector.last)}"
            )

    def _safe_stop(self) -> None:
        """After a stop request: halt, then retract along the ray unless the request was urgent."""
        with contextlib.suppress(HardwareError):
            self._halt()
            if not self.stop.urgent and self._on_ray is not None:
                self._event("stopped", "retracting along the ray")
                try:
                    self._retract()
                except _Stopped:
                    self._halt()

    def _halt_quietly(self) -> None:
        with contextlib.suppress(HardwareError):
            self.joints.quick_stop()

    def _check(self, allow_stop: bool = True) -> None:
        """Raise what the recording thread met, or a stop request (a second one even when not allowed)."""
        if self._fault is not None:
            raise self._fault
        if isinstance(self._error, OutputError):
            raise self._error
        if self._error is not None:
            raise RuntimeError("recording thread failed") from self._error
        if self.stop.requested and (allow_stop or self.stop.urgent):
            raise _Stopped

    def _event(self, kind: str, text: str) -> None:
        # a writer that failed (a full disk) raises again from every later write and from close(); here,
        # on the way to stopping the arm, it must not stand in the way
        with contextlib.suppress(OutputError):
            self.writer.write_event(self.clock.now(), kind, text)

    # -- the recording thread ------------------------------------------------------------------------

    def _record_loop(self) -> None:
        try:
            while not self._quit.is_set():
                self._drain(self.sensor.read(0.02))
        except HardwareError as exc:
            self._fault = exc
        except Exception as exc:  # a bug must not pass silently in a thread
            self._error = exc

    def _drain(self, imu: list[ImuSample]) -> None:
        """Write and detect the samples that arrived, in time order; write finished true contacts."""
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
            for t_make, t_break, point, normal in self.truth.drain():
                self.writer.write_ground_truth(t_make, t_break, point, normal)

    def _on_joints(self, s: JointSample) -> None:
        self.writer.write_joint_state(s.t, self._names, s.position, s.velocity)
        self._joint_count += 1
        if s.t - self._last_tf >= self.settings.tf_period:
            self.writer.write_tf(s.t, tf_transforms(self.arm, np.asarray(s.position, dtype=float)))
            self._last_tf = s.t
        self._on_events(self.detector.add_joints(s))

    def _on_imu(self, s: ImuSample) -> None:
        self.writer.write_imu(s)
        self._imu_count += 1
        rate = float(np.linalg.norm(s.angular_velocity))
        if not self.detector.ready:
            self._warm_gyro.append(rate)
        elif rate > self._settle_rate:
            self._last_motion_t = s.t
        self._on_events(self.detector.add_imu(s))

    def _on_events(self, events: list) -> None:
        for e in events:
            self.writer.write_event(
                e.t_decided,
                f"detector_{e.kind}",
                f"at t={e.t:.3f} s"
                f"{_channels_text(self.detector.last)}"
                + (f", confirmed {e.confirmed}" if e.kind is EventKind.BREAK else ""),
            )
            if e.kind is EventKind.MAKE and e.t >= self._guard_from and not self._contact.is_set():
                self._touch(e.t)
        last = self.detector.last
        thresholds = self.detector.thresholds
        if (
            last is not None
            and thresholds is not None
            and last[0] >= self._guard_from
            and last[2] > thresholds.tilt_make
            and not self._contact.is_set()
        ):
            # the state machine may still be in a contact that began during travel (no new make edge):
            # the pad tilting beyond the make threshold during the guarded move is contact all the same
            self._touch(last[0])

    def _touch(self, t: float) -> None:
        self._make_time = t
        self._make_channels = self.detector.last
        self._contact.set()

    def _finish_streams(self) -> None:
        """Stop the recording thread, write what is still queued, close the detector and the truth."""
        self._quit.set()
        if self._thread is not None:
            self._thread.join()
        with contextlib.suppress(HardwareError):
            self._drain(self.sensor.read(0.0))
        self._drain([])
        self.detector.finish()
        if self.truth is not None:
            for t_make, t_break, point, normal in self.truth.finish():
                self.writer.write_ground_truth(t_make, t_break, point, normal)
