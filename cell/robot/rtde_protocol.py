"""UR's Real-Time Data Exchange (RTDE) protocol, version 2, as a UR
controller speaks it on port 30004: the packets, the field names and their
types (Universal Robots, "Real-Time Data Exchange (RTDE) Guide").

A packet is a big-endian header (uint16 size including the header, uint8
type) and a payload. The client sets up one output recipe (fields the
controller sends at a frequency) and input recipes (fields it writes),
starts the stream, then sends and receives DATA_PACKAGEs of recipe id +
fields in recipe order."""

import re
import struct

PROTOCOL_VERSION = 2
HEADER = struct.Struct(">HB")
# Package types.
REQUEST_PROTOCOL_VERSION = 86    # 'V'
GET_URCONTROL_VERSION = 118      # 'v'
TEXT_MESSAGE = 77                # 'M'
DATA_PACKAGE = 85                # 'U'
CONTROL_PACKAGE_SETUP_OUTPUTS = 79   # 'O'
CONTROL_PACKAGE_SETUP_INPUTS = 73    # 'I'
CONTROL_PACKAGE_START = 83       # 'S'
CONTROL_PACKAGE_PAUSE = 80       # 'P'
PACKAGE_TYPES = (REQUEST_PROTOCOL_VERSION, GET_URCONTROL_VERSION,
                 TEXT_MESSAGE, DATA_PACKAGE, CONTROL_PACKAGE_SETUP_OUTPUTS,
                 CONTROL_PACKAGE_SETUP_INPUTS, CONTROL_PACKAGE_START,
                 CONTROL_PACKAGE_PAUSE)
# Field types and their struct codes.
TYPE_CODES = {"BOOL": "?", "UINT8": "B", "UINT32": "I", "UINT64": "Q",
              "INT32": "i", "DOUBLE": "d", "VECTOR3D": "3d",
              "VECTOR6D": "6d", "VECTOR6INT32": "6i", "VECTOR6UINT32": "6I"}
NOT_FOUND = "NOT_FOUND"
IN_USE = "IN_USE"

_OUTPUT_FIELDS = {
    "DOUBLE": ("timestamp", "actual_execution_time", "speed_scaling",
               "target_speed_fraction", "actual_momentum",
               "actual_main_voltage", "actual_robot_voltage",
               "actual_robot_current", "standard_analog_input0",
               "standard_analog_input1", "standard_analog_output0",
               "standard_analog_output1", "payload"),
    "VECTOR6D": ("target_q", "target_qd", "target_qdd", "target_current",
                 "target_moment", "actual_q", "actual_qd", "actual_current",
                 "joint_control_output", "actual_TCP_pose",
                 "actual_TCP_speed", "actual_TCP_force", "target_TCP_pose",
                 "target_TCP_speed", "joint_temperatures",
                 "actual_joint_voltage", "payload_inertia"),
    "VECTOR3D": ("actual_tool_accelerometer", "payload_cog"),
    "UINT64": ("actual_digital_input_bits", "actual_digital_output_bits"),
    "INT32": ("robot_mode", "safety_mode"),
    "VECTOR6INT32": ("joint_mode",),
    "UINT32": ("runtime_state", "robot_status_bits", "safety_status_bits"),
}
OUTPUT_TYPES = {name: kind for kind, names in _OUTPUT_FIELDS.items()
                for name in names}
INPUT_TYPES = {"external_force_torque": "VECTOR6D"}
# The general purpose registers: 0-47 (24-47 the upper range) for ints
# and doubles, 64-127 for bits; the controller writes the output_*, a
# client the input_*.
_REGISTERS = {"int": ("INT32", range(48)), "double": ("DOUBLE", range(48)),
              "bit": ("BOOL", range(64, 128))}
for _kind, (_type, _numbers) in _REGISTERS.items():
    for _n in _numbers:
        OUTPUT_TYPES[f"output_{_kind}_register_{_n}"] = _type
        INPUT_TYPES[f"input_{_kind}_register_{_n}"] = _type
        # The controller also reports the inputs' values.
        OUTPUT_TYPES[f"input_{_kind}_register_{_n}"] = _type

# RuntimeState and the status bits.
RUNTIME_STOPPED = 1
RUNTIME_PLAYING = 2
ROBOT_MODE_RUNNING = 7
SAFETY_MODE_NORMAL = 1
SAFETY_MODE_PROTECTIVE_STOP = 3
JOINT_MODE_RUNNING = 253
ROBOT_STATUS_POWER_ON = 1
ROBOT_STATUS_PROGRAM_RUNNING = 2
SAFETY_STATUS_NORMAL = 1
SAFETY_STATUS_PROTECTIVE_STOPPED = 4


class ProtocolError(Exception):
    """A packet that does not follow the protocol (the connection that
    sent it is closed)."""


def pack(package_type, payload=b""):
    """A packet: header + payload."""
    return HEADER.pack(HEADER.size + len(payload), package_type) + payload


def field_struct(types):
    """The big-endian struct of fields of the given type names."""
    return struct.Struct(">" + "".join(TYPE_CODES[t] for t in types))


def parse_names(payload):
    """The comma-separated field names of a setup request (ur_rtde ends
    the list with a comma: empty names are dropped)."""
    try:
        text = payload.decode("ascii")
    except UnicodeDecodeError:
        raise ProtocolError("field names are not ASCII") from None
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names or not all(re.fullmatch(r"[A-Za-z0-9_]+", n)
                            for n in names):
        raise ProtocolError(f"malformed field names {text!r}")
    return names


def flatten(types, values):
    """Values in recipe order as the flat tuple struct.pack takes
    (vectors spread out)."""
    flat = []
    for kind, value in zip(types, values):
        if kind.startswith("VECTOR"):
            flat.extend(value)
        else:
            flat.append(value)
    return flat


def unflatten(types, flat):
    """The inverse of flatten: one value (or tuple) per field."""
    values, i = [], 0
    for kind in types:
        code = TYPE_CODES[kind]
        count = int(code[:-1]) if len(code) > 1 else 1
        values.append(tuple(flat[i:i + count]) if count > 1 else flat[i])
        i += count
    return values


def read_exactly(stream, size):
    """`size` bytes from a socket; None when it closes first."""
    data = b""
    while len(data) < size:
        chunk = stream.recv(size - len(data))
        if not chunk:
            return None
        data += chunk
    return data


def read_packet(stream):
    """(type, payload) of the next packet, or None when the peer closed.
    Raises ProtocolError on a malformed header."""
    header = read_exactly(stream, HEADER.size)
    if header is None:
        return None
    size, package_type = HEADER.unpack(header)
    if size < HEADER.size:
        raise ProtocolError(f"packet size {size} below the header's")
    if package_type not in PACKAGE_TYPES:
        raise ProtocolError(f"unknown package type {package_type}")
    payload = read_exactly(stream, size - HEADER.size)
    if payload is None:
        return None
    return package_type, payload
