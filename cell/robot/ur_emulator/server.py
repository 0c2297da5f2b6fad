"""The emulator's server: the three ports UR's controller serves and the
deadline loop that steps the arm every servo period."""

import logging
import socket
import threading
import time

from cell.robot.ur_emulator.arm import SimulatedUr3
from cell.robot.ur_emulator.controller import EmulatedController
from cell.robot.ur_emulator.sessions import (
    DashboardSession,
    RtdeSession,
    ScriptSession,
)

_log = logging.getLogger(__name__)

RTDE_PORT, DASHBOARD_PORT, SCRIPT_PORT = 30004, 29999, 30003


class UrEmulator:
    """The emulator: the controller's tick loop and the three servers, on
    `host` (a loopback address for tests)."""

    def __init__(self, robot_config, directives, q0, host="127.0.0.1"):
        self.robot = SimulatedUr3(robot_config, directives, q0)
        self.controller = EmulatedController(
            self.robot, robot_config.speedj_acceleration)
        self.host = host
        self._stop = threading.Event()
        self._servers = []

    def start(self):
        """Binds the three ports (raises OSError when one is taken) and
        starts the loop and the servers."""
        sessions = ((RTDE_PORT, lambda c: RtdeSession(
            c, self.controller, self.robot.period)),
            (DASHBOARD_PORT, lambda c: DashboardSession(c, self.controller)),
            (SCRIPT_PORT, lambda c: ScriptSession(c, self.controller)))
        for port, session in sessions:
            server = socket.create_server((self.host, port),
                                          reuse_port=False)
            server.settimeout(0.2)
            self._servers.append(server)
            threading.Thread(target=self._accept, args=(server, session),
                             daemon=True).start()
        threading.Thread(target=self._loop, daemon=True).start()

    def _accept(self, server, session):
        while not self._stop.is_set():
            try:
                connection, _ = server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            connection.settimeout(None)
            connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            threading.Thread(target=session(connection).serve,
                             daemon=True).start()

    def _loop(self):
        """The controller's ticks on a deadline (no drift)."""
        period = self.robot.period
        start, k = time.monotonic(), 0
        while not self._stop.is_set():
            k += 1
            self.controller.tick()
            delay = start + k * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -10 * period:
                start, k = time.monotonic(), 0     # fell behind: resync

    def stop(self):
        self._stop.set()
        for server in self._servers:
            server.close()
