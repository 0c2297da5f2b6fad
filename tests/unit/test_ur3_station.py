"""The UR3 station's speedj behaviour: acceleration-limited steps, velocity
clipping, holding under gravity, and bad input."""

import math
from pathlib import Path
import tempfile
import unittest

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from cell.assembly.scenario import load_scenario
from cell.core.errors import CellInputError
from cell.core.rates import CONTROL_PERIOD
from cell.robot.kinematics import VELOCITY_LIMITS, flange_pose_dh
from cell.robot.models import DEFAULT_DIRECTIVES, add_cell_models
from cell.robot.ur3_station import (
    Gripper,
    RobotConfig,
    Ur3Station,
    set_station_configuration,
)

ROOT = Path(__file__).resolve().parents[2]
Q_START = np.array([2.7, -1.65, 1.0, -0.92, -1.571, -2.0])


def run_station(command, duration, q0=Q_START, config=None, sample=0.004):
    """Simulates the station with a fixed command; returns (t, q, qdot, v_d)
    sampled every `sample` seconds."""
    config = config or RobotConfig()
    station = Ur3Station(config, DEFAULT_DIRECTIVES, q0)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    set_station_configuration(station, context, q0)
    station.GetInputPort("qdot_command").FixValue(context, command)
    station.GetInputPort("gripper_command").FixValue(context, [0.085])
    rows = []
    for t in np.arange(0.0, duration + 1e-9, sample):
        simulator.AdvanceTo(t)
        rows.append((t, station.GetOutputPort("q").Eval(context).copy(),
                     station.GetOutputPort("qdot").Eval(context).copy(),
                     station.GetOutputPort("desired_state").Eval(context)[6:]
                     .copy()))
    t = np.array([r[0] for r in rows])
    return (t, np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
            np.array([r[3] for r in rows]), context)


def started_station(config=None, faults=()):
    """The station at rest at Q_START with the gripper open, simulated:
    (station, simulator, context, its qdot_command port)."""
    station = Ur3Station(config or RobotConfig(), DEFAULT_DIRECTIVES,
                         Q_START, faults)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    set_station_configuration(station, context, Q_START)
    station.GetInputPort("gripper_command").FixValue(context, [0.085])
    return station, simulator, context, station.GetInputPort("qdot_command")


class TestSpeedj(unittest.TestCase):
    def test_step_reached_at_configured_acceleration_then_tracked(self):
        # Both generations: the CB3's 8 ms servo (the default, the paper's
        # UR3) and the e-Series' 2 ms.
        for step in (0.008, 0.002):
            with self.subTest(time_step=step):
                self._check_step_response(step)

    def _check_step_response(self, step):
        config = RobotConfig(speedj_acceleration=2.0, time_step=step)
        command = np.array([0.4, -0.2, 0.3, 0.1, 0.0, -0.4])
        t, q, qdot, v_d, _ = run_station(command, 1.0, config=config)
        # The leading axes (|0.4|) reach the command after 0.4 / 2 = 0.2 s;
        # every joint arrives at the same time (UR's synchronised ramp).
        lead_time = 0.4 / 2.0
        before = t < lead_time - 0.01
        ramp = np.outer(np.minimum(t, lead_time) / lead_time, command)
        # The reference moves once per servo step: within one step's
        # velocity increment of the continuous ramp.
        np.testing.assert_allclose(v_d, ramp, atol=2.0 * step + 1e-9)
        moving = command != 0
        self.assertTrue(np.all(np.abs(v_d[before][:, moving])
                               < np.abs(command[moving]) - 1e-3))
        # Measured acceleration of the leading axis in the ramp.
        inside = (t > 0.04) & (t < lead_time - 0.04)
        accel = np.polyfit(t[inside], qdot[inside, 0], 1)[0]
        self.assertAlmostEqual(accel, 2.0, delta=0.1)
        # Then tracked: RMS velocity error after the ramp.
        after = t > lead_time + 0.1
        rms = np.sqrt(np.mean((qdot[after] - command) ** 2))
        print(f"\n  speedj tracking RMS error after the ramp ({step * 1e3:.0f} "
              f"ms step): {rms:.2e} rad/s")
        self.assertLess(rms, 5e-3)

    def test_commands_above_the_limits_are_clipped(self):
        command = np.array([10.0, 0.0, 0.0, -20.0, 0.0, 0.0])
        config = RobotConfig(speedj_acceleration=40.0)
        t, q, qdot, v_d, _ = run_station(command, 0.6, config=config)
        np.testing.assert_allclose(v_d[-1], np.clip(command, -VELOCITY_LIMITS,
                                                    VELOCITY_LIMITS))
        self.assertLess(np.max(np.abs(qdot[-20:, 0])), math.pi * 1.01)
        self.assertAlmostEqual(qdot[-1, 3], -2 * math.pi, delta=0.05)

    def test_zero_command_holds_the_stretched_arm_under_gravity(self):
        # Upper arm and forearm horizontal: the largest gravity torques.
        stretched = np.array([0.0, 0.0, 0.0, -math.pi / 2, 0.0, 0.0])
        t, q, qdot, v_d, context = run_station(np.zeros(6), 10.0,
                                               q0=stretched, sample=0.5)
        drift = max(np.linalg.norm(flange_pose_dh(qi)[:3, 3]
                                   - flange_pose_dh(stretched)[:3, 3])
                    for qi in q)
        print(f"\n  stretched-arm drift over 10 s: {drift * 1e6:.3f} um")
        self.assertLess(drift, 1e-3)

    def test_servo_ramp_period_is_the_plant_step(self):
        for step in (0.008, 0.002):
            station = Ur3Station(RobotConfig(time_step=step),
                                 DEFAULT_DIRECTIVES, Q_START)
            ramp = station.servo.ramp
            attribute = ramp.GetUniquePeriodicDiscreteUpdateAttribute()
            self.assertAlmostEqual(attribute.period_sec(), step)
            self.assertAlmostEqual(
                station.plant.time_step(), step)


class TestJointLimits(unittest.TestCase):
    def test_a_joint_driven_at_its_limit_stops_before_it(self):
        # The shoulder pan driven at 0.8 rad/s toward limits closed in to
        # 10 deg either side of its start (a joint_limit fault): the
        # servo stops it at the speedj ramp no later than the limit and
        # within one ramp's braking distance of it, one stop counted; a
        # command back, away from the limit, is obeyed.
        from cell.core.faults import Fault
        fault = Fault("joint_limit", "both", time=0.0, duration=10.0,
                      robot_joint="shoulder_pan_joint", angle=10.0)
        station, simulator, context, command = started_station(
            faults=[fault])
        command.FixValue(context, [0.8, 0, 0, 0, 0, 0])
        simulator.AdvanceTo(2.0)
        q = station.GetOutputPort("q").Eval(context)
        limit = Q_START[0] + math.radians(10.0)
        braking = 0.8 ** 2 / (2 * RobotConfig().speedj_acceleration)
        self.assertLessEqual(q[0], limit + 1e-3)
        self.assertGreater(q[0], limit - braking - 0.02)
        self.assertLess(abs(station.GetOutputPort("qdot").Eval(context)[0]),
                        0.01)
        stops = station.GetOutputPort("limit_stops")
        self.assertEqual(stops.Eval(context)[0], 1)
        # Back at 0.5 rad/s for 0.3 s: about 0.13 rad, short of the lower
        # limit 20 deg away.
        command.FixValue(context, [-0.5, 0, 0, 0, 0, 0])
        simulator.AdvanceTo(2.3)
        self.assertLess(station.GetOutputPort("q").Eval(context)[0],
                        q[0] - 0.08)
        self.assertEqual(stops.Eval(context)[0], 1)


class TestWatchdog(unittest.TestCase):
    def test_commands_that_stop_arriving_stop_the_arm(self):
        # A stamp refreshed every 16 ms keeps the command; when it stops
        # changing, after command_timeout (50 ms) the arm ramps to a stop
        # at the speedj acceleration (0.3 / 3 = 0.1 s), one trip counted.
        config = RobotConfig()
        station = Ur3Station(config, DEFAULT_DIRECTIVES, Q_START)
        simulator = Simulator(station)
        context = simulator.get_mutable_context()
        set_station_configuration(station, context, Q_START)
        command = np.array([0.3, 0, 0, 0, 0, 0])
        station.GetInputPort("qdot_command").FixValue(context, command)
        station.GetInputPort("gripper_command").FixValue(context, [0.085])
        t = 0.0
        while t < 0.5:
            station.GetInputPort("command_stamp").FixValue(context, [t])
            t += 0.016
            simulator.AdvanceTo(t)
        qdot = station.GetOutputPort("qdot").Eval(context)
        self.assertAlmostEqual(qdot[0], 0.3, delta=0.01)
        trips = station.GetOutputPort("watchdog_trips")
        self.assertEqual(trips.Eval(context)[0], 0)
        silent_from = t - 0.016           # the last new stamp arrived then
        speeds = []
        while t < silent_from + 0.4:
            t += 0.008
            simulator.AdvanceTo(t)
            speeds.append((t, station.GetOutputPort("qdot").Eval(context)[0]))
        self.assertEqual(trips.Eval(context)[0], 1)
        still = next(time for time, v in speeds if abs(v) < 0.01)
        print(f"\n  speedj watchdog: standstill {still - silent_from:.3f} s "
              "after the last command")
        self.assertGreater(still - silent_from, 0.05 + 0.08)
        self.assertLess(still - silent_from, 0.05 + 0.1 + 0.05)


class TestForceLimit(unittest.TestCase):
    def push(self, force):
        """The base joint commanded at 0.3 rad/s; from t = 0.5 s the
        contact_force input reads `force` [N]. Returns (the base joint's
        speed before the push, after 0.3 s of it, the force stops)."""
        station, simulator, context, command = started_station()
        command.FixValue(context, [0.3, 0, 0, 0, 0, 0])
        contact = station.GetInputPort("contact_force")
        contact.FixValue(context, [0.0])
        simulator.AdvanceTo(0.5)
        before = station.GetOutputPort("qdot").Eval(context)[0]
        contact.FixValue(context, [force])
        simulator.AdvanceTo(0.8)
        return (before, station.GetOutputPort("qdot").Eval(context)[0],
                station.GetOutputPort("force_stops").Eval(context)[0])

    def test_a_push_above_the_limit_stops_the_arm(self):
        # UR's default 150 N: at 200 N the arm brakes on the speedj ramp
        # (0.3 / 3 = 0.1 s) and stays stopped while the force lasts, one
        # stop counted; at 100 N it drives on.
        before, after, stops = self.push(200.0)
        self.assertAlmostEqual(before, 0.3, delta=0.01)
        self.assertLess(abs(after), 1e-3)
        self.assertEqual(stops, 1)
        before, after, stops = self.push(100.0)
        self.assertAlmostEqual(after, 0.3, delta=0.01)
        self.assertEqual(stops, 0)


class TestHeldArm(unittest.TestCase):
    def test_an_arm_pressed_onto_the_table_lifts_off_when_told(self):
        # The shoulder driven down at 0.5 rad/s for 4 s: the gripper
        # meets the table after about 3 s and the arm is held there while
        # the command goes on. Reversed, a UR lifts off at once and no
        # faster than told; a reference wound up behind the table (0.47
        # rad of it at 4 s) kept the arm pressed for 1.2 s and then let
        # it go at 0.78 rad/s.
        station, simulator, context, command = started_station()
        command.FixValue(context, [0, 0.5, 0, 0, 0, 0])
        simulator.AdvanceTo(4.0)
        q_held = station.GetOutputPort("q").Eval(context)[1]
        # Held: the free arm would be at -1.65 + 0.5 * 4 = 0.35 rad.
        self.assertLess(q_held, 0.35 - 0.3)
        self.assertEqual(station.GetOutputPort("held_back").Eval(context),
                         [1.0])
        command.FixValue(context, [0, -0.5, 0, 0, 0, 0])
        lift_off, fastest = None, 0.0
        for t in np.arange(4.008, 6.0, 0.008):
            simulator.AdvanceTo(t)
            qdot = station.GetOutputPort("qdot").Eval(context)
            fastest = max(fastest, np.abs(qdot).max())
            if lift_off is None and qdot[1] < -0.25:
                lift_off = t - 4.0
        print(f"\n  held arm: lifts off {lift_off * 1e3:.0f} ms after the "
              f"reversed command, fastest joint {fastest:.3f} rad/s")
        # The speedj ramp alone takes 0.5 / 3 = 0.17 s to reverse to
        # -0.25 rad/s from rest, and the reference's 0.05 rad of lead
        # another 0.1 s at 0.5 rad/s.
        self.assertLess(lift_off, 0.45)
        self.assertLess(fastest, 0.5 * 1.01)


class PinnedHand(LeafSystem):
    """A hand pinned `lever` [m] out from the base axis, `gap` [rad] of
    the base joint ahead: the force k x depth (75 N/mm) it feels, sampled
    at the control period as ContactForce samples it; the peak kept."""

    def __init__(self, q_contact, lever):
        super().__init__()
        self._q = self.DeclareVectorInputPort("q", 6)
        self._state = self.DeclareDiscreteState(2)      # [force, peak]
        self.DeclareVectorOutputPort(
            "force", 1, lambda context, out: out.SetAtIndex(
                0, context.get_discrete_state(self._state).value()[0]),
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})
        self.DeclarePeriodicDiscreteUpdateEvent(CONTROL_PERIOD, 0.0,
                                                self._update)
        self._contact, self._lever = q_contact, lever

    def _update(self, context, state):
        depth = self._lever * (self._q.Eval(context)[0] - self._contact)
        force = 75e3 * max(depth, 0.0)
        peak = context.get_discrete_state(self._state).value()[1]
        state.set_value(self._state, [force, max(peak, force)])

    def peak(self, context):
        return context.get_discrete_state(self._state).value()[1]


class TestPinnedHand(unittest.TestCase):
    """The shield's model of the force limit's stop (cell/control/
    safety.py: the force reaches the station one control period late, the
    arm goes on for the stop delay, then brakes on the ramp) against the
    simulated station pressing a pinned hand, with diagrams/pfl.yaml's
    robot (its speedj acceleration, the 50 N force limit) and stop
    delay."""

    LEVER = 0.3

    @classmethod
    def setUpClass(cls):
        scenario = load_scenario(ROOT / "diagrams" / "pfl.yaml")
        cls.config, cls.safety = scenario.robot, scenario.safety

    def peak_force(self, speed):
        """The base joint driven at `speed` [rad/s] into the hand: the
        peak force [N]."""
        acceleration = self.config.speedj_acceleration
        builder = DiagramBuilder()
        station = builder.AddSystem(Ur3Station(self.config,
                                               DEFAULT_DIRECTIVES, Q_START))
        # Contact after 0.3 s at full speed.
        hand = builder.AddSystem(PinnedHand(
            Q_START[0] + speed * (speed / acceleration / 2 + 0.3),
            self.LEVER))
        builder.Connect(station.GetOutputPort("q"), hand.get_input_port())
        builder.Connect(hand.get_output_port(),
                        station.GetInputPort("contact_force"))
        diagram = builder.Build()
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        set_station_configuration(station, context, Q_START)
        mine = station.GetMyMutableContextFromRoot(context)
        station.GetInputPort("qdot_command").FixValue(mine, [speed, 0, 0, 0,
                                                             0, 0])
        station.GetInputPort("gripper_command").FixValue(mine, [0.085])
        simulator.AdvanceTo(speed / acceleration + 0.3 + 0.5)
        return hand.peak(hand.GetMyContextFromRoot(context))

    def test_the_shields_closing_speed_keeps_a_pinned_hand_within_140_n(
            self):
        # The hand takes (140 - 50) N / 75 N/mm = 1.2 mm past the limit:
        # the shield's largest closing speed v for it solves
        # v (T + d) + v^2 / (2 r a) = 1.2 mm.
        self.assertEqual(self.config.force_limit, 50.0)
        room = (140.0 - self.config.force_limit) / 75e3
        delay = CONTROL_PERIOD + self.safety.stop_delay
        a = 1.0 / (2 * self.LEVER * self.config.speedj_acceleration)
        v = (-delay + math.sqrt(delay ** 2 + 4 * a * room)) / (2 * a)
        allowed = self.peak_force(v / self.LEVER)
        faster = self.peak_force(2 * v / self.LEVER)
        print(f"\n  pinned hand, force limit 50 N: at the shield's "
              f"{v * 1e3:.0f} mm/s {allowed:.0f} N, at twice it "
              f"{faster:.0f} N")
        self.assertLessEqual(allowed, 140.0)
        self.assertGreater(allowed, 50.0)       # it was pressed
        self.assertGreater(faster, 140.0)


class TestGripper(unittest.TestCase):
    def test_the_fingers_close_at_their_speed_and_stop_at_the_command(self):
        # 2F-85 at 0.1 m/s, open 85 mm, commanded to 40 mm at t = 0: 1.6 mm
        # each 16 ms period, so 45 mm take 28.125 periods: 84 - 1.6 k mm
        # after k periods, then 40 mm held; a command past the stroke
        # (0.2 m) opens it to 85 mm and no further.
        gripper = Gripper(0.1, 0.085)
        simulator = Simulator(gripper)
        context = simulator.get_mutable_context()
        gripper.get_input_port().FixValue(context, [0.04])
        opening = gripper.get_output_port()
        for k in range(1, 29):
            simulator.AdvanceTo(k * 0.016 - 1e-6)
            self.assertAlmostEqual(opening.Eval(context)[0],
                                   0.085 - 0.0016 * k, delta=1e-12)
        simulator.AdvanceTo(0.6)
        self.assertAlmostEqual(opening.Eval(context)[0], 0.04, delta=1e-12)
        gripper.get_input_port().FixValue(context, [0.2])
        simulator.AdvanceTo(1.2)
        self.assertAlmostEqual(opening.Eval(context)[0], 0.085,
                               delta=1e-12)


class TestRobotPose(unittest.TestCase):
    def test_capsules_and_tcp_equal_the_scene_graphs_poses(self):
        # The station's robot_geometry comes from one kinematics pass of the
        # control plant; the scene graph places the same capsules from the
        # simulated plant: both must agree.
        station = Ur3Station(RobotConfig(), DEFAULT_DIRECTIVES,
                                   Q_START)
        context = station.CreateDefaultContext()
        set_station_configuration(station, context, Q_START)
        capsules = station.GetOutputPort("robot_geometry").Eval(context)
        query = station.GetOutputPort("query_object").Eval(context)
        inspector = query.inspector()
        by_name = {inspector.GetName(g): g
                   for g in inspector.GetAllGeometryIds()}
        self.assertEqual(len(capsules.names), 11)
        for name, start, end, radius in zip(capsules.names, capsules.starts,
                                            capsules.ends, capsules.radii):
            geometry = by_name[name]
            shape = inspector.GetShape(geometry)
            X_WG = query.GetPoseInWorld(geometry)
            half = np.array([0.0, 0.0, shape.length() / 2])
            np.testing.assert_allclose(start, X_WG.multiply(-half),
                                       atol=1e-12)
            np.testing.assert_allclose(end, X_WG.multiply(half), atol=1e-12)
            self.assertEqual(radius, shape.radius())
        plant = station.plant
        X_WT = station.GetOutputPort("tcp_pose").Eval(context)
        np.testing.assert_allclose(
            X_WT.GetAsMatrix4(),
            plant.GetFrameByName("tcp").CalcPoseInWorld(
                plant.GetMyContextFromRoot(context)).GetAsMatrix4(),
            atol=1e-12)


class TestModelErrors(unittest.TestCase):
    def test_missing_directives_file_is_named(self):
        with self.assertRaises(CellInputError) as caught:
            add_cell_models(MultibodyPlant(0.0), "/nonexistent/cell.yaml")
        self.assertIn("/nonexistent/cell.yaml", str(caught.exception))

    def test_broken_directives_file_is_named(self):
        with tempfile.NamedTemporaryFile("w", suffix=".dmd.yaml",
                                         delete=False) as f:
            f.write("directives:\n- add_model: {name: x, file: nothere.sdf}\n")
        with self.assertRaises(CellInputError) as caught:
            add_cell_models(MultibodyPlant(0.0), f.name)
        self.assertIn(f.name, str(caught.exception))
        self.assertIn("nothere.sdf", str(caught.exception))


if __name__ == "__main__":
    unittest.main()
