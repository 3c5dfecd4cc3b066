"""The arm's moves on the session clock: streamed paths (guarded or not), joint moves, halt, pause, dwell.

Every wait is one poll_until: between polls the plan thread sleeps a tick on the session clock (which is
when a lock-step bench lets simulated time pass), and every poll first raises what the recording thread
met or a stop request. A guarded stream halts as soon as the recording thread sets the move's Guard.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable

import numpy as np

from hapticli.config.arm import ArmConfig
from hapticli.errors import HardwareError
from hapticli.hardware.clock import Clock
from hapticli.hardware.joints import JointBus
from hapticli.record.path import PATH_STEP, JointPath
from hapticli.record.settings import RecordSettings
from hapticli.record.stopping import StopRequest
from hapticli.record.streams import RecordingStreams

MIN_JOINT_SPEED = 0.02  # rad/s: a joint that barely moves on a segment must still close its residual error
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


class Stopped(Exception):
    """A stop request seen by the plan thread."""


def ramped_distance(speed: float, elapsed: float) -> float:
    """Distance covered after `elapsed` s when the speed rises linearly over RAMP_TIME, then stays (with
    speed 1: how far along its own timing a streamed move should be)."""
    if elapsed < RAMP_TIME:
        return 0.5 * speed * elapsed * elapsed / RAMP_TIME
    return speed * (elapsed - 0.5 * RAMP_TIME)


class Motion:
    """The plan thread's moves of one arm; `streams` is the running recording thread."""

    def __init__(
        self,
        arm: ArmConfig,
        joints: JointBus,
        clock: Clock,
        settings: RecordSettings,
        streams: RecordingStreams,
        stop: StopRequest,
    ) -> None:
        self.arm, self.joints, self.clock, self.settings = arm, joints, clock, settings
        self.streams = streams
        self.stop = stop
        self.vmax = np.array([j.max_velocity for j in arm.joints])
        self._tolerance = np.array([settings.position_tolerance_counts / j.counts_per_radian for j in arm.joints])
        self._count = np.array([1.0 / j.counts_per_radian for j in arm.joints])  # rad per encoder count
        self._amax = np.array([j.max_acceleration for j in arm.joints])

    # -- waiting ---------------------------------------------------------------------------------------

    def check(self, allow_stop: bool = True) -> None:
        """Raise what the recording thread met, or Stopped on a stop request (a second, urgent one even
        when a first is not allowed to stop this move)."""
        self.streams.raise_failure()
        if self.stop.requested and (allow_stop or self.stop.urgent):
            raise Stopped

    def poll_until(self, done: Callable[[], bool], deadline: float = math.inf, *, allow_stop: bool = True) -> bool:
        """Check, then done(), every tick of the session clock: True as soon as done() is, False once the
        clock has reached `deadline` (the last sleep ends there)."""
        while True:
            self.check(allow_stop)
            if done():
                return True
            now = self.clock.now()
            if now >= deadline:
                return False
            self.clock.sleep(min(self.settings.tick, deadline - now))

    def pause(self, seconds: float) -> None:
        """Hold still for `seconds` (still checking)."""
        self.poll_until(lambda: False, self.clock.now() + seconds)

    # -- where the arm is --------------------------------------------------------------------------------

    def position(self) -> np.ndarray:
        return np.clip(np.asarray(self.joints.latest().position, dtype=float), self.arm.lower, self.arm.upper)

    def arrived(self, q: np.ndarray) -> bool:
        """Every joint within a few encoder counts of q."""
        return bool(np.all(np.abs(np.asarray(self.joints.latest().position) - q) <= self._tolerance))

    # -- moves -----------------------------------------------------------------------------------------

    def travel(self, q: np.ndarray) -> None:
        """A synchronous joint move (every joint arrives together) at the travel speed; waits for it and
        raises HardwareError naming the joint that stalls."""
        dq = np.abs(q - self.position())
        duration = float(np.max(dq / (self.settings.travel_speed * self.vmax)))
        if duration < 1e-6:
            return
        self.joints.move_to(q, np.clip(dq / duration, MIN_JOINT_SPEED, self.vmax))
        limit = duration + self.settings.move_margin
        if not self.poll_until(lambda: self.arrived(q), self.clock.now() + limit):
            joint = self.arm.joints[int(np.argmax(np.abs(np.asarray(self.joints.latest().position) - q)))]
            raise HardwareError(
                f"joint {joint.name} (node {joint.node_id}) did not reach its set-point within {limit:.1f} s"
            )

    def stream(self, path: JointPath, i_from: int, i_to: int, speed: float, guarded: bool) -> int:
        """Move the pad along the path from index i_from to i_to at `speed` (m/s), by time (SetPointStream);
        a guarded move halts as soon as the detector reports contact. Returns the index of the last
        set-point sent; the arm is then there, halted, or (a guarded move) still on its way."""
        guard = self.streams.guard
        if guarded:
            guard.arm(self.clock.now())
        points = SetPointStream(self, path, i_from, i_to, speed, guarded)
        if len(points.order) > 1:
            self.poll_until(points.step, allow_stop=guarded)
            if points.halted:
                return points.index
        index = points.index

        def there() -> bool:  # the last set-point: wait for the arm to get there (still guarded)
            if self.arrived(path.q[index]):
                return True
            if guarded and guard.touched:
                self.halt()
                return True
            return False

        if not self.poll_until(there, self.clock.now() + self.settings.move_margin, allow_stop=guarded) and not guarded:
            self.travel(path.q[index])  # close the rest as a joint move (which knows a stall from a slow joint)
        return index

    def retract(self, path: JointPath, speed: float) -> None:
        """Back along the path to its start, from the sample nearest to where the arm is (the last set-point
        lies ahead of it); a first stop request does not interrupt it (it is the safe way out)."""
        index = int(np.argmin(np.linalg.norm(path.q - self.position(), axis=1)))
        self.stream(path, index, 0, speed, guarded=False)

    def halt(self) -> None:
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
        self.joints.move_to(np.clip(q_stop, self.arm.lower, self.arm.upper), self.vmax)

    def quick_stop(self) -> None:
        """The drives' own quick stop, as far as they still answer (after a hardware fault)."""
        with contextlib.suppress(HardwareError):
            self.joints.quick_stop()

    def dwell(self) -> bool:
        """Wait until the pad has stopped turning (or max_dwell): the orientation is then the surface's.
        True when the contact is confirmed the way the detector confirms one: the tilt stayed above its
        break threshold for at least its minimum contact duration."""
        t_halt = self.clock.now()
        thresholds = self.streams.detector.thresholds
        tilted, last_t = 0.0, None

        def settled() -> bool:
            nonlocal tilted, last_t
            last = self.streams.latest
            if last is not None and thresholds is not None and last.t != last_t:
                if last_t is not None and last.tilt > thresholds.tilt_break:
                    tilted += max(last.t - last_t, 0.0)
                last_t = last.t
            # settled in the detector's own time: it evaluates samples up to max_joint_lag late
            quiet_since = max(t_halt, self.streams.last_motion_t)
            seen = -np.inf if last_t is None else last_t
            s = self.settings
            return self.clock.now() - t_halt >= s.max_dwell or seen - quiet_since >= s.settle_time

        self.poll_until(settled)
        return thresholds is not None and tilted >= thresholds.min_duration


class SetPointStream:
    """The set-points of one streamed move, one step per tick. Each segment between path samples gets the
    time the pad needs at `speed` or, where the joints turn fast (near a singularity), the time the fastest
    joint needs at the travel fraction of its max velocity; every tick the set-point is the sample
    SET_POINT_LEAD (TRAVEL_LEAD unguarded) ahead of where the pad should be by now, with joint velocities
    that bring every joint there together, so the pad stays on its line and a slow bus (a set-point is
    several SDO transfers per drive) only makes the set-points coarser, never the move slower or the
    guard blind."""

    def __init__(self, motion: Motion, path: JointPath, i_from: int, i_to: int, speed: float, guarded: bool) -> None:
        self.motion = motion
        self.guarded = guarded
        self.order = np.arange(i_from, i_to + 1) if i_to >= i_from else np.arange(i_from, i_to - 1, -1)
        self.q = path.q[self.order]
        pace = np.maximum(
            np.abs(np.diff(path.s[self.order])) / speed,
            np.max(np.abs(np.diff(self.q, axis=0)) / (motion.settings.travel_speed * motion.vmax), axis=1, initial=0.0),
        )
        self.T = np.concatenate([[0.0], np.cumsum(pace)])  # s from the first sample to each one
        self.lead = max(PATH_STEP / speed, SET_POINT_LEAD if guarded else TRAVEL_LEAD)
        self.j = 0  # the sample of the last set-point sent
        self.t_start = self.last_sent = motion.clock.now()
        self.halted = False

    @property
    def index(self) -> int:
        """The path index of the last set-point sent."""
        return int(self.order[self.j])

    def step(self) -> bool:
        """Send the set-point that is due (if any); True when the move is over: the last one sent, or a
        guarded move halted on contact."""
        m, last = self.motion, len(self.order) - 1
        if self.guarded and m.streams.guard.touched:
            m.halt()
            self.halted = True
            return True
        now = m.clock.now()
        due = min(ramped_distance(1.0, now - self.t_start) + self.lead, self.T[-1])
        k = max(int(np.searchsorted(self.T, due, side="right")) - 1, self.j)
        q_now = None
        if k != self.j and not self.guarded:  # never a long chord: the drives interpolate in joint space
            q_now = m.position()
            far = np.max(np.abs(self.q[self.j + 1 : k + 1] - q_now), axis=1) > MAX_CHORD
            if far.any():
                k = self.j + max(1, int(np.argmax(far)))
        if k != self.j and (self.guarded or k == last or now - self.last_sent >= TRAVEL_SET_POINT_PERIOD):
            self.last_sent = now
            m.joints.move_to(self.q[k], np.clip(self._velocity(k, due, q_now), MIN_JOINT_SPEED, m.vmax))
            self.j = k
        return self.j >= last

    def _velocity(self, k: int, due: float, q_now: np.ndarray | None) -> np.ndarray:
        if q_now is None:  # guarded: the path's own rate, steady joint speeds, no jerks the detector could take
            return np.abs(self.q[k] - self.q[self.j]) / max(self.T[k] - self.T[self.j], 1e-9)
        # every joint from where it is to the set-point by the time it is due: no joint lags (set-points
        # come only as fast as the bus carries them), the pad stays on its line
        due_k = self.T[k] - (due - self.lead)
        velocity = np.abs(self.q[k] - q_now) / max(due_k, self.motion.settings.tick)
        # behind its time (a slow host): as fast as the drives go, all joints still together
        return velocity * min(1.0, float(np.min(self.motion.vmax / np.maximum(velocity, 1e-12))))
