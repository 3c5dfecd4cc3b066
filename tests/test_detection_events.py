"""The decision logic on its own: threshold derivation, hysteresis, break hold, minimum duration,
impacts versus the arm's own motion, and the robust earth -> base alignment."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hapticli.detection.alignment import estimate_alignment
from hapticli.detection.events import TIMING_ALLOWANCE, ContactStateMachine, EventKind, intervals_from_events
from hapticli.detection.thresholds import (
    ACCEL_MAKE_SIGMAS,
    TILT_BREAK_SIGMAS,
    TILT_MAKE_SIGMAS,
    Thresholds,
    robust_noise,
    thresholds_from_noise,
)
from hapticli.errors import InputError

DT = 0.01
TH = Thresholds(accel_make=1.0, tilt_make=math.radians(6.0), tilt_break=math.radians(3.0))


def run(accel, tilt, moving, th: Thresholds = TH):
    """Feed arrays sample by sample; return (events, intervals)."""
    machine = ContactStateMachine(th)
    events = []
    for i, (a, b, m) in enumerate(zip(accel, tilt, moving, strict=True)):
        events += machine.update(i * DT, a, b, 0.2 * m)  # 0.2 rad/s: a guarded approach
    events += machine.finish()
    return events, intervals_from_events(events)


def test_robust_noise_ignores_contacts_and_spikes():
    rng = np.random.default_rng(3)
    sigma = 0.1
    free = 0.3 + rng.normal(0.0, sigma, 8000)
    contaminated = np.concatenate([free, rng.uniform(2.0, 12.0, 2000)])  # 20 % contacts and impacts
    noise = robust_noise(contaminated)
    assert noise.median == pytest.approx(0.3, abs=0.01)
    assert noise.sigma == pytest.approx(sigma, rel=0.1)
    # the tilt (a bend angle: Rayleigh-like, about 0.9 deg median for 1.4 deg of fusion noise)
    tilt = robust_noise(np.radians(np.hypot(*rng.normal(0.0, 0.8, (2, 5000)))))
    th = thresholds_from_noise(noise, tilt)
    assert th.accel_make == pytest.approx(noise.median + ACCEL_MAKE_SIGMAS * noise.sigma)
    assert th.tilt_make == pytest.approx(tilt.median + TILT_MAKE_SIGMAS * tilt.sigma)
    assert th.tilt_break == pytest.approx(tilt.median + TILT_BREAK_SIGMAS * tilt.sigma)
    assert math.radians(2.0) < th.tilt_break < th.tilt_make < math.radians(8.0)  # hysteresis


def test_thresholds_have_floors_for_a_quantised_constant_channel():
    noise = robust_noise(np.zeros(100))
    th = thresholds_from_noise(noise, noise)
    assert th.accel_make > 0 and th.tilt_break > 0 and th.tilt_make > th.tilt_break
    th.validated(math.radians(40.0))


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"tilt_make": math.radians(2.0)}, "above the break"),
        ({"tilt_make": math.radians(45.0)}, "maximum bend"),
        ({"accel_make": -1.0}, "positive"),
        ({"accel_make": math.nan}, "finite"),
        ({"min_duration": -0.1}, "negative"),
    ],
)
def test_nonsensical_thresholds_are_refused(overrides, message):
    with pytest.raises(InputError, match=message):
        TH.with_overrides(**overrides).validated(math.radians(40.0))


def test_noisy_tilt_around_the_make_level_gives_one_contact_per_touch():
    rng = np.random.default_rng(0)
    n = 300
    tilt = np.abs(rng.normal(0.0, math.radians(0.5), n))
    # a contact whose tilt hovers right at the make threshold and dips below it (not below break)
    tilt[100:200] = math.radians(6.0) + rng.normal(0.0, math.radians(1.0), 100)
    tilt[150:152] = math.radians(3.5)
    events, intervals = run(np.zeros(n), tilt, np.zeros(n, bool))
    assert [e.kind for e in events] == [EventKind.MAKE, EventKind.BREAK]
    (iv,) = intervals
    assert iv.confirmed
    assert iv.t_make == pytest.approx(0.995, abs=0.011)  # between the quiet sample 99 and the first tilted one
    assert iv.t_break == pytest.approx(2.0, abs=DT)


def test_a_short_release_does_not_break_the_contact():
    n = 200
    tilt = np.zeros(n)
    tilt[50:150] = math.radians(10.0)
    tilt[100:102] = 0.0  # 20 ms released, break_hold is 30 ms
    _, intervals = run(np.zeros(n), tilt, np.zeros(n, bool))
    assert len(intervals) == 1
    tilt[100:110] = 0.0  # 100 ms released: two contacts
    _, intervals = run(np.zeros(n), tilt, np.zeros(n, bool))
    assert len(intervals) == 2 and all(iv.confirmed for iv in intervals)


def test_a_blip_shorter_than_the_minimum_duration_is_not_confirmed():
    n = 100
    tilt = np.zeros(n)
    tilt[40:43] = math.radians(10.0)  # 30 ms, min_duration 80 ms
    events, intervals = run(np.zeros(n), tilt, np.zeros(n, bool))
    assert events[0].kind is EventKind.MAKE and events[0].t_decided == pytest.approx(0.40)  # fires at once
    assert len(intervals) == 1 and not intervals[0].confirmed


def _impact(n: int, at: int, stop_after: int, spike_len: int = 3):
    accel = np.full(n, 0.05)
    accel[at : at + spike_len] = [12.0, 4.0, 1.5][:spike_len] + [1.5] * max(0, spike_len - 3)
    moving = np.zeros(n, bool)
    moving[:stop_after] = True
    return accel, np.zeros(n), moving


def test_a_head_on_impact_is_held_while_the_arm_rests():
    accel, tilt, moving = _impact(200, 50, 55)  # spike while moving, arm stopped 50 ms later
    moving[150:] = True  # the retract
    _, intervals = run(accel, tilt, moving)
    (iv,) = intervals
    assert iv.confirmed
    assert iv.t_make == pytest.approx(0.495)
    assert iv.t_break == pytest.approx(1.50)


def test_spikes_that_are_not_impacts_are_rejected():
    # the arm at rest when the spike shows, or from the next sample on (its own stop, imperfectly subtracted)
    for stop in (50, 51):
        accel, tilt, moving = _impact(200, 50, stop)
        _, intervals = run(accel, tilt, moving)
        assert len(intervals) == 1 and not intervals[0].confirmed
    # a sustained acceleration (longer than spike_max), then rest: a transit move, not an impact
    accel, tilt, moving = _impact(200, 50, 70, spike_len=15)
    _, intervals = run(accel, tilt, moving)
    assert len(intervals) == 1 and not intervals[0].confirmed
    # a spike while the arm brakes, then rest: the end of a move
    accel, tilt, _ = _impact(200, 50, 55)
    speed = np.concatenate([np.full(46, 0.5), np.linspace(0.5, 0.0, 9), np.zeros(145)])
    machine = ContactStateMachine(TH)
    events = [e for i in range(200) for e in machine.update(i * DT, accel[i], tilt[i], speed[i])] + machine.finish()
    assert not intervals_from_events(events)[0].confirmed
    # ... or starts braking right at the spike (the step in the drives' acceleration at a move's end)
    speed = np.concatenate([np.full(51, 0.5), np.linspace(0.475, 0.0, 8), np.zeros(141)])
    machine = ContactStateMachine(TH)
    events = [e for i in range(200) for e in machine.update(i * DT, accel[i], tilt[i], speed[i])] + machine.finish()
    assert not intervals_from_events(events)[0].confirmed
    # a spike while the arm keeps moving (a bump, no contact)
    accel, tilt, moving = _impact(200, 50, 200)
    _, intervals = run(accel, tilt, moving)
    assert len(intervals) == 1 and not intervals[0].confirmed


def test_alignment_is_robust_to_contacts_among_the_free_air_samples():
    rng = np.random.default_rng(7)
    n = 600
    truth = Rotation.from_euler("ZYX", [rng.uniform(-180, 180), 1.0, -0.5], degrees=True)  # base_R_earth
    neutral = Rotation.random(n, random_state=11)
    noise = Rotation.from_rotvec(rng.normal(0.0, math.radians(1.0) / math.sqrt(3), (n, 3)))
    measured = truth.inv() * neutral * noise
    bent = rng.random(n) < 0.3  # 30 % of the samples are tilted contacts, 10..40 degrees
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    bend = Rotation.from_rotvec(axis * np.radians(rng.uniform(10, 40, n))[:, None])
    measured = Rotation.concatenate([measured[i] * bend[i] if bent[i] else measured[i] for i in range(n)])
    est = estimate_alignment(measured.as_quat(), neutral.as_matrix())
    assert (est.rotation.inv() * truth).magnitude() < math.radians(0.15)
    assert est.used <= n - bent.sum() + 5
    with pytest.raises(InputError, match="free-air"):
        estimate_alignment(measured.as_quat()[:3], neutral.as_matrix()[:3])


def test_the_arms_own_acceleration_is_unknown_across_a_gap_in_the_joint_states():
    from hapticli.detection.channels import arm_motion_known

    t_joints = np.concatenate([np.arange(0.0, 1.0, 0.01), np.arange(1.1, 2.0, 0.01)])  # 100 ms without TPDOs
    t = np.arange(0.005, 2.0, 0.01)
    known = arm_motion_known(t_joints, t, step=0.01, max_delay=0.02)
    assert not known[(t > 1.0) & (t < 1.09)].any()
    assert known[(t < 0.95) | (t > 1.15)].all()


def test_a_bump_before_a_late_tilt_is_split_from_the_contact_that_tilts():
    n = 60
    accel, tilt, moving = np.zeros(n), np.zeros(n), np.ones(n, bool)
    accel[10] = 3.0  # a bump while the arm moves steadily, no tilt, no rest
    tilt[25:] = math.radians(15.0)  # 150 ms later the pad touches and tilts
    events, intervals = run(accel, tilt, moving)
    assert [e.kind for e in events] == [EventKind.MAKE, EventKind.BREAK, EventKind.MAKE, EventKind.BREAK]
    assert [iv.confirmed for iv in intervals] == [False, True]
    assert intervals[1].t_make == pytest.approx(24.5 * DT)  # the tilt's edge, not the bump
    # a tilt right after the impact is the same contact (a pad tilts within a sample or two of touching)
    tilt[:] = 0.0
    tilt[12:] = math.radians(15.0)
    events, intervals = run(accel, tilt, moving)
    assert len(intervals) == 1 and intervals[0].confirmed
    assert intervals[0].t_make == pytest.approx(9.5 * DT)


def test_a_tilt_within_the_timing_allowance_of_a_fast_move_is_no_contact():
    def contacts(speed: float) -> int:
        machine = ContactStateMachine(TH)
        events = []
        for i in range(50):
            events += machine.update(i * DT, 0.0, math.radians(7.0) if 10 <= i < 40 else 0.0, speed)
        return sum(iv.confirmed for iv in intervals_from_events(events + machine.finish()))

    assert contacts(0.2) == 1  # a guarded approach: 7 deg is a contact
    assert contacts(0.2 + math.radians(3.0) / TIMING_ALLOWANCE) == 0  # a transit move: 3 deg of it is timing
