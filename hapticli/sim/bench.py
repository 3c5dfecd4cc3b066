"""The simulated benches: emulated drives, emulated Arduino and the world, opened like real hardware.

simulated_bench opens the bench the sim file asks for: lock-step (the default, lockstep_bench below) or
real-time. On the real-time bench one ScaledClock drives everything. The arm's CiA 402 drives are
emulated on a private python-can `virtual` channel and the host talks to them through the same
CanOpenJointBus as to a real arm; the emulated Arduino writes BNO055 frames into a pty that the same
SerialSensorLink opens by its path. Every frame's registers come from the world simulation, stepped with
the drives' TRUE joint angles (the world's arm has link-length errors, the drives report whole encoder
counts), so the recorder sees exactly what it would see on a real bench: joint states over CAN and IMU
frames over serial, nothing else.

lockstep_bench is the same bench with the transport threads taken out (sim/lockstep.py): the same drives
on a synchronous loopback CAN link (sim/loopback_can.py) under the same CanOpenJointBus, the same sketch's
frames through the same decoder, all on a LockstepClock. The real-time bench tests the real-time code
paths; the lock-step one makes sessions fast and repeatable.
"""

from __future__ import annotations

import bisect
import contextlib
import itertools
import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import can
import canopen
import numpy as np
import trimesh

from hapticli.config.arm import ArmConfig
from hapticli.hardware.bno055_frame import RawRegisters
from hapticli.hardware.canopen_bus import CanOpenJointBus
from hapticli.hardware.clock import Clock, ScaledClock
from hapticli.hardware.joints import JointBus
from hapticli.hardware.sensor import SensorLink, SerialSensorLink
from hapticli.sim import loopback_can
from hapticli.sim.config import SimConfig
from hapticli.sim.emulated_arduino import ArduinoSketch, EmulatedArduino
from hapticli.sim.emulated_drive import EmulatedDrive
from hapticli.sim.lockstep import LockstepClock, LockstepSensorLink
from hapticli.sim.sensor_model import Bno055Model
from hapticli.sim.world import World

_channels = itertools.count()
# physics steps (2 ms each) of drive history kept at least: 10 s of session time, so that an emulated
# Arduino that a starved host lets fall seconds behind still simulates each frame with the arm's pose at
# the frame's own time (its IMU stream is then late, as a real one behind a congested USB link would be,
# but not wrong)
_HISTORY_STEPS = 5000

TrueContact = tuple[float, float, np.ndarray, np.ndarray]


class WorldTruth:
    """The world's true contacts handed out once each (a recorder's TruthSource)."""

    def __init__(self, world: World, clock: Clock) -> None:
        self.world = world
        self.clock = clock
        self._given = 0

    def _take(self, close_open: bool) -> list[TrueContact]:
        out = []
        for c in self.world.completed_contacts()[self._given :]:
            if math.isnan(c.t_break) and not close_open:
                break
            t_break = c.t_break if not math.isnan(c.t_break) else max(c.t_make, self.clock.now())
            out.append((c.t_make, t_break, c.point, c.normal, c.on_rim))
        self._given += len(out)
        return out

    def drain(self) -> list[TrueContact]:
        return self._take(close_open=False)

    def finish(self) -> list[TrueContact]:
        return self._take(close_open=True)


@dataclass
class SimulatedBench:
    """The opened simulated hardware: hand `joints`, `sensor` and `clock` to the recorder."""

    arm: ArmConfig
    sim: SimConfig
    clock: Clock
    joints: JointBus
    sensor: SensorLink
    world: World
    drives: list[_TimedDrive]  # the emulated drives (fault injection, true angles)
    arduino: ArduinoSketch  # an EmulatedArduino on the emulated bench (its pty: fault injection)
    truth: WorldTruth

    def reference_stl(self) -> bytes:
        """The object's true mesh in the base frame, as binary STL."""
        return self.world.mesh.export(file_type="stl")

    def metadata(self) -> dict[str, str]:
        """The 'sim' metadata record: what it takes to re-simulate the session, and the true arm errors."""
        true_links = [np.round(j.origin_xyz, 6).tolist() for j in self.world.true_arm.joints]
        return {
            "toml": self.sim.source,
            "seed": str(self.sim.seed),
            "object": self.sim.object.name,
            "time_scale": "lockstep" if isinstance(self.clock, LockstepClock) else repr(self.sim.time_scale),
            "true_joint_origins": repr(true_links),
            "true_tip_xyz": repr(np.round(self.world.true_arm.tip_xyz, 6).tolist()),
        }


class _TimedDrive(EmulatedDrive):
    """An EmulatedDrive that also keeps the session times of its recent states.

    A drive thread steps its physics once per tick and the Arduino's thread may run late on a busy
    machine, so the drive's current position belongs to another instant than the frame being made; the
    world differentiates positions twice (acceleration), which would turn that jitter into fake impacts.
    With a short history of timed states the source takes the angle at the frame's own time.
    """

    def power_up(self, position: float = 0.0) -> EmulatedDrive:
        self.state_time = self.clock.now()
        self._times: list[float] = [self.state_time]
        self._angles: list[float] = [float(position)]
        return super().power_up(position)

    def _step(self, dt: float) -> None:  # _run integrates exactly the clock's elapsed time in these steps
        super()._step(dt)
        self.state_time += dt
        self._times.append(self.state_time)
        self._angles.append(self.position)
        if len(self._times) > 2 * _HISTORY_STEPS:  # trim in blocks: amortised O(1) per step
            del self._times[:_HISTORY_STEPS]
            del self._angles[:_HISTORY_STEPS]

    def angle_at(self, t: float) -> float:
        """The true joint angle at session time t: interpolated in the history, extrapolated past its end."""
        with self._lock:
            if t >= self.state_time:
                return self.position + self.velocity * (t - self.state_time)
            k = bisect.bisect_right(self._times, t)
            if k == 0:
                return self._angles[0]
            t0, t1 = self._times[k - 1], self._times[k]
            a0, a1 = self._angles[k - 1], self._angles[k]
        return a0 + (a1 - a0) * (t - t0) / (t1 - t0) if t1 > t0 else a1


def _drives(arm: ArmConfig, bus: can.BusABC, clock: Clock) -> tuple[canopen.Network, list[_TimedDrive]]:
    """One emulated drive per joint, on its own network over `bus` (as EmulatedArm, with timed drives)."""
    network = canopen.Network(bus)
    return network, [_TimedDrive(j.node_id, j, network, clock) for j in arm.joints]


def _initial(arm: ArmConfig, q0: np.ndarray | None) -> list[float]:
    return [float(q) for q in (arm.home if q0 is None else q0)]


def _source_at(world: World, model: Bno055Model, drives: list[_TimedDrive]) -> Callable[[float], RawRegisters]:
    """The Arduino's register source, with the drives' true angles at the frame's own time t."""

    def source(t: float) -> RawRegisters:
        return model.registers(world.step(t, np.array([d.angle_at(t) for d in drives])))

    return source


def _stop_drives(network: canopen.Network, drives: list[_TimedDrive]) -> None:
    for drive in drives:
        drive.stop()
    network.disconnect()


def _world(arm: ArmConfig, sim: SimConfig, mesh: trimesh.Trimesh | None) -> tuple[World, Bno055Model]:
    rng_world, rng_sensor = sim.rng().spawn(2)  # fixed order: the same seed gives the same world and noise
    return World(arm, sim, rng_world, mesh), Bno055Model(sim.sensor, rng_sensor)


@contextlib.contextmanager
def simulated_bench(
    arm: ArmConfig, sim: SimConfig, q0: np.ndarray | None = None, mesh: trimesh.Trimesh | None = None
) -> Iterator[SimulatedBench]:
    """Bring up drives (at joint angles q0, default the arm's home pose), Arduino and world (with `mesh` in the base
    frame instead of the sim file's object, e.g. the one a plan was made for); tear all down on exit.
    The sim file's `lockstep` key (true by default) chooses lockstep_bench instead."""
    if sim.lockstep:
        with lockstep_bench(arm, sim, q0, mesh) as bench:
            yield bench
        return
    clock = ScaledClock(sim.time_scale)
    world, model = _world(arm, sim, mesh)
    channel = f"hapticli-sim-{os.getpid()}-{next(_channels)}"
    with contextlib.ExitStack() as stack:
        network, drives = _drives(arm, can.Bus(interface="virtual", channel=channel, receive_own_messages=False), clock)
        network.connect()
        for drive, q in zip(drives, _initial(arm, q0), strict=True):
            drive.start(q)
        stack.callback(_stop_drives, network, drives)
        host_bus = can.Bus(interface="virtual", channel=channel)
        stack.callback(host_bus.shutdown)
        joints = stack.enter_context(CanOpenJointBus(arm, host_bus, clock))
        # the Arduino last, right before its reader: frames queued in the pty before anyone reads them are
        # a backlog that arrives all at once
        arduino = EmulatedArduino(_source_at(world, model, drives), clock, rate_hz=sim.sensor.rate_hz)
        stack.callback(arduino.close)
        arduino.start()
        sensor = stack.enter_context(SerialSensorLink(arduino.port, arm.sensor.baudrate, clock))
        yield SimulatedBench(arm, sim, clock, joints, sensor, world, drives, arduino, WorldTruth(world, clock))


@contextlib.contextmanager
def lockstep_bench(
    arm: ArmConfig, sim: SimConfig, q0: np.ndarray | None = None, mesh: trimesh.Trimesh | None = None
) -> Iterator[SimulatedBench]:
    """The bench of simulated_bench on a LockstepClock: drives stepped by the clock on a loopback CAN
    link, the sketch's frames decoded at their own instants. Session time starts at 0 (the Unix epoch in
    a viewer): every run then does the same float arithmetic, so the same seed gives the same file."""
    clock = LockstepClock(start=0.0)
    world, model = _world(arm, sim, mesh)
    channel = f"hapticli-lockstep-{os.getpid()}-{next(_channels)}"
    with contextlib.ExitStack() as stack:
        network, drives = _drives(arm, loopback_can.LoopbackBus(f"{channel}-drives"), clock)
        stack.callback(network.disconnect)
        for drive, q in zip(drives, _initial(arm, q0), strict=True):
            drive.power_up(q)
        joints = CanOpenJointBus(arm, loopback_can.LoopbackBus(f"{channel}-host"), clock)
        stack.callback(joints.network.disconnect)
        stack.callback(joints.close)
        loopback_can.connect(network, joints.network)

        def step_drives(t: float) -> None:
            for drive in drives:
                drive.advance(t)

        clock.every(drives[0].tick_s, step_drives)  # each drive thread's own tick on the emulated bench
        sketch = ArduinoSketch(_source_at(world, model, drives), clock, rate_hz=sim.sensor.rate_hz)
        sensor = stack.enter_context(LockstepSensorLink(sketch, clock, name=f"{channel}-sensor"))
        yield SimulatedBench(arm, sim, clock, joints, sensor, world, drives, sketch, WorldTruth(world, clock))
