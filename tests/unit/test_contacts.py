"""ISO/TS 15066 Annex A as the contacts are judged: the robot's effective
mass against M/2 + m_L added up from the model files by hand, every body
region's limits against the standard's table and the published speeds,
the head never permitted, and whole contacts built by geometry (a hand
pinned under the descending gripper on the table, the same hand in the
air, an arm that speeds up while in contact)."""

import math
from pathlib import Path
import unittest
import xml.etree.ElementTree as ElementTree

import numpy as np
from pydrake.math import RigidTransform

from cell.control.contact_limits import CAPSULE_REGIONS, judge_contact
from cell.control.safety import BODY_REGIONS, SafetyConfig
from cell.core.geometry import capsule_witness
from cell.core.skeleton import BODY_CAPSULES, Capsules
from cell.robot.kinematics import ArmKinematics, solve_tcp_ik
from cell.robot.models import DEFAULT_DIRECTIVES
from cell.robot.rtde_station import cell_geometry
from cell.robot.ur3_station import make_control_plant
from cell.task.contacts import ContactModel, contact_counts, judge_contacts
from cell.task.monitor import COLUMNS
from cell.task.sequencer import ROBOT_OPERATIONS, tool_down

ROOT = Path(__file__).resolve().parents[2]
C = {name: i for i, name in enumerate(COLUMNS)}
PERIOD = 0.016

# ISO/TS 15066 Table A.2 / A.3 as the public reproductions give them:
# region -> (quasi-static F [N], lowest pressure [N/cm^2], k [N/mm],
# m_H [kg]).
TABLE = {
    "chest": (140, 120, 25, 40), "abdomen": (110, 140, 10, 40),
    "upper arm and elbow": (150, 190, 30, 3),
    "lower arm and wrist": (160, 180, 40, 2),
    "hand and fingers": (140, 190, 75, 0.6),
}


def model_masses():
    """(UR3 moving links, gripper) [kg] read from the model files, without
    Drake: every UR3 link but the base, which is welded to the table."""
    urdf = ElementTree.parse(ROOT / "models" / "ur3.urdf").getroot()
    links = sum(float(link.find("inertial/mass").get("value"))
                for link in urdf.iter("link")
                if link.find("inertial") is not None and
                link.get("name") != "base_link")
    gripper_urdf = ElementTree.parse(
        ROOT / "models" / "robotiq_2f85.urdf").getroot()
    gripper = sum(float(m.get("value")) for m in gripper_urdf.iter("mass"))
    return links, gripper


def contact_model(mass_model="ts"):
    plant = make_control_plant(DEFAULT_DIRECTIVES)
    capsules, boxes = cell_geometry(DEFAULT_DIRECTIVES)
    safety = SafetyConfig(robot_mass_model=mass_model)
    kinematics = ArmKinematics(plant, capsules=capsules)
    arm, tool = kinematics.moving_masses()
    return ContactModel(kinematics, boxes, safety.robot_mass_model, arm,
                        tool, safety.part_mass, tuple(safety.joint_armature))


def hand(height, x=0.30, y=0.0):
    """The right hand lying along x at `height` of its axis above the table
    (z = 0), every other body capsule far away."""
    starts, ends, radii, names = [], [], [], []
    for name, _, _, radius in BODY_CAPSULES:
        if name == "hand_right":
            starts.append([x - 0.09, y, height])
            ends.append([x + 0.09, y, height])
        else:
            starts.append([2.0, 2.0, 1.0])
            ends.append([2.0, 2.0, 1.2])
        radii.append(radius)
        names.append(name)
    return Capsules(np.array(starts), np.array(ends), np.array(radii),
                    tuple(names))


def records(model, body, tcp_heights, operation="place_a_A"):
    """Record rows of the gripper, tool down above (0.30, 0), at the TCP
    heights given per control period, with joint velocities by finite
    difference and the true clearance to `body` (Capsules, or a list of
    them, one per period) by geometry."""
    bodies = body if isinstance(body, list) else [body] * len(tcp_heights)
    kinematics = model.kinematics
    qs, q = [], None
    for z in tcp_heights:
        q = solve_tcp_ik(kinematics, RigidTransform(tool_down(), [0.30, 0.0,
                                                                  z]), q)
        qs.append(q)
    qs = np.array(qs)
    qdots = np.gradient(qs, PERIOD, axis=0)
    rows = np.zeros((len(qs), len(COLUMNS)))
    radii = kinematics.capsule_radii
    for k, (q, qdot) in enumerate(zip(qs, qdots)):
        ends = kinematics.evaluate(q).capsule_ends
        robot = Capsules(ends[:, 0], ends[:, 1], radii)
        clearance, (i, j), t, normal = capsule_witness(bodies[k], robot)
        row = rows[k]
        row[C["time"]] = k * PERIOD
        row[C["robot_operation"]] = ROBOT_OPERATIONS.index(operation)
        row[C["clearance"]] = clearance
        row[C["clearance_body"]] = i
        row[C["clearance_robot"]] = j
        row[C["clearance_param"]] = t
        row[C["clearance_nx"]:C["clearance_nz"] + 1] = normal
        row[C["q0"]:C["q5"] + 1] = q
        row[C["qd0"]:C["qd5"] + 1] = qdot
        row[C["max_joint_speed"]] = np.max(np.abs(qdot))
    return rows


class TestRobotMass(unittest.TestCase):
    def test_ts_mass_is_half_the_links_plus_the_payload(self):
        links, gripper = model_masses()
        self.assertAlmostEqual(links, 8.63, places=6)
        model = contact_model("ts")
        row = np.zeros(len(COLUMNS))
        row[C["robot_operation"]] = ROBOT_OPERATIONS.index("pick_a")
        self.assertAlmostEqual(model.robot_mass(row), links / 2 + gripper)
        row[C["robot_operation"]] = ROBOT_OPERATIONS.index("place_a_A")
        self.assertAlmostEqual(model.robot_mass(row),
                               links / 2 + gripper + 0.1)

    def test_reflected_mass_grows_with_the_rotor_inertia(self):
        # Along the TCP's vertical, the links alone give the plant's mass
        # matrix ...
        # ... the armature raises it.
        model = contact_model("reflected")
        kinematics = model.kinematics
        q = solve_tcp_ik(kinematics, RigidTransform(tool_down(),
                                                    [0.30, 0.0, 0.2]))
        gripper = [k for k, c in enumerate(kinematics.capsules)
                   if c.model == "gripper"][0]
        bare = kinematics.effective_mass(q, gripper, 0.5, [0, 0, -1])
        row = np.zeros(len(COLUMNS))
        row[C["robot_operation"]] = ROBOT_OPERATIONS.index("pick_a")
        row[C["q0"]:C["q5"] + 1] = q
        row[C["clearance_robot"]] = gripper
        row[C["clearance_param"]] = 0.5
        row[C["clearance_nz"]] = -1.0
        reflected = model.robot_mass(row)
        # 0.1 kg m^2 on each joint, felt through lever arms of a few
        # decimetres, adds kilograms; the TS model stays above both.
        self.assertGreater(reflected, bare + 0.5)
        self.assertLess(reflected, contact_model("ts").robot_mass(row))


class TestAnnexA(unittest.TestCase):
    def test_every_region_against_the_table(self):
        mass = 5.0
        for capsule, regions in CAPSULE_REGIONS.items():
            for region in regions:
                if region.name not in TABLE:
                    continue
                F, p, k, m_H = TABLE[region.name]
                mu = 1 / (1 / m_H + 1 / mass)
                for cls, factor in (("transient", 2), ("clamping", 1)):
                    v = judge_contact(capsule, cls, mass, 0.0, 0.0, 0.0,
                                      0.04, 0.01)
                    if v.region != region.name:
                        continue
                    self.assertAlmostEqual(v.force_limit, factor * F)
                    self.assertAlmostEqual(v.pressure_limit, factor * p)
                    self.assertAlmostEqual(
                        v.speed_limit, factor * F / math.sqrt(mu * k * 1e3))
        # Each region is judged somewhere.
        judged = {judge_contact(c, "transient", mass, 0.0, 0.0, 0.0, 0.04,
                                0.01).region for c in CAPSULE_REGIONS}
        self.assertLessEqual({"chest", "upper arm and elbow",
                              "lower arm and wrist", "hand and fingers"},
                             judged)

    def test_published_speeds_for_a_ur3_with_a_tool(self):
        # The speeds published for m_R = 5.3 kg, unconstrained: hand 1.35
        # m/s, lower arm 1.34, upper arm 1.25, chest 0.83 (rounded from
        # their own parameters: within 4 %).
        for capsule, published in (("hand_right", 1.35),
                                   ("forearm_left", 1.34),
                                   ("upper_arm_right", 1.25),
                                   ("torso", 0.83)):
            v = judge_contact(capsule, "transient", 5.3, 0.0, 0.0, 0.0,
                              0.04, 0.01)
            self.assertAlmostEqual(v.speed_limit, published,
                                   delta=0.04 * published, msg=capsule)

    def test_force_and_pressure_of_a_pinned_hand(self):
        # 1.5 mm into a pinned hand (k = 75 N/mm) at 0.01 m/s: 112.5 N
        # over a disc of 2 pi x r_b r_r / (r_b + r_r) at that depth; 2 mm
        # make 150 N, beyond the 140 N of a clamping contact.
        v = judge_contact("hand_right", "clamping", 5.0, 0.01, 0.01, 0.0015,
                          0.045, 0.011)
        self.assertAlmostEqual(v.force, 112.5)
        area = 2 * math.pi * 0.0015 * 0.045 * 0.011 / 0.056 * 1e4
        self.assertAlmostEqual(v.pressure, 112.5 / area)
        self.assertTrue(v.within_limits)
        deeper = judge_contact("hand_right", "clamping", 5.0, 0.01, 0.01,
                               0.002, 0.045, 0.011)
        self.assertAlmostEqual(deeper.force, 150.0)
        self.assertFalse(deeper.within_limits)

    def test_a_free_hand_is_judged_at_the_robots_speed(self):
        # A.3.2's transient contact: the peak force v sqrt(mu k) of the
        # robot's speed v, whatever the depth the non-recoiling simulated
        # hand lets it travel; within exactly up to the permissible speed.
        mu = 1 / (1 / 0.6 + 1 / 5.0)
        limit = 280 / math.sqrt(mu * 75e3)
        for speed, within in ((0.99 * limit, True), (1.01 * limit, False)):
            v = judge_contact("hand_right", "transient", 5.0, speed, speed,
                              0.01, 0.045, 0.011)
            self.assertAlmostEqual(v.speed_limit, limit)
            self.assertAlmostEqual(v.force, speed * math.sqrt(mu * 75e3))
            self.assertAlmostEqual(v.energy, 0.5 * mu * speed ** 2)
            self.assertEqual(v.within_limits, within)
        # A hand swung at 2 m/s into an arm moving 0.1 m/s toward it: the
        # robot's part is within, the relative speed is not, and is kept.
        swung = judge_contact("hand_right", "transient", 5.0, 0.1, 2.1,
                              0.004, 0.045, 0.011)
        self.assertTrue(swung.within_limits)
        self.assertFalse(swung.relative_within_limits)
        self.assertEqual(swung.peak_relative_speed, 2.1)

    def test_the_head_is_never_within_limits(self):
        v = judge_contact("head", "transient", 5.0, 0.001, 0.001, 0.0, 0.1,
                          0.04)
        self.assertEqual(v.speed_limit, 0.0)
        self.assertFalse(v.within_limits)
        contacts = [{"robot_driven": True, "within_limits": False,
                     "relative_within_limits": False,
                     "body_capsule": "head"},
                    {"robot_driven": False, "within_limits": None,
                     "relative_within_limits": None,
                     "body_capsule": "head"}]
        self.assertEqual(contact_counts(contacts),
                         {"contacts_above_limits": {"count": 1},
                          "relative_speed_above_limits": {"count": 1},
                          "head_contacts": {"count": 1}})


class TestWholeContacts(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.model = contact_model("ts")

    def descend(self, hand_height, start, stop, steps):
        body = hand(hand_height)
        rows = records(self.model, body, np.linspace(start, stop, steps))
        return judge_contacts(rows, self.model), rows

    def test_a_hand_pinned_on_the_table_is_clamping(self):
        # The hand's axis at its radius: it lies on the table top. The
        # fingers (0.011 m) come down onto its top.
        radius = dict((c[0], c[3]) for c in BODY_CAPSULES)["hand_right"]
        contacts, rows = self.descend(radius, 0.16, 0.08, 41)
        self.assertEqual(len(contacts), 1, contacts)
        contact = contacts[0]
        self.assertEqual(contact["class"], "clamping")
        self.assertEqual(contact["region"], "hand and fingers")
        self.assertTrue(contact["robot_driven"])
        self.assertEqual(contact["force_limit"], 140.0)
        self.assertAlmostEqual(contact["penetration"],
                               -rows[:, C["clearance"]].min())
        # The hand stands still: all of the overlap is the robot's doing.
        self.assertAlmostEqual(contact["pressed"], contact["penetration"],
                               delta=0.1 * contact["penetration"])
        self.assertAlmostEqual(contact["force"], 75e3 * contact["pressed"])

    def test_the_same_hand_in_the_air_is_transient(self):
        radius = dict((c[0], c[3]) for c in BODY_CAPSULES)["hand_right"]
        contacts, _ = self.descend(radius + 0.10, 0.26, 0.18, 41)
        self.assertEqual(len(contacts), 1, contacts)
        self.assertEqual(contacts[0]["class"], "transient")
        self.assertEqual(contacts[0]["force_limit"], 280.0)

    def test_a_hand_passing_under_the_fingers_is_not_pinned(self):
        # The hand sweeps along y at 0.68 m/s, 3 cm above the table, under
        # the fingertips of a gripper that creeps down at 6 mm/s. The
        # simulated hand passes 3.6 cm into the fingers, deeper than its
        # 3 cm gap to the table; a real hand would have met the fingers'
        # side. The robot's own 1 mm of travel pins nothing.
        radius = dict((c[0], c[3]) for c in BODY_CAPSULES)["hand_right"]
        height = radius + 0.03
        bodies = [hand(height, y=y) for y in np.linspace(-0.12, 0.0, 12)]
        rows = records(self.model, bodies, np.linspace(0.106, 0.105, 12))
        contacts = judge_contacts(rows, self.model)
        self.assertEqual(len(contacts), 1, contacts)
        contact = contacts[0]
        self.assertTrue(contact["robot_driven"])
        self.assertGreater(contact["penetration"], 0.03)
        self.assertLess(contact["pressed"], 0.002)
        self.assertEqual(contact["class"], "transient")
        # An overlap of the robot's own doing, deep enough to reach the
        # table (2 cm + CLAMPING_TOLERANCE), is a pinch: the same hand held
        # still and the gripper coming down onto it.
        pinned = records(self.model, hand(height),
                         np.linspace(0.14, 0.10, 30))
        contact = judge_contacts(pinned, self.model)[0]
        self.assertGreater(contact["pressed"], 0.02)
        self.assertEqual(contact["class"], "clamping")

    def test_an_arm_speeding_up_in_contact_is_judged_at_its_peak(self):
        # The TCP descends at 0.1 m/s into the hand (contact from z = 0.2
        # m), then at 0.4 m/s from 1 cm in.
        radius = dict((c[0], c[3]) for c in BODY_CAPSULES)["hand_right"]
        slow = np.arange(0.26, 0.19, -0.1 * PERIOD)
        fast = np.arange(slow[-1], 0.165, -0.4 * PERIOD)[1:]
        body = hand(radius + 0.10)
        rows = records(self.model, body, np.concatenate([slow, fast]))
        contacts = judge_contacts(rows, self.model)
        self.assertEqual(len(contacts), 1)
        clearance = rows[:, C["clearance"]]
        inside = np.flatnonzero(clearance <= 0)
        rates = -np.diff(clearance[inside[0] - 1:inside[-1] + 1]) / PERIOD
        self.assertLess(rates[0], 0.12)
        self.assertGreater(rates.max(), 2.5 * rates[0])
        self.assertAlmostEqual(contacts[0]["peak_relative_speed"],
                               rates.max())
        # The fingers' own speed toward the hand at the fast phase (along
        # the contact normal, which leans off the vertical).
        self.assertGreater(contacts[0]["robot_speed"], 0.25)
        self.assertLess(contacts[0]["robot_speed"], 0.41)

    def test_a_body_moving_into_a_still_robot_is_not_judged(self):
        radius = dict((c[0], c[3]) for c in BODY_CAPSULES)["hand_right"]
        rows = records(self.model, hand(radius + 0.10),
                       np.full(10, 0.18))
        contacts = judge_contacts(rows, self.model)
        self.assertEqual(len(contacts), 1)
        self.assertFalse(contacts[0]["robot_driven"])
        self.assertEqual(contacts[0]["pressed"], 0.0)
        self.assertIsNone(contacts[0]["within_limits"])
        self.assertEqual(BODY_REGIONS[int(rows[0, C["clearance_body"]])],
                         "hand_right")


if __name__ == "__main__":
    unittest.main()
