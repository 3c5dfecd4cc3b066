"""How the recorder moves and records, and what a run reports: the values every part of record/ shares."""

from __future__ import annotations

from dataclasses import dataclass

from hapticli.errors import HardwareError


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
