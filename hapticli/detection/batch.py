"""`detect` over a whole session: channels, alignment and thresholds from the session itself, then the
same state machine the streaming detector runs, then one oriented contact per confirmed interval.

Two passes, because the free-air samples that the alignment and the noise levels need are only known
once the contacts are: pass 1 uses every sample with robust estimators (contacts are a minority and get
clipped), pass 2 re-estimates both from the samples outside pass 1's contacts and detects again.
Values given by the user (`overrides`) replace the derived thresholds in both passes.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from hapticli.config.arm import ArmConfig
from hapticli.detection.alignment import Alignment, estimate_alignment
from hapticli.detection.channels import (
    Channels,
    accel_magnitude,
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
from hapticli.detection.estimate import ContactEstimate, SampleGeometry, as_contacts, estimate_contact
from hapticli.detection.events import (
    ContactEvent,
    ContactInterval,
    ContactStateMachine,
    intervals_from_events,
)
from hapticli.detection.thresholds import NoiseLevel, Thresholds, robust_noise, thresholds_from_noise
from hapticli.detection.timebase import Timebase, rebuild_imu_times
from hapticli.errors import InputError
from hapticli.io.contacts import Contacts

if TYPE_CHECKING:
    from hapticli.session.reader import Session

log = logging.getLogger(__name__)

PRE_MAKE_MARGIN = 0.05  # s before a make that may already be disturbed (not free air)
POST_BREAK_MARGIN = 0.2  # s after a break while the spring still straightens and rings


@dataclass(frozen=True)
class Detection:
    """Everything `detect` found, for the CLI, the plot and scoring."""

    channels: Channels
    events: list[ContactEvent]
    intervals: list[ContactInterval]
    alignment: Alignment
    thresholds: Thresholds
    accel_noise: NoiseLevel
    tilt_noise: NoiseLevel
    estimates: list[ContactEstimate]  # confirmed contacts, before the confidence cut
    contacts: Contacts  # confirmed contacts with confidence >= min_confidence
    timebase: Timebase | None = None  # how the IMU times were rebuilt (None: stamps used as they are)


def run_machine(thresholds: Thresholds, channels: Channels) -> list[ContactEvent]:
    """The state machine over a whole recording (what StreamingDetector does sample by sample)."""
    machine = ContactStateMachine(thresholds)
    events: list[ContactEvent] = []
    for t, a, tilt, v in zip(channels.t, channels.contact_accel, channels.tilt, channels.joint_speed, strict=True):
        events += machine.update(t, a, tilt, v)
    return events + machine.finish()


def free_air_mask(t: np.ndarray, intervals: list[ContactInterval]) -> np.ndarray:
    """Samples away from every (confirmed or not) contact."""
    free = np.ones(len(t), dtype=bool)
    for iv in intervals:
        free &= ~((t >= iv.t_make - PRE_MAKE_MARGIN) & (t <= iv.t_break + POST_BREAK_MARGIN))
    return free


def detect(
    t_imu: np.ndarray,
    orientation: np.ndarray,
    linear_acceleration: np.ndarray,
    t_joints: np.ndarray,
    joint_position: np.ndarray,
    joint_velocity: np.ndarray,
    arm: ArmConfig,
    overrides: Mapping[str, float | None] | None = None,
    min_confidence: float = 0.0,
    angular_velocity: np.ndarray | None = None,
    seq: np.ndarray | None = None,
) -> Detection:
    """Contacts from IMU samples (session clock, earth-frame orientation xyzw, linear acceleration) and
    joint states; `overrides` are Thresholds fields to set instead of deriving them. With the gyro's
    `angular_velocity` the IMU times are first rebuilt on the sensor's sample clock (timebase.py; with
    the frames' sequence numbers `seq` lost frames keep their slots), else the stamps are used as they are."""
    if not 0.0 <= min_confidence <= 1.0:
        raise InputError(f"--min-confidence must be within 0..1, got {min_confidence}")
    t_imu, orientation, linear_acceleration, angular_velocity, seq = _with_fusion_output(
        t_imu, orientation, linear_acceleration, angular_velocity, seq
    )
    if len(t_imu) < 2 or len(t_joints) < 1:
        raise InputError(f"too few samples to detect contacts ({len(t_imu)} IMU, {len(t_joints)} joint)")
    timebase = None
    if angular_velocity is not None:
        t_imu, timebase = rebuild_imu_times(t_imu, angular_velocity, t_joints, joint_position, joint_velocity, arm, seq)
        order = np.argsort(t_imu, kind="stable")
        t_imu, orientation, linear_acceleration = t_imu[order], orientation[order], linear_acceleration[order]
        log.info(timebase.describe())
    streams = _Streams(t_imu, orientation, linear_acceleration, t_joints, joint_position, joint_velocity)
    found = _two_passes(arm, streams, overrides)
    log.info(found.alignment.describe())
    _log_thresholds(found)
    samples = SampleGeometry(t_imu, found.R_sensor, found.channels.joint_speed > found.thresholds.still_speed)
    estimates = [
        e
        for iv in found.intervals
        if iv.confirmed and (e := estimate_contact(arm, iv, samples, t_joints, joint_position)) is not None
    ]
    kept = [e for e in estimates if e.confidence >= min_confidence]
    counts = len(estimates), len(found.intervals), len(estimates) - len(kept), min_confidence
    log.info("%d contact(s) confirmed of %d make event(s); %d below confidence %.2f", *counts)
    return Detection(
        channels=found.channels,
        events=found.events,
        intervals=found.intervals,
        alignment=found.alignment,
        thresholds=found.thresholds,
        accel_noise=found.noise_a,
        tilt_noise=found.noise_t,
        estimates=estimates,
        contacts=as_contacts(kept),
        timebase=timebase,
    )


def _with_fusion_output(
    t_imu: np.ndarray,
    orientation: np.ndarray,
    linear_acceleration: np.ndarray,
    angular_velocity: np.ndarray | None,
    seq: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """The IMU samples without those that have no fusion output (zero quaternion, NaN)."""
    valid = valid_samples(orientation, linear_acceleration)
    if valid.all():
        return t_imu, orientation, linear_acceleration, angular_velocity, seq
    log.info("%d IMU sample(s) without a fusion output (zero quaternion, NaN) left out", int((~valid).sum()))
    return (
        t_imu[valid],
        orientation[valid],
        linear_acceleration[valid],
        None if angular_velocity is None else angular_velocity[valid],
        None if seq is None else seq[valid],
    )


@dataclass(frozen=True)
class _Pass:
    """What one pass of the detector found."""

    alignment: Alignment
    R_sensor: np.ndarray
    channels: Channels
    noise_a: NoiseLevel
    noise_t: NoiseLevel
    thresholds: Thresholds
    events: list[ContactEvent]
    intervals: list[ContactInterval]


class _Streams(NamedTuple):
    """The samples detect() works on (usable IMU samples, time-ordered)."""

    t_imu: np.ndarray
    orientation: np.ndarray
    linear_acceleration: np.ndarray
    t_joints: np.ndarray
    joint_position: np.ndarray
    joint_velocity: np.ndarray


def _two_passes(arm: ArmConfig, streams: _Streams, overrides: Mapping[str, float | None] | None) -> _Pass:
    """Pass 1 over every sample, pass 2 with alignment and noise from pass 1's free air (module doc)."""
    t_imu, orientation, linear_acceleration, t_joints, joint_position, joint_velocity = streams
    overrides = dict(overrides or {})
    poses = tip_poses(arm, interpolate_joints(t_joints, joint_position, t_imu))
    speed = joint_speed(interpolate_joints(t_joints, joint_velocity, t_imu))
    accel = accel_magnitude(linear_acceleration)
    base = Thresholds().with_overrides(**overrides)  # unknown names fail here, before any work
    v_pad = pad_velocity(arm, joint_position, joint_velocity)
    a_arm = arm_acceleration(t_joints, v_pad, t_imu, acceleration_step(arm), base.sensor_delay)
    known = arm_motion_known(t_joints, t_imu, acceleration_step(arm), base.sensor_delay)
    if not known.all():
        log.info("%d IMU sample(s) in gaps of the joint states: no impact decided there", int((~known).sum()))
    free = np.ones(len(t_imu), dtype=bool)
    result: _Pass | None = None
    for _ in range(2):
        alignment = estimate_alignment(orientation[free], poses.neutral[free])
        R_sensor = sensor_in_base(alignment.rotation, orientation)
        contact = np.where(known, contact_acceleration(linear_acceleration, R_sensor, a_arm), 0.0)
        channels = Channels(t_imu, accel, contact, tilt_angles(arm, poses, R_sensor), speed)
        noise_a, noise_t = robust_noise(contact[free]), robust_noise(channels.tilt[free])
        thresholds = (
            thresholds_from_noise(noise_a, noise_t, base).with_overrides(**overrides).validated(arm.sensor.max_bend)
        )
        events = run_machine(thresholds, channels)
        intervals = intervals_from_events(events)
        result = _Pass(alignment, R_sensor, channels, noise_a, noise_t, thresholds, events, intervals)
        nxt = free_air_mask(t_imu, intervals) & (contact <= thresholds.accel_make)
        if nxt.sum() < max(10, len(t_imu) // 10):
            break  # hardly any free air left: keep pass 1 (it used robust estimators over everything)
        free = nxt
    assert result is not None
    return result


def _log_thresholds(found: _Pass) -> None:
    t, a, tilt = found.thresholds, found.noise_a, found.noise_t
    log.info(
        "thresholds: accel make %.3g m/s^2 (free-air median %.3g, sigma %.3g), tilt make %.2f / break %.2f deg "
        "(free-air median %.2f, sigma %.2f deg)",
        t.accel_make,
        a.median,
        a.sigma,
        math.degrees(t.tilt_make),
        math.degrees(t.tilt_break),
        math.degrees(tilt.median),
        math.degrees(tilt.sigma),
    )


def detect_session(
    session: Session,
    overrides: Mapping[str, float | None] | None = None,
    min_confidence: float = 0.0,
    arm: ArmConfig | None = None,
) -> Detection:
    """detect() on a loaded session (hapticli.session.reader.Session), with the arm it names or `arm`
    (whose joints are picked out of the session's joint states by name)."""
    arm = arm or session.arm()
    imu, joints = session.imu, session.joints.select([j.name for j in arm.joints], str(session.path))
    return detect(
        imu.t,
        imu.orientation,
        imu.linear_acceleration,
        joints.t,
        joints.position,
        joints.velocity,
        arm,
        overrides,
        min_confidence,
        imu.angular_velocity,
        imu.seq,
    )


def detect_contacts(
    session: Session,
    overrides: Mapping[str, float | None] | None = None,
    min_confidence: float = 0.0,
    arm: ArmConfig | None = None,
) -> Contacts:
    """The contract's entry point: oriented contacts of a session (what `reconstruct SESSION` uses)."""
    return detect_session(session, overrides, min_confidence, arm).contacts
