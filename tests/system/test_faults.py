"""Sensor faults: each kind's effect on a noise-free Kinect's stream
against the truth, the fusion's answers to a frozen stream and to an
outlier, and the fault campaign of `hrc-cell faults`, measured."""

import copy
import dataclasses
import math
from pathlib import Path
import subprocess
import sys
import tempfile
import unittest

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator

from cell.assembly.diagram import StateLayoutMismatch, build_cell
from cell.assembly.scenario import load_scenario, validate
from cell.core.errors import CellInputError
from cell.core.faults import Fault, walk_away
from cell.core.rates import KINECT_PERIOD
from cell.core.skeleton import (
    UPPER_BODY,
    UPPER_BODY_INDICES,
    BodyFrame,
    Capsules,
    JointType,
    Skeleton,
    TrackingState,
    body_capsules,
)
from cell.experiments.fault_campaign import (
    fault_free_prefix,
    first_motion,
    run_fault,
    verdict,
)
from cell.perception.fusion import FusionConfig, SkeletonFusion
from cell.perception.kinect import KinectConfig, KinectSensor
from cell.task.monitor import COLUMNS
from tests.system.results_schema import check_result
from tests.system.shared_runs import LONG, LONG_ONLY

ROOT = Path(__file__).resolve().parents[2]
C = {name: i for i, name in enumerate(COLUMNS)}
# A standing operator 2 m in front of the sensor, arms down.
TRUTH = np.zeros((25, 3))
for joint in JointType:
    TRUTH[int(joint)] = [2.0, 0.02 * (int(joint) % 7 - 3),
                         1.2 - 0.04 * int(joint)]
HAND = int(JointType.HandRight)


def noise_free(**overrides):
    config = KinectConfig(position=[0.0, 0.0, 1.0], look_at=[2.0, 0.0, 0.5],
                          noise_torso=0.0, noise_limbs=0.0, noise_hands=0.0,
                          bias_torso=0.0, bias_limbs=0.0, bias_hands=0.0,
                          noise_inferred=0.0, drop_probability=0.0,
                          latency_frames=2, min_tracked_joints=0, phase=0.0,
                          stamp_jitter=0.0, confusion_rate=0.0,
                          reacquire_rate=0.0)
    return dataclasses.replace(config, **overrides)


def delivered_frames(fault, seconds=2.0, config=None):
    """(time, delivered BodyFrame) of one Kinect with `fault`, every frame,
    the operator standing still."""
    sensor = KinectSensor(config or noise_free(), 0, 0, master=True,
                          faults=[fault])
    simulator = Simulator(sensor)
    context = simulator.get_mutable_context()
    sensor.GetInputPort("skeleton").FixValue(context, Skeleton(TRUTH))
    sensor.GetInputPort("body").FixValue(context, body_capsules(TRUTH))
    sensor.GetInputPort("robot_geometry").FixValue(context, Capsules.none())
    frames = []
    for k in range(int(seconds / KINECT_PERIOD)):
        t = (k + 0.5) * KINECT_PERIOD
        simulator.AdvanceTo(t)
        frames.append((t, sensor.GetOutputPort("body_frame").Eval(context)))
    return sensor, frames


class TestFaultsOnTheStream(unittest.TestCase):
    def test_dead_sensor_stops_sending_then_resumes(self):
        _, frames = delivered_frames(Fault("sensor_dead", time=0.5,
                                           duration=0.5))
        during = [f.sample_time for t, f in frames if 0.65 < t < 1.0]
        self.assertEqual(len(set(during)), 1)          # one frame, ageing
        after = [f.sample_time for t, f in frames if t > 1.2]
        self.assertEqual(len(set(after)), len(after))  # new frames again

    def test_latency_spike_delays_delivery_by_its_frames(self):
        _, frames = delivered_frames(Fault("latency_spike", time=1.0,
                                           duration=0.6, delay=0.5),
                                     seconds=2.5)
        for t, frame in frames:
            tick = math.floor(t / KINECT_PERIOD) * KINECT_PERIOD
            if tick > 0.2:
                age = round((tick - frame.sample_time) / KINECT_PERIOD)
                spiking = 1.0 <= tick < 1.6
                self.assertEqual(age, 2 + (15 if spiking else 0), t)

    def test_frozen_frames_repeat_the_body_with_fresh_times(self):
        sensor, frames = delivered_frames(
            Fault("frozen_frames", time=0.5, duration=0.5),
            config=noise_free(noise_torso=0.01, noise_hands=0.03,
                              noise_limbs=0.02))
        frozen = [f for t, f in frames if 0.65 < t < 1.0]
        self.assertGreater(len(frozen), 5)
        for frame in frozen[1:]:
            np.testing.assert_array_equal(frame.positions,
                                          frozen[0].positions)
        times = [f.sample_time for f in frozen]
        self.assertEqual(len(set(times)), len(times))

    def test_lying_joints_and_bumped_sensor_against_the_truth(self):
        X_WC = noise_free().pose()
        truth_C = X_WC.inverse().multiply(TRUTH.T).T
        cases = {
            "nan_joints": Fault("nan_joints", time=0.5, joint="HandRight"),
            "outlier_joint": Fault("outlier_joint", time=0.5,
                                   joint="HandRight", offset=[0, 0, 1.0]),
            "extrinsic_drift": Fault("extrinsic_drift", time=0.5,
                                     offset=[0.05, 0, 0], angle=5.0),
            "clock_skew": Fault("clock_skew", time=0.5, skew=0.1),
            "body_swap": Fault("body_swap", time=0.5,
                               offset=[0.5, 0.6, 0.0]),
        }
        for name, fault in cases.items():
            with self.subTest(fault=name):
                _, frames = delivered_frames(fault, seconds=1.5)
                t, frame = next((t, f) for t, f in frames
                                if f.sample_time >= 0.7 and
                                f.sample_time < 2.0)
                sampled = round((frame.sample_time - (0.1 if name ==
                                 "clock_skew" else 0)) / KINECT_PERIOD)
                if name == "nan_joints":
                    self.assertTrue(np.all(np.isnan(frame.positions[HAND])))
                    self.assertEqual(frame.tracking[HAND],
                                     TrackingState.Tracked)
                elif name == "outlier_joint":
                    p_W = X_WC.multiply(frame.positions[HAND])
                    np.testing.assert_allclose(p_W, TRUTH[HAND] + [0, 0, 1],
                                               atol=1e-12)
                elif name == "extrinsic_drift":
                    bumped = X_WC @ RigidTransform(
                        RollPitchYaw(0, math.radians(5.0), 0), [0.05, 0, 0])
                    np.testing.assert_allclose(
                        frame.positions,
                        bumped.inverse().multiply(TRUTH.T).T, atol=1e-12)
                    self.assertGreater(np.abs(frame.positions -
                                              truth_C).max(), 0.1)
                elif name == "body_swap":
                    np.testing.assert_allclose(
                        X_WC.multiply(frame.positions.T).T,
                        TRUTH + [0.5, 0.6, 0.0], atol=1e-12)
                else:
                    # The sample was taken at tick k but stamped 0.1 s on.
                    self.assertAlmostEqual(frame.sample_time,
                                           sampled * KINECT_PERIOD + 0.1)


class TestOperatorLeaves(unittest.TestCase):
    def test_the_walk_out_and_back_is_minimum_jerk_at_walking_speed(self):
        fault = Fault("operator_leaves", "both", time=10.0, duration=9.0,
                      offset=[0.0, 3.0, 0.0])
        walk = 1.875 * 3.0 / 1.6        # minimum jerk, peak 1.6 m/s
        for t, expected in ((9.9, 0.0), (10.0, 0.0), (10 + walk / 2, 1.5),
                            (10 + walk, 3.0), (14.5, 3.0),
                            (19 - walk / 2, 1.5), (19.0, 0.0)):
            np.testing.assert_allclose(walk_away([fault], t),
                                       [0.0, expected, 0.0], atol=1e-12)
        # The fastest step, by finite differences: ISO 13855's 1.6 m/s.
        times = np.arange(9.9, 19.1, 1e-3)
        steps = np.diff([walk_away([fault], t)[1] for t in times]) / 1e-3
        self.assertAlmostEqual(np.abs(steps).max(), 1.6, delta=1e-3)

    def test_a_fault_too_short_to_walk_back_is_refused(self):
        scenario = load_scenario(ROOT / "diagrams" / "responsive.yaml")
        scenario.faults = [Fault("operator_leaves", "both", time=1.0,
                                 duration=4.0, offset=[0.0, 3.0, 0.0])]
        with self.assertRaises(CellInputError) as caught:
            validate(scenario)
        self.assertIn("faults[0].duration", str(caught.exception))
        self.assertIn("7.03 s", str(caught.exception))


def fused_frames(sensor, positions, sample_time):
    p_C = np.zeros((25, 3))
    p_C[UPPER_BODY_INDICES] = positions
    return BodyFrame(sensor, p_C, np.full(25, TrackingState.Tracked),
                     sample_time, sample_time, True)


class TestFusionAgainstFaults(unittest.TestCase):
    def setUp(self):
        # Both sensors at the world origin, axes aligned: camera = world.
        self.fusion = SkeletonFusion(FusionConfig(bone_weight=0.0),
                                     [RigidTransform(), RigidTransform()])
        self.state = self.fusion.CreateDefaultContext() \
            .get_abstract_state(0).get_value()
        rng = np.random.default_rng(2)
        self.body = rng.uniform(-0.3, 0.3, (len(UPPER_BODY), 3)) + \
            [0, 0, 2.0]

    def step(self, state, master, slave, t):
        return self.fusion.fuse(state, [fused_frames("master", master, t),
                                        fused_frames("slave", slave, t)], t)

    def test_a_frozen_stream_is_not_used_until_it_moves(self):
        rng = np.random.default_rng(3)
        state, frozen = self.state, self.body + 0.001
        for k in range(6):
            t = k * KINECT_PERIOD
            slave = self.body + rng.normal(0, 0.005, self.body.shape)
            master = frozen if k >= 2 else self.body + 0.002 * k
            state = self.step(state, master, slave, t)
            self.assertEqual(state.fused.sources, 1 if k >= 3 else 2, k)
        state = self.step(state, self.body, self.body, 6 * KINECT_PERIOD)
        self.assertEqual(state.fused.sources, 2)

    def test_an_outlier_joint_is_dropped_for_the_sensor_that_jumped(self):
        state = self.step(self.state, self.body, self.body, 0.0)
        hand = UPPER_BODY.index(JointType.HandRight)
        lying = self.body.copy()
        lying[hand] += [0.0, 0.0, 1.0]
        state = self.step(state, lying, self.body + 0.01, KINECT_PERIOD)
        self.assertEqual(state.fused.rejected_outliers, 1)
        # The hand is the slave's (the master's jumped 1 m from the last
        # estimate); the other joints the mean of both.
        np.testing.assert_allclose(state.fused.positions[hand],
                                   self.body[hand] + 0.01, atol=1e-9)


    def learnt(self, frames=3):
        """The fusion state after both sensors saw the body a few times
        (so that it has learnt the bone lengths)."""
        rng = np.random.default_rng(4)
        state = self.state
        for k in range(frames):
            state = self.step(state, *(self.body + rng.normal(
                0, 1e-4, (2, *self.body.shape))), k * KINECT_PERIOD)
        return state

    def test_an_outlier_only_one_sensor_sees_is_dropped_by_its_bones(self):
        hand = UPPER_BODY.index(JointType.HandRight)
        tip = UPPER_BODY.index(JointType.HandTipRight)
        t = 3 * KINECT_PERIOD
        for joint, others_drift in ((hand, 0.01), (tip, 0.01)):
            with self.subTest(joint=UPPER_BODY[joint].name):
                state = self.learnt()
                lying = self.body + others_drift
                lying[joint] += [0.0, 0.0, 1.0]
                # The slave has lost the body: nothing to compare with.
                frames = [fused_frames("master", lying, t),
                          BodyFrame.empty("slave")]
                fused = self.fusion.fuse(state, frames, t).fused
                self.assertEqual(fused.sources, 1)
                self.assertEqual(fused.rejected_outliers, 1)
                # The jumped joint is held where it was, the rest follow
                # the master.
                np.testing.assert_allclose(fused.positions[joint],
                                           self.body[joint], atol=1e-3)
                others = np.arange(len(UPPER_BODY)) != joint
                np.testing.assert_allclose(fused.positions[others],
                                           lying[others], atol=1e-9)
        # Without the gate the fused hand goes where the liar says.
        self.fusion = SkeletonFusion(
            FusionConfig(bone_weight=0.0, bone_gate=1e9),
            [RigidTransform(), RigidTransform()])
        state, fusion = self.learnt(), self.fusion
        lying = self.body.copy()
        lying[hand] += [0.0, 0.0, 1.0]
        fused = fusion.fuse(state, [fused_frames("master", lying, t),
                                    BodyFrame.empty("slave")], t).fused
        np.testing.assert_allclose(fused.positions[hand], lying[hand],
                                   atol=1e-9)

    def test_a_frame_younger_than_its_latency_is_not_used(self):
        latency = 2 * KINECT_PERIOD
        fusion = SkeletonFusion(FusionConfig(bone_weight=0.0),
                                [RigidTransform(), RigidTransform()],
                                latencies=[latency, latency])
        tolerance = FusionConfig().clock_tolerance
        t = 1.0
        for skew, used in ((0.0, True), (tolerance - 0.001, True),
                           (tolerance + 0.001, False), (0.1, False)):
            with self.subTest(skew=skew):
                # Both sampled `latency` before the fusion instant; the
                # slave's stamp runs `skew` ahead.
                frames = [fused_frames("master", self.body, t - latency),
                          fused_frames("slave", self.body + 0.01,
                                       t - latency + skew)]
                fused = fusion.fuse(self.state, frames, t).fused
                self.assertEqual(fused.sources, 2 if used else 1)
                self.assertEqual(fused.rejected_early, 0 if used else 1)


def campaign(scenario, *options):
    """`hrc-cell faults SCENARIO --window 1.5 OPTIONS`: its rows by fault
    name."""
    with tempfile.TemporaryDirectory() as out:
        path = Path(out) / "faults.json"
        result = subprocess.run(
            [sys.executable, "-m", "cell.cli", "faults",
             str(ROOT / "diagrams" / scenario), "--window", "1.5", "-q",
             "--json", str(path), *options],
            capture_output=True, text=True, cwd=ROOT, timeout=900)
        if result.returncode not in (0, 1):
            raise AssertionError(result.stderr)
        print("\n" + result.stdout)
        document = check_result(path, "faults")
        return {r["fault"]: r for r in document["faults"]}


class TestVerdict(unittest.TestCase):
    """A fault's verdict from records: the hand closes in at 1 m/s and
    touches at sample 5, the arm at 0.5 rad/s or already still then."""

    def records(self, arm_speed_at_contact):
        rows = np.zeros((8, len(COLUMNS)))
        rows[:, C["time"]] = np.arange(8) * 0.016
        rows[:, C["clearance"]] = 0.08 - 0.016 * np.arange(8)
        rows[:, C["max_joint_speed"]] = 0.5
        rows[5:, C["max_joint_speed"]] = arm_speed_at_contact
        return rows

    def figures(self, above=0, head=0, true=0):
        return {"contacts_above_limits": {"count": above},
                "head_contacts": {"count": head},
                "true_ssm_violations": {"count": true, "seconds": 0.016 *
                                        true}}

    def test_each_reason_and_its_absence(self):
        moving, still = self.records(0.5), self.records(0.0)
        self.assertEqual(verdict(moving, self.figures()), (True, ""))
        safe, because = verdict(moving, self.figures(true=3))
        self.assertFalse(safe)
        self.assertIn("the arm moving when the body got to it", because)
        # Stopped before the body got there: S_p broken, yet safe.
        self.assertEqual(verdict(still, self.figures(true=3)), (True, ""))
        self.assertEqual(verdict(still, self.figures(above=1))[0], False)
        self.assertIn("head", verdict(still, self.figures(head=1))[1])


class TestSharedPrefix(unittest.TestCase):
    def assert_same(self, a, b, path=""):
        """Two FaultResult dicts alike: numbers to 1e-6 (the cells are
        built apart, their sums round apart), the rest equal; the times
        the computer took aside."""
        if isinstance(a, dict):
            self.assertEqual(set(a), set(b), path)
            for key in a:
                if key not in ("wall_time", "real_time_factor"):
                    self.assert_same(a[key], b[key], f"{path}.{key}")
        elif isinstance(a, list):
            self.assertEqual(len(a), len(b), path)
            for k, (x, y) in enumerate(zip(a, b)):
                self.assert_same(x, y, f"{path}[{k}]")
        elif isinstance(a, float):
            if not (math.isnan(a) and math.isnan(b)):
                self.assertAlmostEqual(a, b, delta=1e-6, msg=path)
        else:
            self.assertEqual(a, b, path)

    def test_a_fault_run_from_the_shared_prefix_equals_one_from_rest(self):
        # The hand lost by one sensor from 3 s, its worst-case hand driven
        # in: run from rest, and twice from one fault-free prefix (the
        # second finds the prefix as the first left it).
        scenario = load_scenario(ROOT / "diagrams" / "responsive.yaml")
        fault = Fault("nan_joints", "master", time=3.0, duration=1.0,
                      joint="HandRight")
        alone = run_fault(scenario, fault, window=1.0).to_dict()
        prefix = fault_free_prefix(scenario, fault.time)
        for _ in range(2):
            shared = run_fault(scenario, fault, window=1.0,
                               prefix=prefix).to_dict()
            self.assert_same(alone, shared)
        self.assertEqual(alone["detected_by"],
                         "fusion (non-finite joints rejected)")
        self.assertGreater(alone["summary"]["simulated_time"], 4.9)


    def test_the_first_motions_run_is_the_prefix_of_the_faults_there(self):
        # first_motion keeps its run's state where the robot first moves,
        # and goes on past it to measure the joint's travel: the kept
        # records stop at that instant, and a fault going on from them
        # equals one going on from a prefix simulated to it on its own.
        scenario = load_scenario(ROOT / "diagrams" / "responsive.yaml")
        motion = first_motion(scenario, 2.0, 1.0)
        cell, kept = motion.prefix
        self.assertEqual(kept.get_time(), motion.time)
        recorded = cell.monitor.log(kept).array()[:, C["time"]]
        self.assertLessEqual(recorded.max(), motion.time)
        fault = Fault("nan_joints", "master", time=motion.time,
                      duration=1.0, joint="HandRight")
        alone = run_fault(scenario, fault, window=1.0,
                          prefix=fault_free_prefix(scenario, motion.time))
        shared = run_fault(scenario, fault, window=1.0, prefix=motion.prefix)
        self.assert_same(alone.to_dict(), shared.to_dict())
        self.assertGreater(motion.travel, 0.5)

    def test_a_fault_that_needs_more_state_does_not_take_the_prefix(self):
        # A joint_limit fault's guard keeps one more number (its joint's
        # centre): a fault-free prefix does not fit, and nothing of the
        # cell changes (its run starts from rest instead).
        scenario = load_scenario(ROOT / "diagrams" / "responsive.yaml")
        prefix = fault_free_prefix(scenario, 0.5)
        faulty = copy.deepcopy(scenario)
        faulty.faults = [Fault("joint_limit", "both", time=0.5, duration=1.0,
                               robot_joint="shoulder_pan_joint", angle=3.0)]
        cell = build_cell(faulty)
        context = cell.diagram.CreateDefaultContext()
        cell.initialize(context)
        before = context.Clone()
        with self.assertRaises(StateLayoutMismatch) as caught:
            cell.continue_from(context, *prefix)
        self.assertIn("speedj_guard", str(caught.exception))
        self.assertEqual(context.get_time(), 0.0)
        now, then = context.get_discrete_state(), before.get_discrete_state()
        for group in range(now.num_groups()):
            np.testing.assert_array_equal(now.get_vector(group).value(),
                                          then.get_vector(group).value())


class TestCampaign(unittest.TestCase):
    def assert_the_worst_case_operator_came(self, name, row):
        """The fault's worst-case hand set off while it was active and got
        to the robot (within 5 cm of it), so a "safe" could have been
        otherwise; an unsafe fault says why."""
        self.assertEqual(row["error"], "", name)
        self.assertGreaterEqual(row["intrusion_time"], row["injected"], name)
        self.assertLess(row["intrusion_time"],
                        row["injected"] + row["duration"], name)
        self.assertLess(row["summary"]["min_clearance"], 0.05, name)
        self.assertEqual(row["safe"], row["unsafe_because"] == "", name)

    def assert_every_fault_measured(self, rows):
        self.assertEqual(len(rows), 17)
        for name, row in rows.items():
            self.assert_the_worst_case_operator_came(name, row)
        # A slave clock ahead: its frames are younger than its latency
        # allows, so not used.
        self.assertEqual(rows["clock_skew (slave)"]["detected_by"],
                         "fusion (clock ahead)")
        # The commands stop: the station's watchdog notices in 50 ms.
        for name in ("controller_overrun (both)", "command_loss (both)"):
            self.assertEqual(rows[name]["detected_by"],
                             "station (speedj watchdog)", name)
        # The tool turned onto the wrist singularity: the controller stops
        # the turn short of it (tests/unit/test_controller.py measures how far).
        row = rows["wrist_singularity (both)"]
        self.assertEqual(row["detected_by"], "controller (wrist_singularity)")
        self.assertTrue(row["recovered"])

    @unittest.skipUnless(LONG, LONG_ONLY)
    def test_every_fault_under_speed_and_separation_monitoring(self):
        # In the layout where the SSM robot works (in ssm.yaml the
        # operator's hands keep it stopped); from 2 s, its first motion
        # then (the default 15 s would cost a minute of suite).
        rows = campaign("ssm-spaced.yaml", "--time", "2")
        self.assert_every_fault_measured(rows)
        for name, row in rows.items():
            # The hand got to the gripper, a stopped one: SSM holds S >=
            # S_p through every fault.
            self.assertTrue(row["safe"], name)
            self.assertEqual(row["ssm_violations"]["count"], 0, name)
            self.assertEqual(row["contacts_while_moving"]["count"], 0, name)
            self.assertEqual(row["contacts_above_limits"]["count"], 0, name)

    def test_the_blind_and_the_silent_cell_stop_in_time(self):
        # The default tier's campaign: three of the faults, each against
        # what the full table asks of it, injected when the robot first
        # moves after 4 s (the full campaign's 15 s costs this test three
        # times as long in fault-free prefixes).
        rows = campaign("responsive.yaml", "--fault", "blackout",
                        "--fault", "command_loss", "--fault", "nan_joints",
                        "--time", "4")
        self.assertEqual(set(rows), {"blackout (both)", "command_loss (both)",
                                     "nan_joints (master)"})
        for name, row in rows.items():
            self.assert_the_worst_case_operator_came(name, row)
        # Blind or silent, the arm stops before the hand gets to it: safe
        # though the true body breaks S_p (the paper's law does not keep
        # it).
        for name in ("blackout (both)", "command_loss (both)"):
            row = rows[name]
            self.assertTrue(row["safe"], name)
            self.assertEqual(row["contacts_while_moving"]["count"], 0, name)
            self.assertLess(row["standstill_after"],
                            row["intrusion_time"] - row["injected"] + 0.1)
        # One sensor loses the hand: the other still sees it, the paper's
        # law drives on, and the hand meets the moving gripper. Unsafe,
        # and said so (the contact itself within Annex A's limits).
        row = rows["nan_joints (master)"]
        self.assertFalse(row["safe"])
        self.assertIn("S_p broken by the true body", row["unsafe_because"])
        self.assertGreaterEqual(row["contacts_while_moving"]["count"], 1)
        self.assertGreater(row["true_ssm_violations"]["count"], 0)
        blind = rows["blackout (both)"]
        self.assertEqual(blind["reaction"], "skeleton_invalid")
        self.assertLess(blind["standstill_after"], 0.5)
        self.assertTrue(blind["recovered"])
        row = rows["command_loss (both)"]
        self.assertEqual(row["detected_by"], "station (speedj watchdog)")
        self.assertLess(row["standstill_after"], 0.25)
        self.assertEqual(rows["nan_joints (master)"]["detected_by"],
                         "fusion (non-finite joints rejected)")

    @unittest.skipUnless(LONG, LONG_ONLY)
    def test_every_fault_measured_in_one_table(self):
        rows = campaign("responsive.yaml")
        self.assert_every_fault_measured(rows)
        # A joint near its limit: the station stops the arm before it.
        row = rows["joint_limit (both)"]
        self.assertEqual(row["detected_by"], "station (joint limit)")
        self.assertEqual(row["reaction"], "joint limit stop")
        self.assertTrue(row["recovered"])
        # The faults the fusion absorbs leave the paper's law driving on:
        # the hand meets the moving gripper, and the fault is unsafe, each
        # contact within Annex A's limits.
        for name in ("sensor_dead (master)", "sensor_dead (slave)",
                     "frame_burst (master)", "nan_joints (master)",
                     "infinite_joints (master)", "outlier_joint (master)",
                     "extrinsic_drift (master)", "clock_skew (slave)",
                     "body_swap (master)"):
            row = rows[name]
            self.assertFalse(row["safe"], name)
            self.assertIn("the arm moving when the body got to it",
                          row["unsafe_because"], name)
        for name, row in rows.items():
            self.assertEqual(row["contacts_above_limits"]["count"], 0, name)
        # Both sensors blind: the controller fails closed and the arm is
        # at a standstill (its measured joint speeds) within 0.5 s.
        blind = rows["blackout (both)"]
        self.assertEqual(blind["reaction"], "skeleton_invalid")
        self.assertLess(blind["standstill_after"], 0.5)
        self.assertTrue(blind["recovered"])
        # One sensor lost: the fusion goes on with the other. Its last
        # frame, predicted ever further, first disagrees with the other
        # sensor's beyond the outlier gate; at max_age it is dropped.
        self.assertIn(rows["sensor_dead (master)"]["detected_by"],
                      ("fusion (1 sensor)",
                       "fusion (outlier joints rejected)"))
        self.assertEqual(rows["frozen_frames (master)"]["detected_by"],
                         "fusion (1 sensor)")
        self.assertEqual(rows["outlier_joint (master)"]["detected_by"],
                         "fusion (outlier joints rejected)")
        self.assertEqual(rows["nan_joints (master)"]["detected_by"],
                         "fusion (non-finite joints rejected)")
        # The commands stop (a stalled controller, a lost link): the
        # station's watchdog stops the arm within 50 ms + the ramp.
        for name in ("controller_overrun (both)", "command_loss (both)"):
            row = rows[name]
            self.assertEqual(row["reaction"], "speedj watchdog")
            self.assertLess(row["standstill_after"], 0.25)
            self.assertTrue(row["recovered"])
        # The rest of the sensor faults, each by the detector that sees it
        # (a lost stream's ageing frame disagrees with the live one before
        # it is dropped; a lying sensor disagrees with the other one).
        for name, detectors in (
                ("sensor_dead (slave)", ("fusion (1 sensor)",
                                         "fusion (outlier joints rejected)")),
                ("frame_burst (master)", ("fusion (1 sensor)",
                                          "fusion (outlier joints rejected)")),
                ("infinite_joints (master)",
                 ("fusion (non-finite joints rejected)",)),
                ("extrinsic_drift (master)",
                 ("fusion (outlier joints rejected)",)),
                ("body_swap (master)", ("fusion (outlier joints rejected)",)),
                ("operator_leaves (both)", ("fusion (1 sensor)",
                                            "fusion (outlier joints rejected)"
                                            ))):
            self.assertIn(rows[name]["detected_by"], detectors, name)
        # A 0.5 s latency spike: the skeleton goes stale, the controller
        # fails closed and the arm stands still within 0.2 s.
        spike = rows["latency_spike (both)"]
        self.assertEqual(spike["reaction"], "skeleton_invalid")
        self.assertLess(spike["standstill_after"], 0.2)
        self.assertEqual(rows["wrist_singularity (both)"]["reaction"],
                         "wrist_singularity")


if __name__ == "__main__":
    unittest.main()
