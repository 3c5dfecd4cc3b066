"""The recorder: guarded moves along rays, everything recorded into a session.

The recorder only knows the small hardware interfaces (JointBus, SensorLink, Clock), the session writer
and the contact detector, so it drives a real arm and the simulated bench through the same code. Its parts
have one job each: the recording thread (streams.py) writes every IMU sample and joint state (plus /tf) as
they arrive and feeds the detector; the plan thread moves the arm (motion.py) ray by ray (rays.py) and
writes events. The rays come from a RaySource: a fixed Plan, or a planner choosing each next ray from the
outcomes so far.

A stop request (Ctrl-C, SIGTERM) halts the arm, retracts along the ray when it was on one (a second request
skips that), and returns; a HardwareError halts the arm as far as it still answers and returns it in the
summary. Either way everything recorded so far is in the session, whose owner then closes it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, fields

from hapticli.config.arm import ArmConfig
from hapticli.detection.streaming import StreamingDetector
from hapticli.errors import HardwareError, OutputError
from hapticli.hardware.clock import Clock
from hapticli.hardware.joints import JointBus
from hapticli.hardware.sensor import SensorLink
from hapticli.record.motion import Motion, Stopped
from hapticli.record.rays import Outcome, RayOutcome, RayRunner, RaySource
from hapticli.record.settings import RecordSettings, RecordSummary
from hapticli.record.stopping import StopRequest
from hapticli.record.streams import RecordingStreams, TruthSource
from hapticli.session.writer import SessionWriter


class Recorder:
    """Runs rays on one arm; construct with the opened devices, then call run(rays) once."""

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

    def run(self, rays: RaySource) -> RecordSummary:
        """Every ray the source hands out (a Plan: its rays in order), until it has no more, a stop
        request or a hardware fault; the summary says how it went."""
        summary = RecordSummary(planned=rays.planned)
        wall0, t0 = time.monotonic(), self.clock.now()

        def refresh() -> None:
            summary.wall_seconds = time.monotonic() - wall0
            summary.session_seconds = self.clock.now() - t0

        s = self.settings
        with RecordingStreams(
            self.arm, self.joints, self.sensor, self.writer, self.clock, self.detector, s, self.truth
        ) as streams:
            motion = Motion(self.arm, self.joints, self.clock, s, streams, self.stop)
            runner = RayRunner(self.arm, motion, streams, s, rays.travel_height())
            events = streams.events
            events("start", f"plan {rays.origin}: {rays.planned} rays", origin=rays.origin, planned=rays.planned)
            try:
                self.joints.enable()
                self._warm_up(motion, streams)
                outcomes: list[RayOutcome] = []
                while (ray := rays.next_ray(outcomes, events)) is not None:
                    outcomes.append(runner.run_ray(ray))
                    _count(summary, outcomes[-1].kind)
                    refresh()
                    self.report(f"record: ray {len(outcomes)}/{rays.planned} {outcomes[-1].kind}; {summary.line()}")
            except Stopped:
                summary.stopped = self.stop.reason
                events("stopped", f"{self.stop.reason}: stopping the arm", reason=self.stop.reason)
                runner.safe_stop()
            except HardwareError as exc:
                summary.fault = exc
                events("fault", str(exc))
                motion.quick_stop()
            except OutputError:  # the session cannot be written (a full disk): stop the arm, then report it
                motion.quick_stop()
                raise
        refresh()
        frames = streams.frames.counts
        summary.imu_samples, summary.joint_samples = frames.received, streams.joint_count
        summary.lost_frames = frames.lost
        text = f"{summary.line()}; {summary.imu_samples} IMU samples, {frames}"
        counts = {"duplicate_frames": frames.duplicates, "reordered_frames": frames.reordered, "resets": frames.resets}
        totals = {f.name: getattr(summary, f.name) for f in fields(summary) if f.name != "fault"}
        events("end", text, **totals, **counts)
        return summary

    def _warm_up(self, motion: Motion, streams: RecordingStreams) -> None:
        """Hold still in free air until the detector has its noise levels and earth->base alignment."""
        timeout = self.settings.warmup_timeout
        if not motion.poll_until(lambda: self.detector.ready, self.clock.now() + timeout):
            raise HardwareError(
                f"sensor {getattr(self.sensor, 'port_url', '')}: no usable IMU stream "
                f"within {timeout:g} s (is the Arduino sending?)"
            )
        settle = streams.settle_threshold()
        thresholds = self.detector.thresholds
        text = f"detector ready: {thresholds}; settle below {settle:.3f} rad/s"
        streams.events("ready", text, settle_rate=settle, thresholds=asdict(thresholds) if thresholds else {})


def _count(summary: RecordSummary, kind: Outcome) -> None:
    if kind is Outcome.CONTACT:
        summary.contacts += 1
    elif kind is Outcome.MISS:
        summary.misses += 1
    else:
        summary.unreachable += 1
