"""CanOpenJointBus: the arm's CiA 402 drives over CANopen (`canopen` on any python-can interface).

Set-up per drive: an SDO probe (device type must be CiA 402), NMT pre-operational, TPDO1 = statusword
0x6041 + actual position 0x6064 and TPDO2 = actual velocity 0x606C every `tpdo_period_ms` (event timer),
profile position mode with the joint's velocity/acceleration limits, NMT operational, then the state
machine walked to Operation Enabled (cia402.command_towards_enabled). Set-points go by SDO with the
new-set-point / acknowledge handshake, which needs no RPDO mapping and confirms every set-point.

canopen's profiles/p402.py (BaseNode402) is not used: it reads the whole PDO configuration back over SDO
on set-up, keys its timeouts to wall time (wrong under a ScaledClock), and its state machine helper and
our emulated drive would then encode the profile twice; hardware/cia402.py is the one place for it.

Safety: a fault bit in a TPDO, an EMCY, an SDO timeout or abort, or a drive whose TPDOs stop, halts every
drive (quick stop, then disable voltage) from a separate thread and makes the next call raise a
HardwareError that names the node id, joint and bus. A faulted bus stays faulted: close it and open anew.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import can
import canopen
import numpy as np
from canopen.emcy import EmcyError
from canopen.pdo import PdoMap

from hapticli.config.arm import ArmConfig, BusConfig, JointConfig
from hapticli.errors import ConfigError, HardwareError
from hapticli.hardware import cia402, one_line
from hapticli.hardware.cia402 import Command, State
from hapticli.hardware.clock import Clock, WallClock
from hapticli.hardware.joints import JointBus, check_targets
from hapticli.samples import JointSample

log = logging.getLogger(__name__)

_STATE_STEP_TIMEOUT_S = 1.0  # wall seconds a drive may take for one state machine transition
_ACK_TIMEOUT_S = 0.5  # wall seconds for a set-point acknowledge
_NOTIFIER_CYCLE_S = 0.05  # bus thread poll period: bounds how long close() waits for it
_LOST_WALL_S = 0.5  # a drive must also be silent this long in wall time to count as lost
_STOP_TIMEOUT_S = 3.0  # wall seconds a quick stop may take before the power stage is switched off anyway


def bus_name(cfg: BusConfig) -> str:
    """How errors name a bus: 'socketcan:can0', or the python-can config file."""
    if cfg.config_file:
        return f"python-can config {cfg.config_file}"
    return f"{cfg.interface}:{cfg.channel}"


def open_can_bus(cfg: BusConfig) -> can.BusABC:
    """A python-can bus from the arm file's [bus] table; one-line errors for what cannot be opened."""
    try:
        if cfg.config_file:
            config = can.util.load_file_config(cfg.config_file)
            if not config:
                raise ConfigError(f"bus config file {cfg.config_file}: missing or has no [default] section")
            return can.Bus(**config)
        kwargs = {} if cfg.bitrate is None else {"bitrate": cfg.bitrate}
        return can.Bus(interface=cfg.interface, channel=cfg.channel, **kwargs)
    except can.CanInterfaceNotImplementedError as exc:
        raise ConfigError(f"CAN bus {bus_name(cfg)}: {one_line(exc)}") from None
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        raise HardwareError(f"CAN bus {bus_name(cfg)}: cannot open ({one_line(exc)})") from None


# What the host maps into each drive's TPDOs (_configure_tpdos), in mapping order
TPDO_LAYOUT = {1: (cia402.STATUSWORD, cia402.POSITION_ACTUAL), 2: (cia402.VELOCITY_ACTUAL,)}


def _tpdo_value(pdo: PdoMap, n: int, index: int) -> int:
    """The value of object `index` in a received TPDO n, found by its slot in TPDO_LAYOUT (PdoMap's lookup
    by object index searches the map). `.raw` decodes the same but also formats a debug-log line, at 800
    TPDO values a second on a 4-joint arm."""
    var = pdo[TPDO_LAYOUT[n].index(index)]
    return int(var.od.decode_raw(var.data))


class CanOpenJointBus(JointBus):
    """JointBus over CANopen CiA 402 profile position mode."""

    def __init__(
        self,
        arm: ArmConfig,
        bus: can.BusABC | None = None,
        clock: Clock | None = None,
        sdo_timeout: float = 0.3,
        tpdo_timeout: float = 1.0,
    ) -> None:
        self.arm = arm
        self.clock = clock or WallClock()
        self.bus_name = bus_name(arm.bus) if bus is None else str(bus.channel_info)
        self.period = arm.bus.tpdo_period_ms / 1000.0
        self.tpdo_timeout = max(tpdo_timeout, 20 * self.period)  # session seconds without a TPDO = node lost
        self._own_bus = bus is None
        self.network = canopen.Network(open_can_bus(arm.bus) if bus is None else bus)
        self.network.NOTIFIER_CYCLE = _NOTIFIER_CYCLE_S
        self.network.connect()
        self.nodes: list[canopen.RemoteNode] = []
        for i, joint in enumerate(arm.joints):
            node = canopen.RemoteNode(joint.node_id, cia402.object_dictionary(joint.node_id))
            node.sdo.RESPONSE_TIMEOUT = sdo_timeout
            self.network.add_node(node)
            node.emcy.add_callback(lambda emcy, i=i: self._on_emcy(i, emcy))
            node.tpdo[1].add_callback(lambda pdo, i=i: self._on_tpdo_state(i, pdo))
            node.tpdo[2].add_callback(lambda pdo, i=i: self._on_tpdo_velocity(i, pdo))
            self.nodes.append(node)
        j = arm.dof
        self._lock = threading.Lock()
        self._counts = np.zeros(j, dtype=np.int64)
        self._zero_offsets = np.array([joint.zero_offset for joint in arm.joints])
        self._counts_per_radian = np.array([joint.counts_per_radian for joint in arm.joints], dtype=float)
        self._velocity = np.zeros(j)
        self._statusword = np.zeros(j, dtype=np.int64)
        self._tpdo_t = np.full(j, np.nan)  # session time of each drive's last TPDO1
        self._tpdo_wall = np.full(j, np.nan)  # and its wall (monotonic) time
        self._tpdo_n = np.zeros(j, dtype=np.int64)
        self._fresh: set[tuple[int, int]] = set()  # (drive, TPDO number) in since the last arm sample
        self._sample: JointSample | None = None
        self._subscribers: list[Callable[[JointSample], None]] = []
        self._fault: HardwareError | None = None
        self._halting: threading.Thread | None = None
        self.enabled = False

    # --- errors and safety -------------------------------------------------------------------------
    def _error(self, i: int, text: str) -> HardwareError:
        joint = self.arm.joints[i]
        return HardwareError(f"drive node {joint.node_id} ({joint.name}) on {self.bus_name}: {text}")

    def _raise_fault(self, i: int, text: str) -> None:
        """Record the first fault and halt every drive from a separate thread (never the bus thread)."""
        with self._lock:
            if self._fault is not None:
                return
            self._fault = self._error(i, text)
            self._halting = threading.Thread(target=self._halt_all, name="halt-drives", daemon=True)
            self._halting.start()
        log.error("%s", self._fault)

    def _check(self) -> None:
        if self._fault is None and self.enabled:
            now, wall = self.clock.now(), time.monotonic()
            with self._lock:
                ages, wall_ages = now - self._tpdo_t, wall - self._tpdo_wall
            # silent for tpdo_timeout of session time AND _LOST_WALL_S of real time: under a ScaledClock a
            # starved emulation can fall seconds behind in session time without anything being lost
            for i in np.flatnonzero((ages > self.tpdo_timeout) & (wall_ages > _LOST_WALL_S)):
                self._raise_fault(int(i), f"no TPDO for {ages[i]:.2f} s (node lost)")
                break
        with self._lock:
            fault, halting = self._fault, self._halting
        if fault is not None:
            if halting is not None and halting is not threading.current_thread():
                halting.join()
            raise fault

    def _halt_all(self) -> None:
        """Quick stop every drive that answers, let it ramp down, then disable its power stage."""
        self.enabled = False
        for node in self.nodes:
            try:
                node.sdo[cia402.CONTROLWORD].raw = Command.QUICK_STOP.value
                deadline = time.monotonic() + _STOP_TIMEOUT_S
                while (
                    cia402.decode_state(node.sdo[cia402.STATUSWORD].raw) is State.QUICK_STOP_ACTIVE
                    and time.monotonic() < deadline
                ):
                    self.clock.sleep(0.005)  # session time: the drive brakes on the clock
                node.sdo[cia402.CONTROLWORD].raw = Command.DISABLE_VOLTAGE.value
            except (canopen.SdoCommunicationError, canopen.SdoAbortedError, can.CanError) as exc:
                log.warning("halting node %d: %s", node.id, one_line(exc))

    @contextmanager
    def _talking_to(self, i: int) -> Iterator[canopen.RemoteNode]:
        """SDO traffic with drive i: timeouts and aborts halt everything and name the node."""
        try:
            yield self.nodes[i]
        except canopen.SdoCommunicationError as exc:
            self._raise_fault(i, f"no answer ({one_line(exc)}; powered, right node id and bitrate?)")
            self._check()
        except canopen.SdoAbortedError as exc:
            self._raise_fault(i, f"SDO abort: {one_line(exc)}")
            self._check()
        except can.CanError as exc:
            self._raise_fault(i, f"CAN error: {one_line(exc)}")
            self._check()
        except ValueError as exc:  # a statusword that is no CiA 402 state
            self._raise_fault(i, one_line(exc))
            self._check()

    # --- TPDO and EMCY (bus thread) ------------------------------------------------------------------
    def _on_tpdo_state(self, i: int, pdo: PdoMap) -> None:
        sw = _tpdo_value(pdo, 1, cia402.STATUSWORD)
        with self._lock:
            self._statusword[i] = sw
            self._counts[i] = _tpdo_value(pdo, 1, cia402.POSITION_ACTUAL)
            self._tpdo_t[i] = self.clock.now()
            self._tpdo_wall[i] = time.monotonic()
            self._tpdo_n[i] += 1
            sample = self._fresh_sample((i, 1))
        if sw & cia402.SW_FAULT:
            self._raise_fault(i, f"drive reports fault (statusword 0x{sw:04X})")
        self._publish(sample)

    def _on_tpdo_velocity(self, i: int, pdo: PdoMap) -> None:
        with self._lock:
            self._velocity[i] = _tpdo_value(pdo, 2, cia402.VELOCITY_ACTUAL) / self.arm.joints[i].counts_per_radian
            sample = self._fresh_sample((i, 2))
        self._publish(sample)

    def _fresh_sample(self, tpdo: tuple[int, int]) -> JointSample | None:
        """Under the lock: one coherent arm sample once every drive's state AND velocity TPDO of this cycle
        are in (a drive sends TPDO1 before TPDO2: completing on the last TPDO1 alone would pair that drive's
        position with its previous cycle's velocity, one period stale)."""
        self._fresh.add(tpdo)
        if len(self._fresh) < 2 * len(self.nodes):
            return None
        self._fresh.clear()
        self._sample = self._make_sample()
        return self._sample

    def _publish(self, sample: JointSample | None) -> None:
        if sample is not None:
            for callback in self._subscribers:
                callback(sample)

    def _on_emcy(self, i: int, emcy: EmcyError) -> None:
        if emcy.code & 0xFF00:  # 0x00xx is "error reset / no error"
            self._raise_fault(i, f"EMCY {emcy}")

    def _make_sample(self) -> JointSample:
        position = (self._counts - self._zero_offsets) / self._counts_per_radian  # JointConfig.to_angle, per joint
        return JointSample(
            t=float(np.fmax.reduce(self._tpdo_t)),  # np.nanmax's result (NaN: no TPDO yet), without its overhead
            position=position,
            velocity=self._velocity.copy(),
            statusword=self._statusword.copy(),
        )

    # --- set-up --------------------------------------------------------------------------------------
    def _configure_tpdos(self, node: canopen.RemoteNode) -> None:
        period_ms = self.arm.bus.tpdo_period_ms
        for n in range(1, cia402.TPDO_COUNT + 1):
            pdo = node.tpdo[n]
            pdo.clear()
            pdo.cob_id = pdo.predefined_cob_id
            for index in TPDO_LAYOUT.get(n, ()):
                pdo.add_variable(index)
            pdo.enabled = n in TPDO_LAYOUT
            pdo.trans_type = 255
            pdo.event_timer = period_ms
            pdo.save()

    def _configure_profile(self, node: canopen.RemoteNode, joint: JointConfig) -> None:
        cpr = joint.counts_per_radian
        node.sdo[cia402.MODES_OF_OPERATION].raw = cia402.PROFILE_POSITION_MODE
        node.sdo[cia402.PROFILE_VELOCITY].raw = round(joint.max_velocity * cpr)
        node.sdo[cia402.PROFILE_ACCELERATION].raw = round(joint.max_acceleration * cpr)
        node.sdo[cia402.PROFILE_DECELERATION].raw = round(joint.max_acceleration * cpr)
        node.sdo[cia402.QUICK_STOP_DECELERATION].raw = round(joint.max_acceleration * cpr)

    def _walk_to_enabled(self, i: int, node: canopen.RemoteNode) -> None:
        deadline = time.monotonic() + _STATE_STEP_TIMEOUT_S
        last = None
        while True:
            state = cia402.decode_state(node.sdo[cia402.STATUSWORD].raw)
            if state is State.OPERATION_ENABLED:
                return
            if state is not last:
                deadline = time.monotonic() + _STATE_STEP_TIMEOUT_S
                last = state
                command = cia402.command_towards_enabled(state)
                if command is Command.FAULT_RESET:
                    node.sdo[cia402.CONTROLWORD].raw = 0  # fault reset acts on the rising edge of bit 7
                if command is not None:
                    node.sdo[cia402.CONTROLWORD].raw = command.value
            elif time.monotonic() > deadline:
                self._raise_fault(i, f"stuck in {state.name} on the way to OPERATION_ENABLED")
                self._check()
            else:
                time.sleep(0.001)

    def enable(self) -> None:
        self._check()
        for i, joint in enumerate(self.arm.joints):
            with self._talking_to(i) as node:
                device_type = node.sdo[cia402.DEVICE_TYPE].raw
                if device_type & 0xFFFF != 402:
                    self._raise_fault(i, f"not a CiA 402 drive (device type 0x{device_type:08X})")
                    self._check()
                node.nmt.state = "PRE-OPERATIONAL"
                self._configure_tpdos(node)
                self._configure_profile(node, joint)
                node.nmt.state = "OPERATIONAL"
                self._walk_to_enabled(i, node)
        deadline = self.clock.now() + self.tpdo_timeout
        while True:  # until an arm sample shows every drive in Operation Enabled
            with self._lock:
                sample, counts = self._sample, self._tpdo_n.copy()
            states = [] if sample is None else [cia402.decode_state(int(sw)) for sw in sample.statusword]
            if states and all(st is State.OPERATION_ENABLED for st in states):
                break
            if self.clock.now() > deadline:
                i = (
                    int(np.argmin(counts))
                    if not states
                    else next(k for k, st in enumerate(states) if st is not State.OPERATION_ENABLED)
                )
                self._raise_fault(i, "sends no TPDO reporting Operation Enabled")
                self._check()
            self.clock.sleep(self.period)
        self.enabled = True
        self._check()

    # --- motion --------------------------------------------------------------------------------------
    def move_to(self, q: np.ndarray, velocity: np.ndarray | None = None) -> None:
        q, v = check_targets(self.arm, q, velocity)  # before anything is sent: nothing moves on bad input
        self._check()
        if not self.enabled:
            raise HardwareError(f"joints on {self.bus_name}: move_to before enable()")
        targets = np.array([j.to_counts(a) for j, a in zip(self.arm.joints, q, strict=True)], dtype=np.int64)
        for i, joint in enumerate(self.arm.joints):
            with self._talking_to(i) as node:
                node.sdo[cia402.TARGET_POSITION].raw = int(targets[i])
                node.sdo[cia402.PROFILE_VELOCITY].raw = max(1, round(v[i] * joint.counts_per_radian))
                node.sdo[cia402.CONTROLWORD].raw = cia402.set_point_controlword()
        for i in range(len(self.nodes)):
            with self._talking_to(i) as node:
                deadline = time.monotonic() + _ACK_TIMEOUT_S
                while not node.sdo[cia402.STATUSWORD].raw & cia402.SW_SET_POINT_ACKNOWLEDGE:
                    if time.monotonic() > deadline:
                        self._raise_fault(i, "no set-point acknowledge")
                        self._check()
                    time.sleep(0.001)
                node.sdo[cia402.CONTROLWORD].raw = Command.ENABLE_OPERATION.value  # drop new set-point

    def latest(self) -> JointSample:
        self._check()
        with self._lock:
            sample = self._sample
        if sample is None:
            raise HardwareError(f"joints on {self.bus_name}: no state received yet (enable() first)")
        return sample

    @property
    def tpdo_counts(self) -> np.ndarray:
        """State TPDOs received per drive so far (diagnostics: rates, lost drives)."""
        with self._lock:
            return self._tpdo_n.copy()

    def subscribe(self, callback: Callable[[JointSample], None]) -> None:
        self._subscribers.append(callback)

    def _command_all(self, command: Command) -> None:
        failures = []
        for i, node in enumerate(self.nodes):
            try:
                node.sdo[cia402.CONTROLWORD].raw = command.value
            except (canopen.SdoCommunicationError, canopen.SdoAbortedError, can.CanError) as exc:
                failures.append(self._error(i, f"{command.name.lower()} failed ({one_line(exc)})"))
        if failures:
            raise failures[0]

    def quick_stop(self) -> None:
        """Every drive decelerates at its quick stop ramp, then switches off (quick stop option 2)."""
        self.enabled = False
        self._command_all(Command.QUICK_STOP)

    def disable(self) -> None:
        self.enabled = False
        self._command_all(Command.DISABLE_VOLTAGE)

    def close(self) -> None:
        try:
            if self.enabled:
                self._halt_all()
        finally:
            if self._halting is not None:
                self._halting.join()
            if self._own_bus:
                self.network.disconnect()
            elif self.network.notifier is not None:
                self.network.notifier.stop()
