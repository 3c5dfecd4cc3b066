"""An emulated CiA 402 servo drive: a canopen LocalNode on python-can's virtual bus.

It answers SDO with the object dictionary of hardware/cia402.py, runs the profile's state machine
(cia402.transition), moves in profile position mode along a trapezoidal velocity profile limited by the
joint's velocity and acceleration, reports integer encoder counts, and sends the TPDOs the host mapped
(event timer, transmission type 254/255) on the shared Clock. Tests can inject a fault (fault bit + EMCY)
or unplug it (it stops answering and sending). `position` is the true joint angle, for the world model.
"""

from __future__ import annotations

import contextlib
import math
import struct
import threading
from dataclasses import dataclass

import can
import canopen

from hapticli.config.arm import ArmConfig, JointConfig
from hapticli.hardware import cia402
from hapticli.hardware.cia402 import Command, State
from hapticli.hardware.clock import Clock

_SUBSTEP_S = 0.002  # physics integration step (session seconds)
_COB_ID_INVALID = 1 << 31
_NOTIFIER_CYCLE_S = 0.05  # how long close() may wait for the bus thread


@dataclass
class _Tpdo:
    cob_id: int
    period: float
    entries: list[tuple[canopen.objectdictionary.ODVariable, int]]  # mapped object, bytes
    due: float


class EmulatedDrive:
    """One joint's drive; `start()` runs its motion and TPDO thread."""

    def __init__(
        self, node_id: int, joint: JointConfig, network: canopen.Network, clock: Clock, tick_s: float = 0.005
    ) -> None:
        self.joint = joint
        self.clock = clock
        self.tick_s = tick_s
        self.node = canopen.LocalNode(node_id, cia402.object_dictionary(node_id))
        network.add_node(self.node)
        self.network = network
        self._params: dict[tuple[int, int], int] = {}  # _param's decoded values
        self.node.add_read_callback(self._on_read)
        self.node.add_write_callback(self._on_write)
        self._lock = threading.RLock()
        self.state = State.SWITCH_ON_DISABLED  # NOT_READY_TO_SWITCH_ON passes at power-up
        self._controlword = 0
        self.position = 0.0  # true joint angle (rad)
        self.velocity = 0.0
        self._target = 0.0
        self._pending: float | None = None  # a set-point waiting for the current move (no change-immediately)
        self._moving = False
        self._ack = False
        self._vmax = joint.max_velocity
        self._acc = joint.max_acceleration
        self._dec = joint.max_acceleration
        self._error_code = 0
        self._unplugged = False
        self.tpdo_sent: dict[int, int] = {}  # COB-ID -> TPDOs sent
        self.tpdo_skipped = 0  # event-timer slots missed because the thread woke too late
        self._tpdos: list[_Tpdo] = []
        self._last = clock.now()  # session time the motion has been integrated to
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # --- object dictionary --------------------------------------------------------------------------
    @property
    def counts(self) -> int:
        """Encoder reading: the true angle quantised to whole counts."""
        return self.joint.to_counts(self.position)

    def statusword(self) -> int:
        with self._lock:
            sw = cia402.status_bits(self.state) | cia402.SW_REMOTE
            if self.state in (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE):
                window = self._param(cia402.POSITION_WINDOW)
                if not self._moving and abs(self.counts - self.joint.to_counts(self._target)) <= window:
                    sw |= cia402.SW_TARGET_REACHED
            if self._ack:
                sw |= cia402.SW_SET_POINT_ACKNOWLEDGE
            return sw

    def _on_read(self, index: int, subindex: int, od: object) -> int | None:
        if index == cia402.STATUSWORD:
            return self.statusword()
        if index == cia402.POSITION_ACTUAL:
            return self.counts
        if index == cia402.VELOCITY_ACTUAL:
            return round(self.velocity * self.joint.counts_per_radian)
        if index == cia402.MODES_OF_OPERATION_DISPLAY:
            return self._param(cia402.MODES_OF_OPERATION)
        if index == cia402.ERROR_CODE:
            return self._error_code
        if index == cia402.ERROR_REGISTER:
            return 1 if self._error_code else 0
        return None

    def _param(self, index: int, subindex: int = 0) -> int:
        """A value the host wrote (or the dictionary default), without going through our read callback.
        Decoded once: _on_write keeps the cache current (every write to a LocalNode passes it)."""
        key = (index, subindex)
        value = self._params.get(key)
        if value is None:
            obj = self.node.object_dictionary[index]
            if not isinstance(obj, canopen.objectdictionary.ODVariable):
                obj = obj[subindex]
            raw = self.node.data_store.get(index, {}).get(subindex)
            value = self._params[key] = obj.default if raw is None else obj.decode_raw(raw)
        return value

    def _on_write(self, index: int, subindex: int, od: canopen.objectdictionary.ODVariable, data: bytes) -> None:
        # the value _param reads once set_data has stored it (after the callbacks; not if one fails)
        key = (index, subindex)
        self._params[key] = od.decode_raw(data)
        try:
            if index == cia402.CONTROLWORD:
                self._controlword_written(self._params[key])
            elif cia402.TPDO_COMMUNICATION <= index < cia402.TPDO_MAPPING + cia402.TPDO_COUNT:
                # set_data stores the value after the callbacks; store it now so the reload sees it
                self.node.data_store.setdefault(index, {})[subindex] = bytes(data)
                self._load_tpdos()
        except BaseException:
            del self._params[key]
            raise

    def _controlword_written(self, cw: int) -> None:
        with self._lock:
            command = cia402.decode_command(cw, self._controlword)
            previous = self._controlword
            self._controlword = cw
            if self.state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
                if command is Command.FAULT_RESET and self.state is State.FAULT:
                    self._error_code = 0
                    self.state = State.SWITCH_ON_DISABLED
                    self.node.emcy.reset()
                return
            new = cia402.transition(self.state, command)
            if new is State.OPERATION_ENABLED and self.state is not State.OPERATION_ENABLED:
                self._target, self._moving = self.position, False  # hold where it stands
            if new in (State.SWITCH_ON_DISABLED, State.READY_TO_SWITCH_ON, State.SWITCHED_ON):
                self.velocity, self._moving, self._pending = 0.0, False, None  # power stage off: brake holds
            self.state = new
            if self.state is State.OPERATION_ENABLED:
                self._set_point_handshake(cw, previous)

    def _set_point_handshake(self, cw: int, previous: int) -> None:
        if self._param(cia402.MODES_OF_OPERATION) != cia402.PROFILE_POSITION_MODE:
            return
        if cw & cia402.CW_NEW_SET_POINT and not previous & cia402.CW_NEW_SET_POINT:
            goal = self.joint.to_angle(self._param(cia402.TARGET_POSITION))
            if cw & cia402.CW_RELATIVE:
                goal = self._target + (goal - self.joint.to_angle(0))
            cpr = self.joint.counts_per_radian
            self._vmax = min(
                self._param(cia402.PROFILE_VELOCITY) / cpr or self.joint.max_velocity, self.joint.max_velocity
            )
            self._acc = min(
                self._param(cia402.PROFILE_ACCELERATION) / cpr or self.joint.max_acceleration,
                self.joint.max_acceleration,
            )
            self._dec = min(
                self._param(cia402.PROFILE_DECELERATION) / cpr or self.joint.max_acceleration,
                self.joint.max_acceleration,
            )
            goal = min(max(goal, self.joint.lower), self.joint.upper)  # software position limits
            if cw & cia402.CW_CHANGE_IMMEDIATELY or not self._moving:
                self._target, self._moving = goal, True
            else:
                self._pending = goal
            self._ack = True
        elif not cw & cia402.CW_NEW_SET_POINT:
            self._ack = False

    # --- TPDOs ---------------------------------------------------------------------------------------
    def _load_tpdos(self) -> None:
        """Rebuild the transmit list from 0x1800.. / 0x1A00.. as the host configured them."""
        tpdos = []
        for n in range(cia402.TPDO_COUNT):
            cob_id = self._param(cia402.TPDO_COMMUNICATION + n, 1)
            timer_ms = self._param(cia402.TPDO_COMMUNICATION + n, 5)
            kind = self._param(cia402.TPDO_COMMUNICATION + n, 2)
            count = self._param(cia402.TPDO_MAPPING + n, 0)
            if cob_id & _COB_ID_INVALID or not timer_ms or kind not in (254, 255) or not count:
                continue
            entries = []
            for sub in range(1, count + 1):
                m = self._param(cia402.TPDO_MAPPING + n, sub)
                obj = self.node.object_dictionary[m >> 16]
                if not isinstance(obj, canopen.objectdictionary.ODVariable):
                    obj = obj[(m >> 8) & 0xFF]
                entries.append((obj, (m & 0xFF) // 8))
            tpdos.append(_Tpdo(cob_id & 0x7FF, timer_ms / 1000.0, entries, self.clock.now()))
        with self._lock:
            self._tpdos = tpdos

    def _send_tpdos(self, now: float) -> None:
        if self.node.nmt.state != "OPERATIONAL":
            return
        for tpdo in self._tpdos:
            if now + 1e-9 < tpdo.due:
                continue
            data = b"".join(self._tpdo_bytes(obj)[:size] for obj, size in tpdo.entries)
            self.network.send_message(tpdo.cob_id, data)
            self.tpdo_sent[tpdo.cob_id] = self.tpdo_sent.get(tpdo.cob_id, 0) + 1
            tpdo.due += tpdo.period
            while tpdo.due <= now:  # fell behind (a starved thread): skip slots on the grid, never burst
                tpdo.due += tpdo.period
                self.tpdo_skipped += 1

    def _tpdo_bytes(self, obj: canopen.objectdictionary.ODVariable) -> bytes:
        """What node.get_data returns for a mapped object (our read callback's value, else the stored
        data), without looking the object up again at every TPDO."""
        value = self._on_read(obj.index, obj.subindex, obj)
        return self.node.get_data(obj.index, obj.subindex) if value is None else obj.encode_raw(value)

    # --- motion --------------------------------------------------------------------------------------
    def _step(self, dt: float) -> None:
        """Advance the trapezoidal profile by dt (session seconds)."""
        if self.state is State.QUICK_STOP_ACTIVE or self.state is State.FAULT_REACTION_ACTIVE:
            dec = self._param(cia402.QUICK_STOP_DECELERATION) / self.joint.counts_per_radian or self._dec
            self._brake(dt, dec)
            if self.velocity == 0.0:
                self._target = self.position
                self.state = State.FAULT if self.state is State.FAULT_REACTION_ACTIVE else State.SWITCH_ON_DISABLED
            return
        if self.state is not State.OPERATION_ENABLED or not self._moving:
            return
        error = self._target - self.position
        v_goal = math.copysign(min(self._vmax, math.sqrt(2.0 * self._dec * abs(error))), error)
        rate = self._acc if abs(v_goal) > abs(self.velocity) and v_goal * self.velocity >= 0 else self._dec
        v_new = self.velocity + max(-rate * dt, min(rate * dt, v_goal - self.velocity))
        step = 0.5 * (self.velocity + v_new) * dt
        if abs(step) >= abs(error) or (
            abs(error) < 0.5 / self.joint.counts_per_radian and abs(v_new) <= self._dec * dt
        ):
            self.position, self.velocity, self._moving = self._target, 0.0, False
            if self._pending is not None:
                self._target, self._pending, self._moving = self._pending, None, True
            return
        self.position += step
        self.velocity = v_new

    def _brake(self, dt: float, dec: float) -> None:
        dv = dec * dt
        v_new = 0.0 if abs(self.velocity) <= dv else self.velocity - math.copysign(dv, self.velocity)
        self.position += 0.5 * (self.velocity + v_new) * dt
        self.velocity = v_new
        self._moving = False

    def advance(self, now: float) -> None:
        """Integrate the motion up to session time `now` (in physics substeps), then send the TPDOs due."""
        with self._lock:
            remaining = now - self._last
            while remaining > 1e-12:
                dt = min(_SUBSTEP_S, remaining)
                self._step(dt)
                remaining -= dt
        self._last = now
        if not self._unplugged:
            with contextlib.suppress(can.CanError):  # bus gone while shutting down
                self._send_tpdos(now)

    def _run(self) -> None:
        while not self._stop.is_set():
            now = self.clock.now()
            self.advance(now)
            due = min((t.due for t in self._tpdos), default=now + self.tick_s)
            self.clock.sleep(min(self.tick_s, due - self.clock.now()))

    # --- life cycle and test hooks ---------------------------------------------------------------------
    def power_up(self, position: float = 0.0) -> EmulatedDrive:
        """Power up at `position` (rad): boot-up message, pre-operational; advance() moves it from here."""
        self.position = self._target = float(position)
        self._last = self.clock.now()
        self._load_tpdos()
        self.node.nmt.send_command(0x81)  # reset node: sends the boot-up message
        self.node.nmt.send_command(0x80)  # -> pre-operational
        return self

    def start(self, position: float = 0.0) -> EmulatedDrive:
        """Power up at `position` (rad) with its own motion and TPDO thread on the clock."""
        self.power_up(position)
        self._thread = threading.Thread(target=self._run, name=f"drive-{self.node.id}", daemon=True)
        self._thread.start()
        return self

    def inject_fault(self, code: int = 0x2310) -> None:
        """A drive fault (default 0x2310, continuous over-current): fault reaction, FAULT, an EMCY."""
        with self._lock:
            self._error_code = code
            self.state = State.FAULT_REACTION_ACTIVE
        self.node.emcy.send(code, register=0x03, data=struct.pack("<5x"))

    def unplug(self) -> None:
        """Stop answering SDO/NMT and sending TPDOs, as a drive with a cut cable or no power."""
        self._unplugged = True
        self.network.unsubscribe(self.node.sdo.rx_cobid, self.node.sdo.on_request)
        self.network.unsubscribe(0, self.node.nmt.on_command)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()


class EmulatedArm:
    """Brings up one emulated drive per joint of an arm on python-can virtual channel `channel`.

    The host (CanOpenJointBus) connects its own virtual bus to the same channel name.
    """

    def __init__(self, arm: ArmConfig, channel: str, clock: Clock, q0: list[float] | None = None) -> None:
        self.arm = arm
        self.channel = channel
        self.network = canopen.Network(can.Bus(interface="virtual", channel=channel, receive_own_messages=False))
        self.network.NOTIFIER_CYCLE = _NOTIFIER_CYCLE_S
        self.network.connect()
        self.drives = [EmulatedDrive(j.node_id, j, self.network, clock) for j in arm.joints]
        q0 = q0 if q0 is not None else [0.0] * arm.dof
        for drive, q in zip(self.drives, q0, strict=True):
            drive.start(q)

    def positions(self) -> list[float]:
        """True joint angles (rad), for the world simulation."""
        return [d.position for d in self.drives]

    def drive(self, node_id: int) -> EmulatedDrive:
        return next(d for d in self.drives if d.node.id == node_id)

    def close(self) -> None:
        for drive in self.drives:
            drive.stop()
        self.network.disconnect()
