"""One session per client connection: RTDE (protocol 2: negotiation,
recipes, data packages), the dashboard server's text commands and the
script port."""

import logging
import socket
import struct
import threading

from cell.robot import rtde_protocol as rtde
from cell.robot.ur_emulator.controller import CONTROLLER_VERSION

_log = logging.getLogger(__name__)


def _value(kind, value):
    """A field's value (or the type's zero when None) as struct wants."""
    if value is None:
        if kind.startswith("VECTOR"):
            return (0,) * int(rtde.TYPE_CODES[kind][:-1])
        return False if kind == "BOOL" else 0
    if kind.startswith("VECTOR"):
        return tuple(float(v) if kind.endswith("D") else int(v)
                     for v in value)
    if kind == "DOUBLE":
        return float(value)
    return bool(value) if kind == "BOOL" else int(value)


class RtdeSession:
    """One RTDE client connection (a thread), and the thread that streams
    its output recipe at its frequency, newest state first."""

    def __init__(self, connection, controller, period):
        self._socket = connection
        self._controller = controller
        self._period = period
        self._output = None             # (names, types, struct, every)
        self._inputs = {}               # recipe id -> (names, types, struct)
        self._streaming = False
        self._closed = threading.Event()
        self._send_lock = threading.Lock()

    def serve(self):
        try:
            while True:
                packet = rtde.read_packet(self._socket)
                if packet is None:
                    break
                self._handle(*packet)
        except (rtde.ProtocolError, struct.error, OSError) as e:
            _log.warning("ur-emulator: RTDE client dropped: %s", e)
        finally:
            self._closed.set()
            with self._controller.lock:
                self._controller.client_gone(self)
            self._socket.close()

    def alive(self):
        """Whether the client is still connected (a client that just
        closed may not have been noticed by serve() yet)."""
        if self._closed.is_set():
            return False
        try:
            return self._socket.recv(
                1, socket.MSG_PEEK | socket.MSG_DONTWAIT) != b""
        except BlockingIOError:
            return True
        except OSError:
            return False

    def _send(self, package_type, payload=b""):
        with self._send_lock:
            self._socket.sendall(rtde.pack(package_type, payload))

    def _handle(self, package_type, payload):
        if package_type == rtde.REQUEST_PROTOCOL_VERSION:
            if len(payload) != 2:
                raise rtde.ProtocolError("bad protocol version request")
            (version,) = struct.unpack(">H", payload)
            self._send(package_type, struct.pack(
                ">B", version == rtde.PROTOCOL_VERSION))
        elif package_type == rtde.GET_URCONTROL_VERSION:
            self._send(package_type, struct.pack(">IIII",
                                                 *CONTROLLER_VERSION))
        elif package_type == rtde.CONTROL_PACKAGE_SETUP_OUTPUTS:
            self._setup_outputs(payload)
        elif package_type == rtde.CONTROL_PACKAGE_SETUP_INPUTS:
            self._setup_inputs(payload)
        elif package_type == rtde.CONTROL_PACKAGE_START:
            self._streaming = self._output is not None
            self._send(package_type, struct.pack(">B", self._streaming))
            if self._streaming:
                threading.Thread(target=self._stream, daemon=True).start()
        elif package_type == rtde.CONTROL_PACKAGE_PAUSE:
            self._streaming = False
            self._send(package_type, struct.pack(">B", 1))
        elif package_type == rtde.DATA_PACKAGE:
            self._data(payload)
        # TEXT_MESSAGE from a client: nothing to do.

    def _setup_outputs(self, payload):
        if len(payload) < 9:
            raise rtde.ProtocolError("output setup without a frequency")
        (frequency,) = struct.unpack(">d", payload[:8])
        names = rtde.parse_names(payload[8:])
        types = [rtde.OUTPUT_TYPES.get(n, rtde.NOT_FOUND) for n in names]
        if rtde.NOT_FOUND in types:
            _log.warning("ur-emulator: unknown output fields %s",
                         [n for n, t in zip(names, types)
                          if t == rtde.NOT_FOUND])
            self._output = None
        else:
            ticks = max(1, round(1.0 / (self._period * max(frequency,
                                                           1e-3))))
            self._output = (names, types, rtde.field_struct(types), ticks)
        self._send(rtde.CONTROL_PACKAGE_SETUP_OUTPUTS,
                   struct.pack(">B", 1) + ",".join(types).encode())

    def _setup_inputs(self, payload):
        names = rtde.parse_names(payload)
        controller = self._controller
        with controller.lock:
            types = []
            for name in names:
                owner = controller.owners.get(name)
                if name not in rtde.INPUT_TYPES:
                    types.append(rtde.NOT_FOUND)
                elif owner is not None and owner is not self and \
                        owner.alive():
                    types.append(rtde.IN_USE)
                else:
                    types.append(rtde.INPUT_TYPES[name])
            usable = all(t in rtde.TYPE_CODES for t in types)
            recipe = len(self._inputs) + 1 if usable else 0
            if usable:
                for name in names:
                    controller.owners[name] = self
                self._inputs[recipe] = (names, types,
                                        rtde.field_struct(types))
        self._send(rtde.CONTROL_PACKAGE_SETUP_INPUTS,
                   struct.pack(">B", recipe) + ",".join(types).encode())

    def _data(self, payload):
        if not payload:
            raise rtde.ProtocolError("empty data package")
        recipe = self._inputs.get(payload[0])
        if recipe is None:
            raise rtde.ProtocolError(f"data package for recipe {payload[0]}"
                                     " that was not set up")
        names, types, layout = recipe
        if len(payload) - 1 != layout.size:
            raise rtde.ProtocolError(
                f"data package of {len(payload) - 1} bytes for a recipe of "
                f"{layout.size}")
        values = rtde.unflatten(types, layout.unpack(payload[1:]))
        with self._controller.lock:
            self._controller.write_inputs(dict(zip(names, values)))

    def _stream(self):
        names, types, layout, every = self._output
        controller, last = self._controller, -1
        try:
            while self._streaming and not self._closed.is_set():
                with controller.lock:
                    controller.ticked.wait_for(
                        lambda: controller.ticks >= last + every or
                        self._closed.is_set(), timeout=1.0)
                    if self._closed.is_set():
                        return
                    last = controller.ticks
                    values = controller.outputs()
                row = [_value(t, values.get(n)) for n, t in zip(names, types)]
                self._send(rtde.DATA_PACKAGE, struct.pack(">B", 1) +
                           layout.pack(*rtde.flatten(types, row)))
        except OSError:
            self._closed.set()


class DashboardSession:
    """The dashboard server's line protocol (the commands ur_rtde and a
    lab's scripts send; others answer as a UR does)."""

    def __init__(self, connection, controller):
        self._socket = connection
        self._controller = controller

    def serve(self):
        stream = self._socket.makefile("rwb", buffering=0)
        try:
            stream.write(b"Connected: Universal Robots Dashboard Server\n")
            for line in stream:
                command = line.decode("ascii", "replace").strip()
                reply, close = self._answer(command)
                stream.write(reply.encode() + b"\n")
                if close:
                    break
        except OSError:
            pass
        finally:
            self._socket.close()

    def _answer(self, command):
        controller = self._controller
        with controller.lock:
            playing = controller.runtime_state == rtde.RUNTIME_PLAYING
            if command == "quit":
                return "Disconnected", True
            if command == "stop":
                controller.stop_script("dashboard stop")
                return "Stopped", False
            if command == "unlock protective stop":
                controller.unlock_protective_stop()
                return "Protective stop releasing", False
            answers = {
                "PolyscopeVersion": "URSoftware 3.15.7.106331 (hrc-cell "
                                    "ur-emulator)",
                "get serial number": "20180000000",
                "is in remote control": "true",
                "robotmode": "Robotmode: RUNNING",
                "safetymode": "Safetymode: " + (
                    "PROTECTIVE_STOP" if controller.protective_stop
                    else "NORMAL"),
                "safetystatus": "Safetystatus: " + (
                    "PROTECTIVE_STOP" if controller.protective_stop
                    else "NORMAL"),
                "running": f"Program running: {str(playing).lower()}",
                "programState": ("PLAYING" if playing else "STOPPED") +
                                " rtde_control",
                "close popup": "closing popup",
                "close safety popup": "closing safety popup",
            }
        return answers.get(command,
                           f"could not understand: '{command}'"), False


class ScriptSession:
    """The script port: a URScript program (ur_rtde's control script) or a
    one-line command."""

    def __init__(self, connection, controller):
        self._socket = connection
        self._controller = controller

    def serve(self):
        text = ""
        try:
            while True:
                chunk = self._socket.recv(65536)
                if not chunk:
                    break
                text += chunk.decode("utf-8", "replace")
                text = self._run(text)
        except OSError:
            pass
        finally:
            self._socket.close()

    def _run(self, text):
        """Runs what is complete in `text`; returns the rest."""
        stripped = text.lstrip()
        if stripped.startswith("def "):
            if not stripped.rstrip().endswith("\nend"):
                return text                  # the program is still coming
            name = stripped[4:stripped.find("(")]
            with self._controller.lock:
                if name == "rtde_control":
                    self._controller.start_script()
                else:
                    _log.warning("ur-emulator: program %r not emulated "
                                 "(only ur_rtde's rtde_control)", name)
            return ""
        if "\n" not in text:
            return text
        line, rest = text.split("\n", 1)
        with self._controller.lock:
            if line.strip().startswith(("stopj", "stopl", "halt")):
                self._controller.stop_script(line.strip())
            elif line.strip():
                _log.warning("ur-emulator: script line %r not emulated",
                             line.strip())
        return self._run(rest)
