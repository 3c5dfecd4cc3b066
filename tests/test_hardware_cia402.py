"""CiA 402 profile: state decoding and transitions, and the host driver against emulated drives."""

from __future__ import annotations

import uuid
from dataclasses import replace

import can
import numpy as np
import pytest
from support.joints import wait_reached

from hapticli.config.arm import load_arm
from hapticli.errors import ConfigError, HardwareError, InputError
from hapticli.hardware import cia402
from hapticli.hardware.canopen_bus import CanOpenJointBus, open_can_bus
from hapticli.hardware.cia402 import Command, State
from hapticli.hardware.clock import ScaledClock
from hapticli.sim.emulated_drive import EmulatedArm

ARM = load_arm("planar4")


@pytest.mark.parametrize(
    "sw, state",
    [
        (0x0250, State.SWITCH_ON_DISABLED),
        (0x0231, State.READY_TO_SWITCH_ON),
        (0x0233, State.SWITCHED_ON),
        (0x1637, State.OPERATION_ENABLED),
        (0x0217, State.QUICK_STOP_ACTIVE),
        (0x0218, State.FAULT),
        (0x021F, State.FAULT_REACTION_ACTIVE),
        (0x0000, State.NOT_READY_TO_SWITCH_ON),
    ],
)
def test_decode_state(sw, state):
    assert cia402.decode_state(sw) is state


def test_status_bits_decode_back_to_their_state():
    for state in State:
        assert cia402.decode_state(cia402.status_bits(state)) is state


def test_host_path_reaches_operation_enabled_from_every_resting_state():
    for start in (State.FAULT, State.SWITCH_ON_DISABLED, State.READY_TO_SWITCH_ON, State.SWITCHED_ON):
        state, previous_cw = start, 0
        for _ in range(4):
            command = cia402.command_towards_enabled(state)
            if command is None:
                break
            state = cia402.transition(state, cia402.decode_command(command.value, previous_cw))
            previous_cw = command.value
        assert state is State.OPERATION_ENABLED, start


def test_fault_reset_needs_a_rising_edge():
    assert cia402.decode_command(0x80, 0x00) is Command.FAULT_RESET
    assert cia402.decode_command(0x80, 0x80) is None
    assert cia402.decode_command(0x02, 0x0F) is Command.QUICK_STOP


@pytest.fixture
def rig():
    """Emulated planar4 drives and the host driver on a fresh virtual channel, 4x faster than real time."""
    channel = f"test-{uuid.uuid4().hex}"
    clock = ScaledClock(4.0, start=0.0)
    arm = EmulatedArm(ARM, channel, clock, q0=[0.1, 0.0, 0.0, 0.0])
    bus = can.Bus(interface="virtual", channel=channel)
    host = CanOpenJointBus(ARM, bus, clock)
    yield arm, host, clock
    host.close()
    bus.shutdown()
    arm.close()


def test_enable_move_and_target_reached(rig):
    arm, host, clock = rig
    host.enable()
    first = host.latest()
    assert all(cia402.decode_state(int(sw)) is State.OPERATION_ENABLED for sw in first.statusword)
    np.testing.assert_allclose(first.position, [0.1, 0, 0, 0], atol=1 / ARM.joints[0].counts_per_radian)
    samples = []
    host.subscribe(samples.append)
    target = np.array([1.0, -0.6, 0.4, 0.2])
    host.move_to(target)
    assert wait_reached(host, ARM, target, clock, timeout=10.0)
    last = host.latest()
    cpr = ARM.joints[0].counts_per_radian
    np.testing.assert_allclose(last.position, target, atol=1.0 / cpr)  # integer encoder counts
    np.testing.assert_allclose(arm.positions(), target, atol=0.5 / cpr + 1e-9)  # set-points are whole counts
    assert all(int(sw) & cia402.SW_TARGET_REACHED for sw in last.statusword)
    speeds = np.abs([s.velocity for s in samples])
    assert speeds.max() > 0.5 * ARM.joints[0].max_velocity  # it moved, and the velocity TPDO arrived
    assert np.all(speeds <= np.array([j.max_velocity for j in ARM.joints]) * 1.01)


def test_drive_fault_halts_every_drive_and_names_the_node(rig):
    arm, host, clock = rig
    host.enable()
    target = np.array([2.0, 1.0, 1.0, 1.0])
    host.move_to(target)
    arm.drive(3).inject_fault(0x2310)
    with pytest.raises(HardwareError, match=r"node 3 \(wrist\).*0x2310"):
        wait_reached(host, ARM, target, clock, timeout=10.0)
    states = [d.state for d in arm.drives]
    assert states[2] is State.FAULT
    assert all(s is State.SWITCH_ON_DISABLED for i, s in enumerate(states) if i != 2)
    with pytest.raises(HardwareError, match="node 3"):
        host.move_to(np.zeros(4))


def test_node_that_does_not_answer_is_named(rig):
    arm, host, _ = rig
    arm.drive(2).unplug()
    with pytest.raises(HardwareError, match=r"node 2 \(elbow\).*no answer"):
        host.enable()
    assert arm.drive(1).state is State.SWITCH_ON_DISABLED  # the drive already enabled was halted


def test_node_lost_mid_run_is_named(rig):
    arm, host, clock = rig
    host.enable()
    arm.drive(4).unplug()
    target = np.array([0.5, 0.0, 0.0, 0.0])
    with pytest.raises(HardwareError, match=r"node 4 \(finger\)"):
        host.move_to(target)
        wait_reached(host, ARM, target, clock, timeout=10.0)


def test_silent_drive_is_lost_by_the_tpdo_watchdog(rig):
    arm, host, clock = rig
    host.enable()
    target = np.array([2.0, 0.0, 0.0, 0.0])
    host.move_to(target)
    arm.drive(4).unplug()
    with pytest.raises(HardwareError, match=r"node 4 \(finger\).*no TPDO"):
        wait_reached(host, ARM, target, clock, timeout=30.0)
    assert arm.drive(1).state is State.SWITCH_ON_DISABLED  # the others were halted


def test_quick_stop_ramps_down_short_of_the_target(rig):
    arm, host, clock = rig
    host.enable()
    host.move_to(np.array([2.5, 0.0, 0.0, 0.0]))
    clock.sleep(0.5)
    host.quick_stop()
    clock.sleep(1.0)
    drive = arm.drive(1)
    assert drive.state is State.SWITCH_ON_DISABLED  # quick stop option 2: stop, then switch on disabled
    assert drive.velocity == 0.0
    assert 0.2 < drive.position < 2.0


def test_joint_target_outside_limits_moves_nothing(rig):
    arm, host, clock = rig
    host.enable()
    before = [d.node.sdo[cia402.TARGET_POSITION].raw for d in arm.drives]
    with pytest.raises(InputError, match="joint elbow"):
        host.move_to(np.array([0.5, 3.0, 0.0, 0.0]))
    assert [d.node.sdo[cia402.TARGET_POSITION].raw for d in arm.drives] == before
    assert wait_reached(host, ARM, np.array([0.1, 0.0, 0.0, 0.0]), clock, timeout=1.0)
    np.testing.assert_allclose(arm.positions(), [0.1, 0, 0, 0], atol=1e-9)


def test_unknown_can_interface_is_a_config_error():
    with pytest.raises(ConfigError, match="nosuchcan"):
        open_can_bus(replace(ARM.bus, interface="nosuchcan", channel="x"))


def test_bus_opened_from_the_arm_file():
    """With no bus given, the driver opens the arm file's python-can interface/channel itself."""
    channel = f"test-{uuid.uuid4().hex}"
    arm_cfg = replace(ARM, bus=replace(ARM.bus, interface="virtual", channel=channel, bitrate=None))
    clock = ScaledClock(4.0, start=0.0)
    drives = EmulatedArm(arm_cfg, channel, clock)
    host = CanOpenJointBus(arm_cfg, None, clock)
    try:
        host.enable()
        host.move_to(np.array([0.3, 0.0, 0.0, 0.0]))
        assert wait_reached(host, arm_cfg, np.array([0.3, 0.0, 0.0, 0.0]), clock, timeout=10.0)
        assert f"virtual:{channel}" in host.bus_name
    finally:
        host.close()
        drives.close()
    assert drives.drive(1).state is State.SWITCH_ON_DISABLED  # close() stopped and disabled the drives
