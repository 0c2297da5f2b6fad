"""The UR3 emulator against the real ur_rtde client (PyPI ur-rtde): state,
speedJ at the commanded speed and ramp (closed form), speedStop, moveJ's
trapezoid, stopScript and reconnecting, a killed client, the joint-limit
protective stop, and malformed packets; `hrc-cell run` against it, with
the Kinects in-process or as two kinect-nodes over ZeroMQ. The emulator
runs in its own process (ur_rtde's constructors hold the GIL) on a
loopback address of this Python version's own (the ports are UR's,
fixed), so that the two Drake flavours' suites can run at once."""

import math
from pathlib import Path
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
import unittest

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource
import rtde_control
import rtde_receive

from cell.assembly.checks import home_configuration
from cell.assembly.scenario import load_scenario
from cell.core.errors import CellInputError
from cell.logs.mcap_file import log_is_complete, read_log
from cell.robot import rtde_protocol as rtde
from cell.robot.rtde_station import (
    RobotProgramStopped,
    RtdeStation,
    connect_ur3,
)
from cell.robot.ur_emulator.server import DASHBOARD_PORT, RTDE_PORT
from tests.system.results_schema import check_result
from tests.system.shared_runs import LONG

ROOT = Path(__file__).resolve().parents[2]
HOST = f"127.0.0.{10 + sys.version_info.minor}"
PERIOD = 0.008


def wait_until(condition, timeout, step=0.01):
    """Polls condition() until true or `timeout` [s]; returns its value."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(step)
    return condition()


def speedj_for(control, qd, acceleration, seconds):
    """Streams speedJ(qd) at 125 Hz for `seconds` of wall time."""
    for _ in range(round(seconds / PERIOD)):
        start = control.initPeriod()
        control.speedJ(list(qd), acceleration, PERIOD)
        control.waitPeriod(start)


EMULATOR = None
SCENARIO = ROOT / "diagrams" / "responsive.yaml"
HOME = home_configuration(load_scenario(SCENARIO))


def dashboard(command):
    """The UR dashboard server's answer to one command."""
    with socket.create_connection((HOST, DASHBOARD_PORT), 2) as s:
        server = s.makefile("rw")
        server.readline()                           # the greeting
        server.write(command + "\n")
        server.flush()
        return server.readline()


def setUpModule():
    global EMULATOR
    EMULATOR = subprocess.Popen(
        [sys.executable, "-m", "cell.cli", "ur-emulator", str(SCENARIO),
         "--host", HOST,
         "--wall-time", "600"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True)
    # The compiled kernels' warm-up prints two lines (stderr) first.
    lines = [EMULATOR.stdout.readline() for _ in range(3)]
    if "UR3 emulator" not in lines[-1]:
        EMULATOR.kill()
        raise RuntimeError(f"the emulator did not start: {lines}")


def tearDownModule():
    EMULATOR.terminate()
    EMULATOR.wait(timeout=10)
    EMULATOR.stdout.close()


class TestUrEmulator(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.receive = rtde_receive.RTDEReceiveInterface(HOST)

    @classmethod
    def tearDownClass(cls):
        cls.receive.disconnect()

    def setUp(self):
        # Each test starts with the arm at rest at the scenario's home.
        self.control = self.connect()
        self.assertTrue(self.control.moveJ(list(HOME), 3.0, 6.0))

    def connect(self):
        """A new control client, disconnected at the test's end."""
        control = rtde_control.RTDEControlInterface(HOST)
        self.addCleanup(control.disconnect)
        return control

    def q(self):
        return np.array(self.receive.getActualQ())

    def qd(self):
        return np.array(self.receive.getActualQd())

    def test_the_state_is_the_simulated_arm_at_home_in_real_time(self):
        # The TCP at the task's home (responsive.yaml: tool down at
        # (0, -0.22, 0.3)), the arm at rest, the program running.
        np.testing.assert_allclose(self.receive.getActualTCPPose()[:3],
                                   [0.0, -0.22, 0.3], atol=2e-3)
        self.assertTrue(wait_until(lambda: np.abs(self.qd()).max() < 1e-3,
                                   0.5))
        self.assertTrue(self.control.isProgramRunning())
        self.assertEqual(self.receive.getRobotMode(), 7)       # RUNNING
        # The controller's clock against the wall clock over 1 s.
        t0, wall0 = self.receive.getTimestamp(), time.monotonic()
        time.sleep(1.0)
        ratio = (self.receive.getTimestamp() - t0) / (time.monotonic() -
                                                      wall0)
        self.assertGreater(ratio, 0.8)     # a loaded machine lags a little
        self.assertLess(ratio, 1.25)

    def test_speedj_at_the_commanded_speed_and_ramp_then_speed_stop(self):
        v, a, seconds = 0.2, 1.0, 1.0
        q0 = self.q()
        # The base joint on the controller's clock while the client
        # streams (a loaded machine's client starts late and overruns its
        # periods: the clock, not the loop, says how long it moved).
        samples = []
        for _ in range(round(seconds / PERIOD)):
            start = self.control.initPeriod()
            self.control.speedJ([v, 0, 0, 0, 0, 0], a, PERIOD)
            self.control.waitPeriod(start)
            samples.append((self.receive.getTimestamp(), self.q()[0]))
        t, q = np.array(samples).T
        travelled = q - q0[0]
        # The ramp from rest began sqrt(2 x / a) before the first sample
        # that had moved x.
        first = int(np.argmax(travelled > 1e-6))
        began = t[first] - np.sqrt(2 * travelled[first] / a)
        self.assertGreater(t[-1] - began, seconds - 2 * PERIOD)
        self.assertAlmostEqual(self.qd()[0], v, delta=2e-3)
        # v t - v^2 / (2 a): the ramp from rest, then constant speed. Never
        # farther (three servo periods of timing slack); on a loaded
        # machine up to 8 periods short (fresh-clone runs measured 27 and
        # 29 ms of the run's time at less than the commanded speed).
        planned = v * (t[-1] - began) - v * v / (2 * a)
        self.assertLess(travelled[-1], planned + 3 * v * PERIOD)
        self.assertGreater(travelled[-1], planned - 8 * v * PERIOD)
        np.testing.assert_allclose(self.q()[1:], q0[1:], atol=1e-3)
        # speedStop(2 rad/s^2): at rest within v / a_stop + slack, after
        # v^2 / (2 a_stop) of braking and at most four servo periods (the
        # state's age, the command's tick, the servo's step) at speed.
        before = self.q()[0]
        self.assertTrue(self.control.speedStop(2.0))
        self.assertTrue(wait_until(lambda: abs(self.qd()[0]) < 1e-3,
                                   v / 2.0 + 0.2))
        braking = self.q()[0] - before - v * v / (2 * 2.0)
        self.assertGreater(braking, -v * PERIOD)
        self.assertLess(braking, 4 * v * PERIOD)

    def test_movej_follows_the_trapezoid_to_its_target(self):
        target = self.q()
        target[0] += 0.3
        v, a = 0.5, 1.0
        start = time.monotonic()
        self.assertTrue(self.control.moveJ(list(target), v, a))
        took = time.monotonic() - start
        np.testing.assert_allclose(self.q(), target, atol=1e-3)
        # 0.3 rad at 0.5 rad/s with 1 rad/s^2 ramps: 0.5 s up, 0.1 s
        # cruising, 0.5 s down.
        expected = 0.3 / v + v / a
        self.assertGreater(took, expected - 0.05)
        self.assertLess(took, expected + 0.5)

    def test_stop_script_then_a_new_client_drives_the_arm(self):
        self.control.stopScript()
        self.assertFalse(wait_until(self.control.isProgramRunning, 0.2) and
                         self.control.isProgramRunning())
        self.assertFalse(self.control.speedJ([0.1] + [0] * 5, 1.0, PERIOD))
        self.control.disconnect()
        again = self.connect()
        self.assertTrue(again.isProgramRunning())
        q0 = self.q()
        speedj_for(again, [0, 0, 0, 0, 0, -0.3], 2.0, 0.5)
        self.assertLess(self.q()[5] - q0[5], -0.1)
        self.assertTrue(again.speedStop(3.0))

    def test_a_killed_client_leaves_the_arm_stopped(self):
        self.control.disconnect()
        script = (
            "import rtde_control\n"
            f"c = rtde_control.RTDEControlInterface('{HOST}')\n"
            "print('driving', flush=True)\n"
            "while True:\n"
            "    t = c.initPeriod()\n"
            "    c.speedJ([0.2, 0, 0, 0, 0, 0], 1.0, 0.008)\n"
            "    c.waitPeriod(t)\n")
        client = subprocess.Popen([sys.executable, "-c", script],
                                  stdout=subprocess.PIPE, text=True)
        self.addCleanup(client.stdout.close)
        self.addCleanup(client.kill)
        self.assertEqual(client.stdout.readline().strip(), "driving")
        self.assertTrue(wait_until(lambda: self.qd()[0] > 0.19, 2.0))
        client.kill()
        client.wait(timeout=5)
        # The arm ramps down (at the scenario's 3 rad/s^2) within 0.5 s.
        self.assertTrue(wait_until(lambda: np.abs(self.qd()).max() < 1e-3,
                                   0.5))
        q = self.q()
        time.sleep(0.3)
        np.testing.assert_allclose(self.q(), q, atol=1e-3)   # it stays

    def test_a_joint_driven_into_its_limit_protective_stops(self):
        # Wrist 3 (limit 2 pi) at 2 rad/s from the home's 2.6 rad.
        q0 = self.q()
        speedj_for(self.control, [0, 0, 0, 0, 0, 2.0], 3.0, 2.5)
        self.assertTrue(self.receive.isProtectiveStopped())
        self.assertLess(self.q()[5], 2 * math.pi)
        self.assertGreater(self.q()[5], 2 * math.pi - 0.2)
        self.assertLess(np.abs(self.qd()).max(), 1e-3)
        # Commands are refused until the stop is released.
        self.assertFalse(self.control.moveJ(list(q0), 1.0, 2.0))
        self.assertIn("releasing", dashboard("unlock protective stop"))
        self.assertTrue(wait_until(
            lambda: not self.receive.isProtectiveStopped(), 0.5))
        self.control.disconnect()
        self.assertTrue(self.connect().moveJ(list(q0), 2.0, 3.0))
        np.testing.assert_allclose(self.q(), q0, atol=1e-3)

    def test_a_command_it_does_not_emulate_stops_the_script(self):
        pose = self.receive.getActualTCPPose()
        self.assertFalse(self.control.moveL(pose, 0.1, 0.5))
        self.assertFalse(self.control.isProgramRunning())


class Clock(LeafSystem):
    """command_stamp: the time, until `stall` [s] (then held)."""

    def __init__(self, stall=math.inf):
        super().__init__()
        self.DeclareVectorOutputPort(
            "stamp", 1, lambda context, out: out.SetAtIndex(
                0, min(context.get_time(), stall)),
            prerequisites_of_calc={self.time_ticket()})


class TestRtdeStation(unittest.TestCase):
    """The RTDE station inside a Drake Diagram, against the emulator."""

    def setUp(self):
        scenario = load_scenario(SCENARIO)
        self.config = scenario.robot
        self.directives = scenario.resolve(scenario.model_directives)
        control = rtde_control.RTDEControlInterface(HOST)
        control.moveJ(list(HOME), 3.0, 6.0)
        control.disconnect()

    def run_station(self, qdot, seconds, stall=math.inf, go_home=False):
        """The station driven by a constant qdot_command for `seconds` of
        real time; returns (station, context)."""
        station, simulator = self.station_simulator(qdot, stall, go_home)
        simulator.AdvanceTo(seconds)
        return station, station.GetMyContextFromRoot(
            simulator.get_context())

    def station_simulator(self, qdot, stall=math.inf, go_home=False):
        """(station, real-time Simulator) of the station driven by a
        constant qdot_command."""
        builder = DiagramBuilder()
        station = builder.AddSystem(RtdeStation(
            self.config, self.directives, HOME, HOST, go_home))
        command = builder.AddSystem(ConstantVectorSource(qdot))
        clock = builder.AddSystem(Clock(stall))
        builder.Connect(command.get_output_port(),
                        station.GetInputPort("qdot_command"))
        builder.Connect(clock.get_output_port(),
                        station.GetInputPort("command_stamp"))
        builder.ExportInput(station.GetInputPort("gripper_command"), "grip")
        diagram = builder.Build()
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        diagram.GetInputPort("grip").FixValue(context, [0.085])
        simulator.set_target_realtime_rate(1.0)
        self.addCleanup(self.disconnect, station)
        return station, simulator

    @staticmethod
    def disconnect(station):
        arm = station.GetSubsystemByName("rtde_arm")
        arm._control.disconnect()
        arm._receive.disconnect()

    def test_speedj_at_the_control_rate_moves_the_arm_as_commanded(self):
        v = 0.15
        station, context = self.run_station([v, 0, 0, 0, 0, 0], 1.5)
        q = station.GetOutputPort("q").Eval(context)
        qdot = station.GetOutputPort("qdot").Eval(context)
        # At the commanded speed, the way the ramp (3 rad/s^2) allows,
        # within the RTDE round trip (a few servo periods).
        self.assertAlmostEqual(qdot[0], v, delta=2e-3)
        self.assertAlmostEqual(q[0] - HOME[0],
                               v * 1.5 - v * v / (2 * 3.0),
                               delta=6 * v * PERIOD)
        # The pose and the capsules follow the measured joints.
        X = station.GetOutputPort("tcp_pose").Eval(context)
        radius = np.hypot(*X.translation()[:2])
        self.assertAlmostEqual(radius, 0.22, delta=2e-3)   # turned about z
        self.assertEqual(len(station.GetOutputPort(
            "robot_geometry").Eval(context).radii), 11)
        status = station.GetOutputPort("robot_status").Eval(context)
        self.assertEqual(status[0], 7)                     # RUNNING
        # The station stops sending (its process stalls) while the arm
        # moves: UR's RTDE watchdog, set by the station, stops it.
        receive = rtde_receive.RTDEReceiveInterface(HOST)
        self.addCleanup(receive.disconnect)
        self.assertTrue(wait_until(
            lambda: np.abs(receive.getActualQd()).max() < 1e-3, 0.5))
        self.assertEqual(receive.getRuntimeState(), rtde.RUNTIME_STOPPED)

    def test_a_stalled_command_stops_the_arm(self):
        station, context = self.run_station([0.15, 0, 0, 0, 0, 0], 1.5,
                                            stall=0.5)
        self.assertEqual(station.GetOutputPort("watchdog_trips").Eval(
            context)[0], 1)
        receive = rtde_receive.RTDEReceiveInterface(HOST)
        self.addCleanup(receive.disconnect)
        self.assertLess(np.abs(receive.getActualQd()).max(), 1e-3)
        # It moved until the last new stamp (0.5 s), then stopped 50 ms +
        # the ramp (3 rad/s^2) later.
        travelled = receive.getActualQ()[0] - HOME[0]
        self.assertGreater(travelled, 0.15 * (0.5 - 0.05))
        self.assertLess(travelled, 0.15 * (0.5 + 0.05 + 0.1))

    def test_a_program_stopped_under_the_cell_ends_the_run(self):
        station, simulator = self.station_simulator([0.15, 0, 0, 0, 0, 0])
        simulator.AdvanceTo(0.5)
        self.assertIn("Stopped", dashboard("stop"))
        with self.assertRaisesRegex(RobotProgramStopped, "not running"):
            simulator.AdvanceTo(1.0)
        receive = rtde_receive.RTDEReceiveInterface(HOST)
        self.addCleanup(receive.disconnect)
        self.assertTrue(wait_until(
            lambda: np.abs(receive.getActualQd()).max() < 1e-3, 0.5))

    def test_a_stopped_program_is_playing_once_connected(self):
        # After a program stop (as the previous run leaves it) the receive
        # interface reports "stopped" for a packet or two after the
        # control interface restarted the script; the station's first
        # command judges the program by it, so connect_ur3 returns only
        # once it says playing.
        for _ in range(5):
            self.assertIn("Stopped", dashboard("stop"))
            receive, control = connect_ur3(HOST, HOME)
            state = receive.getRuntimeState()
            control.disconnect()
            receive.disconnect()
            self.assertEqual(state, rtde.RUNTIME_PLAYING)

    def test_it_refuses_a_robot_away_from_home_unless_told_to_go(self):
        control = rtde_control.RTDEControlInterface(HOST)
        away = HOME + [0.2, 0, 0, 0, 0, 0]
        control.moveJ(list(away), 3.0, 6.0)
        control.disconnect()
        with self.assertRaises(CellInputError) as caught:
            RtdeStation(self.config, self.directives, HOME, HOST)
        self.assertIn("not at the scenario's home", str(caught.exception))
        self.assertIn("--go-home", str(caught.exception))
        station, context = self.run_station(np.zeros(6), 0.1, go_home=True)
        np.testing.assert_allclose(station.GetOutputPort("q").Eval(context),
                                   HOME, atol=1e-2)


class TestRun(unittest.TestCase):
    """`hrc-cell run`: the cell in real time against the emulated UR3."""

    def setUp(self):
        control = rtde_control.RTDEControlInterface(HOST)
        control.moveJ(list(HOME), 3.0, 6.0)
        control.disconnect()
        self.receive = rtde_receive.RTDEReceiveInterface(HOST)
        self.addCleanup(self.receive.disconnect)

    def run_cli(self, *options, timeout=60):
        return subprocess.run(
            [sys.executable, "-m", "cell.cli", "run", str(SCENARIO),
             "--robot", HOST, "-q", *options], capture_output=True,
            text=True, cwd=ROOT, timeout=timeout)

    def test_the_cell_drives_the_robot_in_real_time(self):
        with tempfile.TemporaryDirectory() as out:
            path = Path(out) / "run.json"
            result = self.run_cli("--wall-time", "8", "--json", str(path))
            self.assertEqual(result.returncode, 0, result.stderr)
            print("\n" + result.stdout)
            document = check_result(path, "run")
        summary = document["summary"]
        self.assertEqual(document["requested"]["wall_time"], 8.0)
        self.assertGreater(summary["real_time_factor"], 0.8)
        self.assertLess(summary["real_time_factor"], 1.25)
        # The task started: the robot left home toward cube a, and the
        # arm over RTDE is where the run's monitor last saw it.
        self.assertEqual(summary["max_path_deviation_operation"], "pick_a")
        self.assertGreater(np.abs(np.array(self.receive.getActualQ()) -
                                  HOME).max(), 0.05)
        self.assertEqual(summary["contacts_while_moving"]["count"], 0)
        self.assertGreater(document["control_loop"]["jitter"]["count"], 300)
        # The first command that uses a frame goes out at least the
        # sensors' latency (2 frames) after its sample, and within the
        # issue's 100 ms (2 frames, the slave's handover, the fusion and
        # at most one control period).
        latency = document["control_loop"]["latency"]["p99"]
        self.assertGreater(latency, 2 / 30)
        self.assertLess(latency, 0.1)

    def test_two_kinect_nodes_drive_the_cell_over_zeromq(self):
        """The paper's three PCs on loopback: two kinect-nodes (simulating
        one operator, each seen by its own sensor) publish with CurveZMQ
        keys, `run` fuses their streams and drives the emulated UR3."""
        with tempfile.TemporaryDirectory() as out:
            out = Path(out)
            cli = [sys.executable, "-m", "cell.cli"]
            subprocess.run([*cli, "keys", str(out / "keys"), str(SCENARIO)],
                           check=True, capture_output=True, cwd=ROOT)
            endpoints = [f"tcp://{HOST}:{port}" for port in (5801, 5802)]
            wall_time = 20
            epoch = time.time() + 4.0       # the nodes' start-up
            for sensor, where in zip(("master", "slave"), endpoints):
                node = subprocess.Popen(
                    [*cli, "kinect-node", str(SCENARIO), "--sensor", sensor,
                     "--simulate", "--publish", where, "--keys",
                     str(out / "keys"), "--epoch", str(epoch),
                     "--wall-time", "40"], cwd=ROOT,
                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                self.addCleanup(node.wait)
                self.addCleanup(node.terminate)
            result = self.run_cli(
                "--wall-time", str(wall_time), "--skeletons", *endpoints,
                "--keys", str(out / "keys"), "--json", str(out / "run.json"),
                "--log", str(out / "run.mcap"))
            self.assertEqual(result.returncode, 0, result.stderr)
            print("\n" + result.stdout)
            document = check_result(out / "run.json", "run")
            messages, _ = read_log(out / "run.mcap")
        summary = document["summary"]
        # Paced by the wall clock, and keeping up: four real-time
        # processes (the run, two nodes, the emulator) share the 2-core
        # machine with the other flavour's suite, so under load the pace
        # dips (0.67-0.73 measured); a blocked loop would crawl far lower.
        self.assertGreater(summary["real_time_factor"], 0.5)
        self.assertLess(summary["real_time_factor"], 1.25)
        for sensor in ("master", "slave"):
            counts = document["streams"][sensor]
            # 30 Hz less the tracker's 2 % lost frames, from the epoch on.
            self.assertGreater(counts["received"], wall_time * 30 * 0.8)
            self.assertEqual(counts["malformed"] + counts["wrong_sensor"] +
                             counts["refused_handshakes"], 0)
        # The task started on the fused streams: the TCP the emulator
        # reported left home by more than 10 cm.
        tcp = np.array([m["actual"] for _, m in messages["/robot/tcp"]])
        print(f"  the TCP left home by "
              f"{np.linalg.norm(tcp - tcp[0], axis=1).max():.3f} m")
        self.assertGreater(np.linalg.norm(tcp - tcp[0], axis=1).max(), 0.1)
        # Trackers give no ground truth: the run claims no clearance (and
        # so no contact count can be checked here).
        self.assertIsNone(summary["min_clearance"])

    def test_sigterm_wherever_it_lands_stops_the_robot(self):
        # SIGTERM at random moments of `run` (seeded): while it loads,
        # builds, connects, or drives the arm; each time exit 130, the arm
        # at rest and the log closed (2 moments, one in the first second
        # and one later; the long tier 10 over the first 6 s).
        rng = np.random.default_rng(7)
        moments = rng.uniform(0.0, 6.0, 10) if LONG else \
            [rng.uniform(0.0, 1.0), rng.uniform(2.0, 6.0)]
        for moment in moments:
            with self.subTest(moment=round(moment, 2)), \
                    tempfile.TemporaryDirectory() as out:
                self.sigterm_at(moment, Path(out))

    def sigterm_at(self, moment, out):
        """SIGTERM `moment` [s] after `run` has said it started."""
        log, errors = out / "run.mcap", out / "stderr"
        with open(errors, "w") as stderr:
            run = subprocess.Popen(
                [sys.executable, "-m", "cell.cli", "run", str(SCENARIO),
                 "--robot", HOST, "-q", "--wall-time", "60", "--log",
                 str(log)], cwd=ROOT, stdout=subprocess.DEVNULL,
                stderr=stderr)
        self.addCleanup(run.kill)
        # Its first line (the kernels' warm-up) comes after the handlers.
        self.assertTrue(wait_until(lambda: "loading the compiled kernels"
                                   in errors.read_text(), 60.0))
        time.sleep(moment)
        run.send_signal(signal.SIGTERM)
        try:
            run.wait(timeout=30)
        except subprocess.TimeoutExpired:
            run.kill()
            self.fail("run did not exit after SIGTERM: " +
                      errors.read_text()[-2000:])
        self.assertEqual(run.returncode, 130, errors.read_text())
        self.assertIn("stopped", errors.read_text())
        self.assertTrue(wait_until(
            lambda: np.abs(self.receive.getActualQd()).max() < 1e-3, 0.5))
        if log.exists():
            self.assertTrue(log_is_complete(log))
        # The next run starts from home.
        control = rtde_control.RTDEControlInterface(HOST)
        control.moveJ(list(HOME), 3.0, 6.0)
        control.disconnect()

    def test_a_robot_away_from_home_is_refused_by_name(self):
        control = rtde_control.RTDEControlInterface(HOST)
        control.moveJ(list(HOME + [0.2, 0, 0, 0, 0, 0]), 3.0, 6.0)
        control.disconnect()
        result = self.run_cli("--wall-time", "1")
        self.assertEqual(result.returncode, 2)
        self.assertIn("not at the scenario's home", result.stderr)


class TestMalformedPackets(unittest.TestCase):
    """Raw RTDE packets against the emulator."""

    def exchange(self, packets):
        """Sends raw packets; returns the replies until the emulator
        closes the connection or 10 s pass (None: it stayed open; a
        loaded machine can hold the emulator's reply back for over a
        second, a closed connection returns at once)."""
        with socket.create_connection((HOST, RTDE_PORT), 10) as s:
            s.settimeout(10.0)
            for packet in packets:
                s.sendall(packet)
            replies = []
            try:
                while True:
                    reply = rtde.read_packet(s)
                    if reply is None:
                        return replies
                    replies.append(reply)
            except ConnectionResetError:
                return replies
            except TimeoutError:
                return None

    def test_unknown_fields_are_not_found(self):
        names = b"actual_q,no_such_field,"
        with socket.create_connection((HOST, RTDE_PORT), 2) as s:
            s.sendall(rtde.pack(rtde.CONTROL_PACKAGE_SETUP_OUTPUTS,
                                struct.pack(">d", 125.0) + names))
            kind, payload = rtde.read_packet(s)
        self.assertEqual(kind, rtde.CONTROL_PACKAGE_SETUP_OUTPUTS)
        self.assertEqual(payload[1:].decode(), "VECTOR6D,NOT_FOUND")

    def test_a_malformed_packet_closes_only_its_connection(self):
        garbage = [b"\x00\x01\x55",                        # size < header
                   rtde.pack(42, b"x"),                    # unknown type
                   rtde.pack(rtde.DATA_PACKAGE, b"\x07" + bytes(8)),
                   rtde.pack(rtde.CONTROL_PACKAGE_SETUP_INPUTS, b"\xff,")]
        for packet in garbage:
            with self.subTest(packet=packet):
                self.assertEqual(self.exchange([packet]), [])
        # The emulator goes on serving.
        receive = rtde_receive.RTDEReceiveInterface(HOST)
        self.assertEqual(len(receive.getActualQ()), 6)
        receive.disconnect()


if __name__ == "__main__":
    unittest.main()
