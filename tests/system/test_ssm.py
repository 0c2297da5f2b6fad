"""The whole cell under speed and separation monitoring, with the Kinects'
published joint offsets (the default sensor model) and operators who reach
into the robot's path at up to 2.0 m/s: no S_p violation and no contact
while the arm moves (measured: true capsule clearance and the arm's
measured joint velocity), over 20 seeds each, in the layout where the
robot works (diagrams/ssm-spaced.yaml; in the paper's, ssm.yaml, the
operator's hands keep it stopped, docs/safety.md); the paper mode on the same
operator counts its contacts, and that count is checked against
independent geometry."""

from pathlib import Path
import unittest

import numpy as np

from cell.assembly.scenario import load_scenario
from cell.assembly.simulation import simulate
from cell.control.body_bounds import joint_bounds
from cell.control.safety import BODY_REGIONS, LIMITING_CLASSES
from cell.core.faults import Fault
from cell.core.skeleton import UPPER_BODY, UPPER_BODY_INDICES, JointType
from cell.experiments.study import load_study
from cell.robot.kinematics import STANDSTILL_SPEED
from cell.task.monitor import COLUMNS
from tests.system.shared_runs import (
    ALL_SEEDS,
    LONG,
    SEEDS,
    run_window,
    seed_share,
    started_cell,
    window,
)

ROOT = Path(__file__).resolve().parents[2]
C = {name: i for i, name in enumerate(COLUMNS)}
# The operator's work area 0.2 m back, as in diagrams/ssm-spaced.yaml.
SPACED = ("model_directives=package://hrc_cell/cell-spaced.dmd.yaml",
          "operator.position=[1.0, 0.0]",
          "operator.work_right=[0.8, 0.12, 0.1]",
          "operator.work_left=[0.8, -0.12, 0.1]")
# An operator there who reaches into the robot's path, under SSM.
INTRUDING = ("safety.mode=ssm", *SPACED,
             "operator.random_intrusions.rate_per_minute=20",
             "operator.random_intrusions.peak_hand_speed=[1.5, 2.0]")


class TestSsmHolds(unittest.TestCase):
    def check(self, path, seconds, overrides):
        closest, moving_share, margins = [], [], []
        for seed in SEEDS:
            summary, data = window(path, seconds, f"seed={seed}",
                                   *overrides)
            self.assertEqual(summary.ssm_violations["count"], 0, seed)
            # Against the true body too, and the controller always knew.
            self.assertEqual(summary.true_ssm_violations["count"], 0, seed)
            self.assertEqual(summary.unknown_while_moving["count"], 0, seed)
            self.assertEqual(summary.contacts_while_moving["count"], 0,
                             seed)
            margins.append(summary.min_true_ssm_margin)
            # Independently of the summary: wherever the true clearance is
            # gone, the measured joint speeds say the arm stands still.
            touching = data[:, C["clearance"]] <= 0
            speeds = data[touching, C["max_joint_speed"]]
            self.assertTrue(np.all(speeds <= 0.01), (seed, speeds.max()
                                                     if len(speeds) else 0))
            closest.append(summary.min_clearance)
            moving_share.append(np.mean(data[:, C["max_joint_speed"]] >
                                        0.01))
        print(f"\n  {path} {' '.join(overrides)}: seeds "
              f"{', '.join(map(str, SEEDS))} of {len(ALL_SEEDS)} x "
              f"{seconds} s, "
              f"0 violations, 0 contacts while moving; closest true "
              f"clearance {min(closest):.3f} m (median "
              f"{np.median(closest):.3f}); least true S - S_p "
              f"{min(margins):.3f} m; arm moving "
              f"{100 * np.mean(moving_share):.0f} % of the time")
        return closest, moving_share

    def test_ssm_scenario(self):
        _, moving = self.check("ssm-spaced.yaml", 6.0, ())
        self.assertGreater(np.mean(moving), 0.4)   # the robot did work

    def test_intruding_operator_at_2_m_per_s(self):
        closest, moving = self.check("intrusions.yaml", 10.0, INTRUDING)
        # The robot worked between the intrusions, and the operator did
        # reach it (touched it, standing still).
        self.assertGreater(np.mean(moving), 0.2)
        self.assertLess(min(closest), 0.02)


class TestTruthBesidePerception(unittest.TestCase):
    def test_bumped_kinects_hide_violations_the_true_body_shows(self):
        # Both Kinects knocked 0.2 m back along their optical axes, their
        # calibration not: they agree with each other, so nothing detects
        # it, and the perceived body lies farther from the robot than the
        # true one. SSM keeps S >= S_p for the body it sees; against the
        # true body S_p is broken while the arm moves, in most seeds (in
        # some no hand comes close to the moving arm in these 10 s).
        faults = [Fault("extrinsic_drift", sensor=sensor, time=1.0,
                        duration=9.0, offset=[0.0, 0.0, -0.2], angle=0.0)
                  for sensor in ("master", "slave")]
        shown = 0
        for seed in (1, 2, 3):
            scenario = load_scenario(
                ROOT / "diagrams" / "intrusions.yaml",
                [*INTRUDING, f"seed={seed}"])
            scenario.faults = faults
            run = simulate(scenario, duration=10.0)
            summary = run.summary
            print(f"\n  seed {seed}, both Kinects 0.2 m back: perceived "
                  f"{summary.ssm_violations}, true "
                  f"{summary.true_ssm_violations}, least true S - S_p "
                  f"{summary.min_true_ssm_margin:.3f} m")
            self.assertEqual(summary.ssm_violations["count"], 0)
            if summary.true_ssm_violations["count"] == 0:
                continue
            shown += 1
            self.assertLess(summary.min_true_ssm_margin, 0.0)
            # The arm did move while the true body broke S_p (measured
            # joint speeds of the records, not the summary's flag).
            data = run.cell.monitor.log(run.context).array()
            broken = data[:, C["true_ssm_margin"]] < 0
            self.assertGreater(data[broken, C["max_joint_speed"]].max(),
                               0.05)
        self.assertGreaterEqual(shown, 2)


class TestGuessedIsNotSeen(unittest.TestCase):
    def test_the_hidden_spine_base_lies_within_its_bones_bound(self):
        # The forearms hide the operator's spine base from both Kinects:
        # they only infer it, all the time. The safety layer places it by
        # its bone (within about 0.35 m of the spine mid, not 20 m, 10 s
        # at the hand speed, around the guess), and the true spine base
        # lies within that at every sample; the tracked right hand keeps
        # a Z_d of centimetres.
        scenario, cell, simulator, context = started_cell("responsive.yaml")
        motion = cell.diagram.GetSubsystemByName("human_motion")
        config = scenario.safety
        base = UPPER_BODY.index(JointType.SpineBase)
        hand = UPPER_BODY.index(JointType.HandRight)
        bases, hands, untracked = [], [], []
        for t in np.arange(1.0, 15.0, 0.1):
            simulator.AdvanceTo(t)
            human = motion.GetOutputPort("human").Eval(
                motion.GetMyContextFromRoot(context))
            truth = cell.operator.GetOutputPort("skeleton").Eval(
                cell.operator.GetMyContextFromRoot(context)).positions
            centres, z = joint_bounds(human, config)
            error = np.linalg.norm(centres[base] -
                                   truth[UPPER_BODY_INDICES[base]])
            bases.append((error, z[base]))
            hands.append(z[hand])
            untracked.append(human.untracked[base])
        bases = np.array(bases)
        print(f"\n  spine base: error {bases[:, 0].max():.3f} m at most, "
              f"Z_d {bases[:, 1].min():.3f}-{bases[:, 1].max():.3f} m; "
              f"right hand Z_d at most {max(hands):.3f} m")
        self.assertTrue(np.all(np.isinf(untracked)))
        self.assertTrue(np.all(bases[:, 0] < bases[:, 1]))
        self.assertTrue(np.all((bases[:, 1] > 0.3) & (bases[:, 1] < 0.5)))
        self.assertLess(max(hands), 0.2)


def _shield_overrides():
    """The paper's cell under the shield: the study's pfl cell's overrides
    (test_study checks that they give diagrams/pfl.yaml's settings)."""
    study = load_study(ROOT / "studies" / "paper.yaml")
    mode = next(a for a in study.study.grid if a.field == "safety.mode")
    return ("safety.mode=pfl", *mode.implies["pfl"])


PFL = _shield_overrides()


class TestPowerAndForceLimitingCell(unittest.TestCase):
    def test_hands_driven_into_the_arm_meet_it_within_annex_a(self):
        # intrusions.yaml drives a hand at the moving robot at up to
        # 2.0 m/s. Under pfl the arm keeps working where ssm stands
        # still, and every contact it drove stays within Annex A's limits
        # (judged from the true bodies, cell/task/contacts.py), none with
        # the head. What slows it is not the hands driven at it, whose
        # contact is permitted at their transient speed, but the head's
        # S_p (contact with the head is never permitted) and the torso,
        # which could be pinned against the table.
        summary, data = window("intrusions.yaml", 20.0, *PFL)
        ssm, _ = window("intrusions.yaml", 20.0, "safety.mode=ssm",
                        "safety.speed_policy=measured",
                        "robot.speedj_acceleration=12",
                        "safety.stop_delay=0.028")
        driven = [c for c in summary.contacts if c["robot_driven"]]
        print(f"\n  pfl, intrusions.yaml 20 s: arm moving "
              f"{summary.moving_share:.0%} (ssm {ssm.moving_share:.0%}), "
              f"{len(driven)} contacts driven: " + ", ".join(
                  f"{c['region']} {c['peak_relative_speed']:.2f} m/s "
                  f"(limit {c['speed_limit']:.2f})" for c in driven))
        self.assertEqual(summary.contacts_above_limits["count"], 0)
        self.assertEqual(summary.head_contacts["count"], 0)
        self.assertGreater(len(summary.contacts), 0)     # the hand came
        self.assertGreater(summary.moving_share, 0.5)
        self.assertGreater(summary.moving_share, ssm.moving_share + 0.3)
        limited = data[:, C["speed_scale"]] < 0.999
        body = data[limited, C["limiting_body"]]
        head = body == BODY_REGIONS.index("head")
        hands = np.isin(body, [BODY_REGIONS.index("hand_left"),
                               BODY_REGIONS.index("hand_right")])
        pinned = data[limited, C["limiting_class"]] == \
            LIMITING_CLASSES.index("clamping")
        print(f"  slowed {np.mean(limited):.0%} of the time: by the head "
              f"{np.mean(head):.0%}, by a part that could be pinned "
              f"{np.mean(pinned):.0%}, by a hand {np.mean(hands):.0%}")
        self.assertGreater(np.mean(head), 0.2)
        self.assertLess(np.mean(hands), 0.1)


# The operator bends over the stations at 17 s, while the robot carries
# a cube along the row (cell/human/operator.py, head_in), for 3 s.
HEAD_IN = ("operator.intrusions=[{kind: head_in, time: 17.0, hold: 3.0, "
           "hand: right, peak_hand_speed: 1.5}]")
HEAD_SEEDS = range(1, 21) if LONG else range(1, 2)


class TestTheHeadUnderTheShield(unittest.TestCase):
    def head_touches(self, data):
        """(the least true clearance where the head is the closest part,
        the arm's fastest joint [rad/s] while it touches the head)."""
        head = data[:, C["clearance_body"]] == BODY_REGIONS.index("head")
        touching = head & (data[:, C["clearance"]] <= 0.0)
        least = data[head, C["clearance"]].min() if head.any() else np.inf
        speed = data[touching, C["max_joint_speed"]].max() \
            if touching.any() else 0.0
        return least, speed

    def test_a_head_bent_over_the_row_never_meets_a_moving_arm(self):
        # Could be otherwise: under the paper's law the arm is still
        # moving when the head reaches it.
        _, paper = window("responsive.yaml", 22.0, HEAD_IN)
        least, speed = self.head_touches(paper)
        print(f"\n  head_in, paper mode: head clearance {least:.3f} m, "
              f"the arm at {speed:.3f} rad/s while touching it")
        self.assertLess(least, 0.0)
        self.assertGreater(speed, STANDSTILL_SPEED)
        for seed in HEAD_SEEDS:
            with self.subTest(seed=seed):
                summary, data = window("responsive.yaml", 22.0, HEAD_IN,
                                       *PFL, f"seed={seed}")
                least, speed = self.head_touches(data)
                print(f"  head_in, pfl, seed {seed}: head clearance "
                      f"{least:.3f} m, the arm at {speed:.4f} rad/s while "
                      f"touching it, {summary.head_contacts['count']} head "
                      f"contacts, arm moving {summary.moving_share:.0%}")
                # The head reached the arm's capsules, and the arm stood
                # still whenever it touched them.
                self.assertLess(least, 0.0)
                self.assertLessEqual(speed, STANDSTILL_SPEED)
                self.assertEqual(summary.head_contacts["count"], 0)
                self.assertGreater(summary.moving_share, 0.5)


# The right hand rests on station A's plate, where the robot is about to
# put cube a down (it descends there from 20 s), with the paper's evasion
# off (v_max and rho_min all but zero), so that only the shield can keep
# the gripper off the hand.
HAND_ON_A = ("operator.intrusions=[{kind: hand_rest, time: 17.0, hold: "
             "12.0, hand: right, peak_hand_speed: 1.0, station: A}]",
             "avoidance.v_max=0.001", "avoidance.rho_min=0.001")


class TestAHandOnTheStation(unittest.TestCase):
    def test_the_gripper_does_not_come_down_onto_a_resting_hand(self):
        # Could be otherwise: under the paper's law the finger comes down
        # onto the hand, a contact the robot drove.
        unshielded, paper = window("responsive.yaml", 22.0, *HAND_ON_A)
        hand = BODY_REGIONS.index("hand_right")
        driven = [c for c in unshielded.contacts if c["robot_driven"]]
        print(f"\n  hand on A, paper law without evasion: least clearance "
              f"{paper[:, C['clearance']].min():.3f} m, {len(driven)} "
              f"contact(s) driven")
        self.assertTrue(any(c["body_capsule"] == "hand_right"
                            for c in driven))
        summary, data = window("responsive.yaml", 22.0, *HAND_ON_A, *PFL)
        near = data[:, C["clearance_body"]] == hand
        print(f"  under the shield: least hand clearance "
              f"{data[near, C['clearance']].min():.3f} m, "
              f"{summary.contacts_above_limits['count']} beyond Annex A, "
              f"arm moving {summary.moving_share:.0%}")
        # Held off (by the head's S_p: reaching A brings the head over the
        # wrists), not merely elsewhere: the arm kept working.
        self.assertEqual([c for c in summary.contacts if c["robot_driven"]],
                         [])
        self.assertGreater(data[near, C["clearance"]].min(), 0.0)
        self.assertGreater(summary.moving_share, 0.3)


class TestPaperModeCountsContacts(unittest.TestCase):
    def test_hand_driven_into_the_moving_robot_is_a_contact(self):
        summary, data = window("intrusions.yaml", 16.0)
        print(f"\n  paper mode, intrusions.yaml 16 s: "
              f"{summary.contacts_while_moving} contacts while moving, "
              f"{summary.ssm_violations} S_p violations, min clearance "
              f"{summary.min_clearance:.3f} m, contacts {summary.contacts}")
        self.assertGreaterEqual(summary.contacts_while_moving["count"], 1)
        self.assertGreater(summary.ssm_violations["count"], 0)
        # Check the first contact with independent geometry and motion:
        # simulate to it, sample the capsule surfaces, and difference the
        # plant's joint positions over one control period.
        contact = summary.contacts[0]
        scenario, cell, simulator, context = started_cell("intrusions.yaml")
        q_port = cell.station.GetOutputPort("q")
        station_context = cell.station.GetMyContextFromRoot(context)
        simulator.AdvanceTo(contact["time"] - 0.016)
        q_before = q_port.Eval(station_context).copy()
        simulator.AdvanceTo(contact["time"])
        q_now = q_port.Eval(station_context).copy()
        self.assertGreater(np.max(np.abs(q_now - q_before)) / 0.016, 0.01)
        body = cell.operator.GetOutputPort("body").Eval(
            cell.operator.GetMyContextFromRoot(context))
        robot = cell.station.GetOutputPort("robot_geometry").Eval(
            station_context)
        s = np.linspace(0, 1, 201)[:, None]
        gap = np.inf
        for a, b, r in zip(body.starts, body.ends, body.radii):
            pa = a + s * (b - a)
            for c, d, q in zip(robot.starts, robot.ends, robot.radii):
                pc = c + s * (d - c)
                distance = np.linalg.norm(pa[:, None] - pc[None], axis=2)
                gap = min(gap, distance.min() - r - q)
        self.assertLessEqual(gap, 0.002)
        self.assertGreater(contact["peak_relative_speed"], 0.0)
        self.assertIn("speed_limit", contact)
        self.assertTrue(contact["robot_driven"])


class TestSeedShares(unittest.TestCase):
    def test_the_shares_cover_every_seed_once(self):
        for shares in (1, 2, 3):
            dealt = [seed for share in range(shares) for seed in
                     ALL_SEEDS[seed_share(f"{share}/{shares}")[0]::shares]]
            self.assertEqual(sorted(dealt), list(ALL_SEEDS))
        for bad in ("2/2", "-1/2", "1", "a/b", "0/0"):
            with self.assertRaises(ValueError) as caught:
                seed_share(bad)
            self.assertIn("HRC_CELL_SEED_SHARE", str(caught.exception))


class TestSsmDeterminism(unittest.TestCase):
    def test_same_seed_same_records(self):
        # A run of its own against the sweep's shared run of the same seed.
        seed = f"seed={SEEDS[0]}"
        a = run_window("ssm-spaced.yaml", 6.0, seed)[1]
        b = window("ssm-spaced.yaml", 6.0, seed)[1]
        np.testing.assert_array_equal(a, b)


if __name__ == "__main__":
    unittest.main()
