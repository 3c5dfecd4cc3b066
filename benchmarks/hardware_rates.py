"""Measure the emulated hardware links: BNO055 frame rate / lost / CRC errors, TPDO rate per drive.

Runs the emulated Arduino (pty -> SerialSensorLink) and an emulated arm (virtual CAN -> CanOpenJointBus,
moving back and forth) for N seconds of session time and prints a table. Usage:

    PYTHONPATH=. python benchmarks/hardware_rates.py [--seconds 60] [--rate 1.0] [--arm planar4]
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from pathlib import Path

import can
import numpy as np

from hapticli.config.arm import load_arm
from hapticli.hardware.bno055_frame import RawRegisters
from hapticli.hardware.canopen_bus import CanOpenJointBus
from hapticli.hardware.clock import ScaledClock
from hapticli.hardware.sensor import SerialSensorLink
from hapticli.sim.emulated_arduino import EmulatedArduino
from hapticli.sim.emulated_drive import EmulatedArm

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the fixtures in tests/support
from support.joints import wait_reached

STILL = RawRegisters(
    quaternion=(16384, 0, 0, 0),
    linear_acceleration=(0, 0, 0),
    gravity=(0, 0, 981),
    gyro=(0, 0, 0),
    calibration=0xFF,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="session seconds to run (default 60)")
    parser.add_argument("--rate", type=float, default=1.0, help="clock speed-up (1 = real time)")
    parser.add_argument("--arm", default="planar4")
    args = parser.parse_args()

    arm = load_arm(args.arm)
    clock = ScaledClock(args.rate)
    channel = f"bench-{os.getpid()}"
    drives = EmulatedArm(arm, channel, clock)
    arduino = EmulatedArduino(lambda t: STILL, clock).start()
    link = SerialSensorLink(arduino.port, arm.sensor.baudrate, clock)
    host_bus = can.Bus(interface="virtual", channel=channel)
    joints = CanOpenJointBus(arm, host_bus, clock)
    joints.enable()
    stop = threading.Event()

    def shuttle() -> None:  # keep the drives busy: back and forth between two poses
        poses = [0.4 * arm.lower + 0.6 * arm.upper, 0.6 * arm.lower + 0.4 * arm.upper]
        k = 0
        while not stop.is_set():
            joints.move_to(poses[k % 2])
            wait_reached(joints, arm, poses[k % 2], clock, timeout=10.0)
            k += 1

    mover = threading.Thread(target=shuttle, daemon=True)
    while link.read(timeout=0.0):  # drain what queued up while the drives were enabled
        pass
    samples = 0
    sent_frames0 = arduino.sent
    t0, wall0 = clock.now(), time.monotonic()
    tpdo0 = joints.tpdo_counts
    sent0 = [d.tpdo_sent.get(0x180 + d.node.id, 0) for d in drives.drives]
    skipped0 = [d.tpdo_skipped for d in drives.drives]
    mover.start()
    delays = []  # how long after its (mapped) stamp a sample reached the caller
    while clock.now() - t0 < args.seconds:
        batch = link.read(timeout=0.1)
        now = clock.now()
        samples += len(batch)
        delays += [now - s.t for s in batch]
    elapsed = clock.now() - t0
    wall = time.monotonic() - wall0
    tpdo = joints.tpdo_counts - tpdo0
    sent = [d.tpdo_sent.get(0x180 + d.node.id, 0) - s for d, s in zip(drives.drives, sent0, strict=True)]
    skipped = [d.tpdo_skipped - s for d, s in zip(drives.drives, skipped0, strict=True)]  # TPDO1 + TPDO2
    stats, sent_frames = link.stats, arduino.sent - sent_frames0
    stop.set()
    mover.join()

    print(f"emulated hardware over {elapsed:.1f} s session time ({wall:.1f} s wall, clock x{args.rate:g})")
    header = f"{'link':<26}{'rate (Hz)':>10}{'received':>10}{'sent':>7}{'lost':>6}{'CRC err':>9}{'late-skip':>11}"
    print(header)
    print(
        f"{'BNO055 frames (pty)':<26}{samples / elapsed:>10.2f}{samples:>10d}{sent_frames:>7d}"
        f"{stats.lost:>6d}{stats.crc_errors:>9d}{'-':>11}"
    )
    for joint, n, s, k in zip(arm.joints, tpdo, sent, skipped, strict=True):
        name = f"TPDO1 node {joint.node_id} ({joint.name})"
        print(f"{name:<26}{n / elapsed:>10.2f}{int(n):>10d}{s:>7d}{s - int(n):>6d}{'-':>9}{k // 2:>11d}")
    print(
        f"configured TPDO period {arm.bus.tpdo_period_ms} ms ({1000 / arm.bus.tpdo_period_ms:.0f} Hz); "
        f"sensor 100 Hz; IMU sample delay median {1000 * np.median(delays):.2f} ms, "
        f"95th percentile {1000 * np.percentile(delays, 95):.2f} ms"
    )
    print("late-skip: TPDO1 event-timer slots the emulated drive's thread woke too late for (host load)")
    joints.close()
    host_bus.shutdown()
    link.close()
    arduino.close()
    drives.close()


if __name__ == "__main__":
    main()
