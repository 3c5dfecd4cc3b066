"""The lock-step clock and its links: tasks at exact instants, a sleeper that alone moves time, the
plan/stream handshake (the stream thread has handled every frame before the sleeper wakes), and CANopen
over the loopback bus answering before `send` returns."""

from __future__ import annotations

import threading

import can
import canopen
import numpy as np
import pytest
from support.joints import wait_reached

from hapticli.config.arm import load_arm
from hapticli.errors import HardwareError
from hapticli.hardware import cia402
from hapticli.hardware.bno055_frame import RawRegisters
from hapticli.sim import loopback_can
from hapticli.sim.emulated_arduino import ArduinoSketch
from hapticli.sim.emulated_drive import EmulatedDrive
from hapticli.sim.lockstep import LockstepClock, LockstepSensorLink

REGS = RawRegisters(
    quaternion=(16384, 0, 0, 0), linear_acceleration=(0, 0, 0), gravity=(0, 0, 980), gyro=(0, 0, 0), calibration=0xFF
)


def test_tasks_run_at_their_instants_in_order_and_a_lone_sleeper_moves_time():
    clock = LockstepClock(start=100.0)
    seen: list[tuple[str, float]] = []
    clock.every(0.002, lambda t: seen.append(("drive", t)))
    clock.every(0.010, lambda t: seen.append(("frame", t)))
    clock.sleep(0.02)
    assert clock.now() == pytest.approx(100.02, abs=1e-12)
    frames = [t for k, t in seen if k == "frame"]
    np.testing.assert_allclose(frames, [100.0, 100.01, 100.02], atol=1e-12)
    assert len([k for k, _ in seen if k == "drive"]) == 11  # 0, 2, ..., 20 ms
    # at a shared instant the task registered first runs first (drives before the frame that reads them)
    at_10ms = [k for k, t in seen if abs(t - 100.01) < 1e-9]
    assert at_10ms == ["drive", "frame"]


def test_the_sleeper_wakes_only_after_the_stream_thread_handled_every_frame_up_to_its_time():
    clock = LockstepClock()
    sketch = ArduinoSketch(lambda t: REGS, clock, rate_hz=100.0)
    link = LockstepSensorLink(sketch, clock)
    handled: list[float] = []
    stop = threading.Event()

    def stream() -> None:
        while not stop.is_set():
            for s in link.read(0.02):
                handled.append(s.t)

    reader = threading.Thread(target=stream, daemon=True)
    reader.start()
    lags = []
    for _ in range(50):
        clock.sleep(0.01)
        lags.append(clock.now() - handled[-1])  # the frame of this very instant is already handled
    stop.set()
    reader.join()
    assert max(lags) < 1e-9
    np.testing.assert_allclose(np.diff(handled), 0.01, atol=1e-9)
    assert link.stats.frames == len(handled) and link.stats.lost == 0


def test_an_unplugged_link_fails_the_next_read():
    clock = LockstepClock()
    link = LockstepSensorLink(ArduinoSketch(lambda t: REGS, clock), clock)
    clock.sleep(0.05)
    assert len(link.read(0.0)) == 6
    link.unplug()
    with pytest.raises(HardwareError, match="connection lost"):
        link.read(0.01)


def test_sdo_over_the_loopback_bus_is_answered_before_send_returns():
    arm = load_arm("planar4")
    clock = LockstepClock()
    drives_net = canopen.Network(loopback_can.LoopbackBus("drives"))
    drive = EmulatedDrive(1, arm.joints[0], drives_net, clock).power_up(0.0)
    host_net = canopen.Network(loopback_can.LoopbackBus("host"))
    node = canopen.RemoteNode(1, cia402.object_dictionary(1))
    host_net.add_node(node)
    loopback_can.connect(drives_net, host_net)
    try:
        node.sdo.RESPONSE_TIMEOUT = 0.001  # nothing may wait: the answer is there when send returns
        assert node.sdo[cia402.DEVICE_TYPE].raw & 0xFFFF == 402
        node.sdo[cia402.TARGET_POSITION].raw = 1234
        assert drive.node.sdo[cia402.TARGET_POSITION].raw == 1234
    finally:
        host_net.disconnect()
        drives_net.disconnect()
    virtual = can.Bus(interface="virtual", channel="lockstep-test")
    try:
        with pytest.raises(TypeError):
            loopback_can.connect(canopen.Network(virtual), host_net)
    finally:
        virtual.shutdown()


def test_a_wait_shorter_than_a_nanosecond_still_moves_time():
    """Loops like `while now < t_end: sleep(t_end - now)` must end even when t_end - now rounds to 0 ns."""
    clock = LockstepClock()
    t_end = clock.now() + 0.0100000000001
    steps = 0
    while clock.now() < t_end and steps < 100:
        clock.sleep(t_end - clock.now())
        steps += 1
    assert clock.now() >= t_end and steps <= 3


def test_every_arm_sample_pairs_each_drives_position_with_its_velocity_of_the_same_cycle():
    """A drive sends its state TPDO before its velocity TPDO: an arm sample completed on the last state
    TPDO would carry that drive's velocity from the cycle before (10 ms stale while accelerating)."""
    from hapticli.sim.bench import lockstep_bench
    from hapticli.sim.config import load_sim_config

    arm = load_arm("planar4")
    with lockstep_bench(arm, load_sim_config(None, overrides={"lockstep": True})) as bench:
        errors: list[np.ndarray] = []

        def compare(sample) -> None:
            true = np.array([d.velocity for d in bench.drives])
            errors.append(np.abs(np.asarray(sample.velocity) - true))

        bench.joints.subscribe(compare)
        bench.joints.enable()
        bench.joints.move_to(np.full(arm.dof, 0.3))
        assert wait_reached(bench.joints, arm, np.full(arm.dof, 0.3), bench.clock, 5.0)
    errors_arr = np.array(errors)
    resolution = max(1.0 / j.counts_per_radian for j in arm.joints)  # the velocity object's LSB
    assert len(errors_arr) > 20 and errors_arr.max() <= resolution
