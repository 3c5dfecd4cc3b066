"""The CiA 402 drive profile in one place: objects, controlword commands, statusword states, transitions.

Both sides of the bus use this module: the host driver (hardware/canopen_bus.py) walks the state machine
to Operation Enabled and runs the profile-position set-point handshake; the emulated drive
(sim/emulated_drive.py) runs the same transition table from the drive's side. Bit layouts and state
codes follow CiA 402 (IEC 61800-7-201): statusword 0x6041, controlword 0x6040, modes 0x6060.

Profile position mode (0x6060 = 1): the host writes target 0x607A (counts), profile velocity 0x6081,
acceleration 0x6083 and deceleration 0x6084 (counts/s, counts/s^2), then raises controlword bit 4
(new set-point) with bit 5 (change set immediately); the drive answers with statusword bit 12
(set-point acknowledge), the host drops bit 4, and the drive sets bit 10 (target reached) once the
actual position 0x6064 is within the position window 0x6067 of the target.
"""

from __future__ import annotations

from enum import Enum

from canopen.objectdictionary import (
    INTEGER8,
    INTEGER16,
    INTEGER32,
    UNSIGNED8,
    UNSIGNED16,
    UNSIGNED32,
    ObjectDictionary,
    ODRecord,
    ODVariable,
)

# Object dictionary indices (communication profile CiA 301 and drive profile CiA 402).
DEVICE_TYPE = 0x1000
ERROR_REGISTER = 0x1001
HEARTBEAT_TIME = 0x1017
ERROR_CODE = 0x603F
CONTROLWORD = 0x6040
STATUSWORD = 0x6041
QUICK_STOP_OPTION = 0x605A
MODES_OF_OPERATION = 0x6060
MODES_OF_OPERATION_DISPLAY = 0x6061
POSITION_ACTUAL = 0x6064
POSITION_WINDOW = 0x6067
VELOCITY_ACTUAL = 0x606C
TARGET_POSITION = 0x607A
PROFILE_VELOCITY = 0x6081
PROFILE_ACCELERATION = 0x6083
PROFILE_DECELERATION = 0x6084
QUICK_STOP_DECELERATION = 0x6085
TPDO_COMMUNICATION = 0x1800  # + n for TPDO n+1
TPDO_MAPPING = 0x1A00
TPDO_COUNT = 4

DEVICE_TYPE_SERVO = 0x00020192  # CiA 402 profile, servo drive
PROFILE_POSITION_MODE = 1

# Controlword bits.
CW_SWITCH_ON = 1 << 0
CW_ENABLE_VOLTAGE = 1 << 1
CW_QUICK_STOP = 1 << 2  # active low: 0 requests a quick stop
CW_ENABLE_OPERATION = 1 << 3
CW_NEW_SET_POINT = 1 << 4
CW_CHANGE_IMMEDIATELY = 1 << 5
CW_RELATIVE = 1 << 6
CW_FAULT_RESET = 1 << 7
CW_HALT = 1 << 8

# Statusword bits.
SW_READY_TO_SWITCH_ON = 1 << 0
SW_SWITCHED_ON = 1 << 1
SW_OPERATION_ENABLED = 1 << 2
SW_FAULT = 1 << 3
SW_VOLTAGE_ENABLED = 1 << 4
SW_QUICK_STOP = 1 << 5  # active low: 0 while a quick stop is active
SW_SWITCH_ON_DISABLED = 1 << 6
SW_WARNING = 1 << 7
SW_REMOTE = 1 << 9
SW_TARGET_REACHED = 1 << 10
SW_SET_POINT_ACKNOWLEDGE = 1 << 12


class State(Enum):
    """Power state machine states, valued by their (mask, pattern) in the statusword."""

    NOT_READY_TO_SWITCH_ON = (0x4F, 0x00)
    SWITCH_ON_DISABLED = (0x4F, 0x40)
    READY_TO_SWITCH_ON = (0x6F, 0x21)
    SWITCHED_ON = (0x6F, 0x23)
    OPERATION_ENABLED = (0x6F, 0x27)
    QUICK_STOP_ACTIVE = (0x6F, 0x07)
    FAULT_REACTION_ACTIVE = (0x4F, 0x0F)
    FAULT = (0x4F, 0x08)

    @property
    def pattern(self) -> int:
        return self.value[1]


class Command(Enum):
    """Device control commands, valued by the controlword (bits 0-3, 7) that sends them."""

    SHUTDOWN = 0x06
    SWITCH_ON = 0x07  # also "disable operation" from Operation Enabled
    ENABLE_OPERATION = 0x0F
    DISABLE_VOLTAGE = 0x00
    QUICK_STOP = 0x02
    FAULT_RESET = 0x80


def decode_state(statusword: int) -> State:
    """The power state a statusword reports."""
    for state in State:
        mask, pattern = state.value
        if statusword & mask == pattern:
            return state
    raise ValueError(f"statusword 0x{statusword:04X} matches no CiA 402 state")


def decode_command(controlword: int, previous: int) -> Command | None:
    """The command a controlword write gives (fault reset on the rising edge of bit 7 only)."""
    if controlword & CW_FAULT_RESET:
        return Command.FAULT_RESET if not previous & CW_FAULT_RESET else None
    if controlword & 0x02 == 0:
        return Command.DISABLE_VOLTAGE
    if controlword & 0x06 == 0x02:
        return Command.QUICK_STOP
    if controlword & 0x07 == 0x06:
        return Command.SHUTDOWN
    if controlword & 0x0F == 0x07:
        return Command.SWITCH_ON
    if controlword & 0x0F == 0x0F:
        return Command.ENABLE_OPERATION
    return None


# Drive side: the transitions of the device control state machine that a command triggers.
# QUICK_STOP_ACTIVE -> SWITCH_ON_DISABLED and FAULT_REACTION_ACTIVE -> FAULT happen when the drive has
# stopped (the drive's motion code does them), as with quick stop option code 2 (0x605A).
_TRANSITIONS: dict[tuple[State, Command], State] = {
    (State.SWITCH_ON_DISABLED, Command.SHUTDOWN): State.READY_TO_SWITCH_ON,
    (State.READY_TO_SWITCH_ON, Command.SWITCH_ON): State.SWITCHED_ON,
    (State.READY_TO_SWITCH_ON, Command.ENABLE_OPERATION): State.OPERATION_ENABLED,
    (State.READY_TO_SWITCH_ON, Command.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,
    (State.READY_TO_SWITCH_ON, Command.QUICK_STOP): State.SWITCH_ON_DISABLED,
    (State.SWITCHED_ON, Command.ENABLE_OPERATION): State.OPERATION_ENABLED,
    (State.SWITCHED_ON, Command.SHUTDOWN): State.READY_TO_SWITCH_ON,
    (State.SWITCHED_ON, Command.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,
    (State.SWITCHED_ON, Command.QUICK_STOP): State.SWITCH_ON_DISABLED,
    (State.OPERATION_ENABLED, Command.SWITCH_ON): State.SWITCHED_ON,
    (State.OPERATION_ENABLED, Command.SHUTDOWN): State.READY_TO_SWITCH_ON,
    (State.OPERATION_ENABLED, Command.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,
    (State.OPERATION_ENABLED, Command.QUICK_STOP): State.QUICK_STOP_ACTIVE,
    (State.QUICK_STOP_ACTIVE, Command.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,
    (State.QUICK_STOP_ACTIVE, Command.ENABLE_OPERATION): State.OPERATION_ENABLED,
    (State.FAULT, Command.FAULT_RESET): State.SWITCH_ON_DISABLED,
}


def transition(state: State, command: Command | None) -> State:
    """The drive's next state after `command` (unchanged if the command is not allowed there)."""
    if command is None:
        return state
    return _TRANSITIONS.get((state, command), state)


# Host side: which command moves a drive one step closer to Operation Enabled.
_TOWARDS_ENABLED: dict[State, Command] = {
    State.FAULT: Command.FAULT_RESET,
    State.SWITCH_ON_DISABLED: Command.SHUTDOWN,
    State.READY_TO_SWITCH_ON: Command.SWITCH_ON,
    State.SWITCHED_ON: Command.ENABLE_OPERATION,
    State.QUICK_STOP_ACTIVE: Command.DISABLE_VOLTAGE,
}


def command_towards_enabled(state: State) -> Command | None:
    """The next command on the path to Operation Enabled (None: there, or wait for the drive)."""
    return _TOWARDS_ENABLED.get(state)


def status_bits(state: State) -> int:
    """Statusword bits 0-6 for a state, with voltage enabled wherever the power stage is on."""
    bits = state.pattern
    if state in (
        State.READY_TO_SWITCH_ON,
        State.SWITCHED_ON,
        State.OPERATION_ENABLED,
        State.QUICK_STOP_ACTIVE,
        State.FAULT_REACTION_ACTIVE,
    ):
        bits |= SW_VOLTAGE_ENABLED
    if state in (State.SWITCH_ON_DISABLED, State.FAULT):
        bits |= SW_QUICK_STOP  # "x" in the standard; drives commonly report 1 when no quick stop runs
    return bits


def set_point_controlword(relative: bool = False) -> int:
    """Controlword that raises a new set-point in profile position mode, applied immediately."""
    return Command.ENABLE_OPERATION.value | CW_NEW_SET_POINT | CW_CHANGE_IMMEDIATELY | (CW_RELATIVE if relative else 0)


def _var(index: int, subindex: int, name: str, data_type: int, default: int, access: str = "rw") -> ODVariable:
    var = ODVariable(name, index, subindex)
    var.data_type = data_type
    var.default = default
    var.access_type = access
    return var


def object_dictionary(node_id: int) -> ObjectDictionary:
    """The objects a hapticli joint drive offers (the subset of CiA 301/402 that the host uses).

    The host builds its RemoteNode from it and the emulated drive its LocalNode, so both agree on
    types; a real drive's own EDS has these objects with the same indices and types.
    """
    od = ObjectDictionary()
    od.node_id = node_id
    for var in (
        _var(DEVICE_TYPE, 0, "Device type", UNSIGNED32, DEVICE_TYPE_SERVO, "ro"),
        _var(ERROR_REGISTER, 0, "Error register", UNSIGNED8, 0, "ro"),
        _var(HEARTBEAT_TIME, 0, "Producer heartbeat time", UNSIGNED16, 0),
        _var(ERROR_CODE, 0, "Error code", UNSIGNED16, 0, "ro"),
        _var(CONTROLWORD, 0, "Controlword", UNSIGNED16, 0),
        _var(STATUSWORD, 0, "Statusword", UNSIGNED16, 0, "ro"),
        _var(QUICK_STOP_OPTION, 0, "Quick stop option code", INTEGER16, 2),
        _var(MODES_OF_OPERATION, 0, "Modes of operation", INTEGER8, 0),
        _var(MODES_OF_OPERATION_DISPLAY, 0, "Modes of operation display", INTEGER8, 0, "ro"),
        _var(POSITION_ACTUAL, 0, "Position actual value", INTEGER32, 0, "ro"),
        _var(POSITION_WINDOW, 0, "Position window", UNSIGNED32, 2),
        _var(VELOCITY_ACTUAL, 0, "Velocity actual value", INTEGER32, 0, "ro"),
        _var(TARGET_POSITION, 0, "Target position", INTEGER32, 0),
        _var(PROFILE_VELOCITY, 0, "Profile velocity", UNSIGNED32, 0),
        _var(PROFILE_ACCELERATION, 0, "Profile acceleration", UNSIGNED32, 0),
        _var(PROFILE_DECELERATION, 0, "Profile deceleration", UNSIGNED32, 0),
        _var(QUICK_STOP_DECELERATION, 0, "Quick stop deceleration", UNSIGNED32, 0),
    ):
        od.add_object(var)
    for n in range(TPDO_COUNT):
        com = ODRecord(f"Transmit PDO {n + 1} communication parameter", TPDO_COMMUNICATION + n)
        index = TPDO_COMMUNICATION + n
        com.add_member(_var(index, 0, "Highest sub-index supported", UNSIGNED8, 5, "ro"))
        com.add_member(_var(index, 1, "COB-ID used by TPDO", UNSIGNED32, 0x80000000 | (0x180 + 0x100 * n + node_id)))
        com.add_member(_var(index, 2, "Transmission type", UNSIGNED8, 255))
        com.add_member(_var(index, 3, "Inhibit time", UNSIGNED16, 0))
        com.add_member(_var(index, 5, "Event timer", UNSIGNED16, 0))
        od.add_object(com)
        index = TPDO_MAPPING + n
        mapping = ODRecord(f"Transmit PDO {n + 1} mapping parameter", index)
        mapping.add_member(_var(index, 0, "Number of mapped objects", UNSIGNED8, 0))
        for sub in range(1, 9):
            mapping.add_member(_var(index, sub, f"Mapped object {sub}", UNSIGNED32, 0))
        od.add_object(mapping)
    return od
