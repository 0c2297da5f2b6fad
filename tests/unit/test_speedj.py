"""The speedj servo in two parts: the ramp in Drake's C++ at the plant's
step, the guards in Python at the command rate."""

import math
import unittest

import numpy as np
from pydrake.systems.analysis import Simulator

from cell.core.rates import CONTROL_PERIOD
from cell.experiments.profiling import SystemProfile, profiled_systems
from cell.robot.kinematics import NUM_JOINTS
from cell.robot.speedj import SpeedjServo, make_ramp_step, synchronized_ramp

Q_START = np.array([2.7, -1.65, 1.0, -0.92, -1.571, -2.0])


def ur_ramp(v, goal, dv_max):
    """UR's synchronized speedj ramp, one step, as plain numpy: the
    leading axis moves by at most dv_max, the others in proportion."""
    dv = goal - v
    lead = np.abs(dv).max()
    return v + (dv * (dv_max / lead) if lead > dv_max else dv)


def simulate_servo(time_step, commands, until, force=None):
    """The servo alone from rest at Q_START; `commands` maps a time to the
    command from then on, streamed with a new stamp every command period.
    Returns (the servo, its context, desired states sampled at every
    plant step as (t, x))."""
    servo = SpeedjServo(time_step, 3.0, Q_START)
    simulator = Simulator(servo)
    context = simulator.get_mutable_context()
    if force is not None:
        servo.GetInputPort("contact_force").FixValue(context, [force])
    samples = []
    t = 0.0
    while t < until - 1e-12:
        for start in sorted(commands):
            if abs(start - t) < 1e-9:
                servo.GetInputPort("qdot_command").FixValue(context,
                                                            commands[start])
        if abs(t / CONTROL_PERIOD - round(t / CONTROL_PERIOD)) < 1e-6:
            servo.GetInputPort("command_stamp").FixValue(context, [t])
        t = round(t + time_step, 9)
        simulator.AdvanceTo(t)
        samples.append((t, servo.GetOutputPort("desired_state").Eval(
            context).copy()))
    return servo, context, samples


class TestRampStep(unittest.TestCase):
    def test_the_cpp_step_is_urs_ramp_bit_for_bit(self):
        # Random states and goals, small and large changes, below and
        # above the force limit: the SymbolicVectorSystem's step equals
        # the plain ramp and its integration exactly (so moving the ramp
        # into C++ changed no figure), and so does the compiled one.
        h, acceleration, limit = 0.008, 6.0, 150.0
        dv_max = acceleration * h
        step = make_ramp_step(h, acceleration, limit)
        context = step.CreateDefaultContext()
        rng = np.random.default_rng(7)
        for k in range(3000):
            scale = rng.choice([1e-3, 0.05, 1.0, 3.0])
            q, v = rng.normal(size=NUM_JOINTS), rng.normal(size=NUM_JOINTS)
            goal = v + scale * rng.normal(size=NUM_JOINTS)
            if k % 5 == 0:
                goal = v.copy()
            force = rng.choice([0.0, 149.0, 151.0, 400.0])
            step.get_input_port().FixValue(
                context, np.concatenate([q, v, goal, [force]]))
            got = step.get_output_port().Eval(context)
            target = np.zeros(NUM_JOINTS) if force > limit else goal
            v_next = ur_ramp(v, target, dv_max)
            np.testing.assert_array_equal(
                got, np.concatenate([q + h * v_next, v_next]))
            np.testing.assert_array_equal(
                synchronized_ramp(v, target, dv_max), v_next)


    def test_the_reference_waits_within_max_lead_of_the_measured_joint(
            self):
        # With max_lead, the next reference is the plain step's clipped
        # to the measured joints +- max_lead (bit for bit), and unchanged
        # where it is within them (so the figures of a free arm stay).
        h, acceleration, limit, lead = 0.008, 3.0, 150.0, 0.05
        plain = make_ramp_step(h, acceleration, limit)
        held = make_ramp_step(h, acceleration, limit, max_lead=lead)
        plain_context = plain.CreateDefaultContext()
        held_context = held.CreateDefaultContext()
        rng = np.random.default_rng(11)
        clipped = 0
        for _ in range(2000):
            q, v = rng.normal(size=NUM_JOINTS), rng.normal(size=NUM_JOINTS)
            goal = v + rng.normal(size=NUM_JOINTS)
            measured = q + rng.choice([1e-4, 0.03, 0.2]) * rng.normal(
                size=NUM_JOINTS)
            x = np.concatenate([q, v, goal, [0.0]])
            plain.get_input_port().FixValue(plain_context, x)
            held.get_input_port().FixValue(held_context,
                                           np.concatenate([x, measured]))
            free = plain.get_output_port().Eval(plain_context)
            got = held.get_output_port().Eval(held_context)
            expected = free.copy()
            expected[:NUM_JOINTS] = np.minimum(np.maximum(
                free[:NUM_JOINTS], measured - lead), measured + lead)
            np.testing.assert_array_equal(got, expected)
            inside = np.abs(free[:NUM_JOINTS] - measured) <= lead
            np.testing.assert_array_equal(got[:NUM_JOINTS][inside],
                                          free[:NUM_JOINTS][inside])
            clipped += int(not inside.all())
        self.assertGreater(clipped, 500)
        self.assertLess(clipped, 1900)


class TestGuard(unittest.TestCase):
    def test_a_new_command_moves_the_reference_at_the_next_servo_step(self):
        # The guard decides when the command changes, so the ramp follows
        # a new command from its next step on: the reference velocity
        # one servo step after the command equals UR's ramp applied to
        # the one before.
        h = 0.008
        command = np.array([0.4, -0.2, 0.1, 0.0, 0.3, 0.0])
        _, _, samples = simulate_servo(h, {0.0: np.zeros(NUM_JOINTS),
                                           0.032: command}, 0.064)
        by_time = dict((round(t, 6), x) for t, x in samples)
        before, after = by_time[0.032], by_time[0.04]
        np.testing.assert_array_equal(before[NUM_JOINTS:], 0.0)
        np.testing.assert_allclose(
            after[NUM_JOINTS:], ur_ramp(before[NUM_JOINTS:], command,
                                        3.0 * h), rtol=0, atol=1e-15)
        self.assertGreater(after[NUM_JOINTS], 0.0)

    def test_a_non_finite_command_holds_the_arm_and_is_counted(self):
        # A NaN from t = 0: the reference stays at rest at Q_START and
        # each command period counts one rejection; a finite command then
        # moves it. contact_force is left unconnected (it is optional).
        nan = np.array([0.1, math.nan, 0, 0, 0, 0])
        servo, context, samples = simulate_servo(
            0.008, {0.0: nan, 0.096: np.full(NUM_JOINTS, 0.2)}, 0.2)
        held = [x for t, x in samples if t <= 0.096 + 1e-9]
        for x in held:
            np.testing.assert_array_equal(x[:NUM_JOINTS], Q_START)
            np.testing.assert_array_equal(x[NUM_JOINTS:], 0.0)
        # Updates at 8, 24, ..., 88 ms (one servo step before each command
        # instant) saw the NaN: six rejections.
        self.assertEqual(servo.GetOutputPort("rejected_commands").Eval(
            context)[0], 6)
        self.assertGreater(samples[-1][1][NUM_JOINTS], 0.1)

    def test_the_guards_python_runs_at_the_command_rate(self):
        # One second of commands swinging between +-0.3 rad/s every 16 ms:
        # at a 2 ms plant step (an e-Series) the reference moves at every
        # step, and the
        # guard's Python runs no more often than at an 8 ms step: its
        # update, its decision and the force pass-through once per
        # command period each.
        calls = {}
        for h in (0.002, 0.008):
            profile = SystemProfile()
            with profiled_systems(profile):
                commands = {round(k * CONTROL_PERIOD, 9):
                            np.full(NUM_JOINTS, 0.3 * (-1) ** k)
                            for k in range(63)}
                _, _, samples = simulate_servo(h, commands, 1.0, force=0.0)
            calls[h] = profile.calls["SpeedjGuard"]
            if h == 0.002:
                moving = sum(not np.array_equal(a[NUM_JOINTS:],
                                                b[NUM_JOINTS:])
                             for (_, a), (_, b) in zip(samples, samples[1:]))
                self.assertEqual(moving, len(samples) - 1)
        print(f"\n  speedj guard calls in 1 s: {calls[0.002]} at 2 ms, "
              f"{calls[0.008]} at 8 ms")
        self.assertLessEqual(calls[0.002], 3 * 63 + 3)
        self.assertLessEqual(calls[0.002], calls[0.008] + 3)


if __name__ == "__main__":
    unittest.main()
