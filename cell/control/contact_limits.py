"""Power and force limiting (ISO/TS 15066:2016 Annex A, carried into ISO
10218-2:2025): the limits of contact with each body region, the robot's
effective mass the standard's model uses, and the verdict on one contact.

The values are Table A.2 (quasi-static force and pressure, effective
spring constant k) and Table A.3 (effective mass of the body region m_H)
as public reproductions of the standard give them; check them against
your copy before relying on them. A transient contact (the body part is
free to recoil) may reach twice the quasi-static force and pressure; a
clamping contact (the part is pinned against a fixed surface or another
link) only the quasi-static ones (A.3.2). Contact with the skull, the
forehead and the face has no transient values: it is not permitted.

A contact is judged at the robot's own speed into the body part, the
speed a robot controller limits (sara-shield judges its links' own
kinetic energy the same way); the relative speed, the body's own motion
into the robot included, is kept beside the verdict and counted
apart."""

import dataclasses
import math

ROBOT_MASS_MODELS = ("ts", "reflected")
CONTACT_CLASSES = ("transient", "clamping")
TRANSIENT_FACTOR = 2.0
# A fixed surface or another link this close [m] behind a body part,
# beyond the depth the robot presses in, pins it: the tolerance of the
# capsule model of the body (clothing, the flesh the capsule leaves out).
CLAMPING_TOLERANCE = 0.01


@dataclasses.dataclass(frozen=True)
class RegionLimits:
    """One body region of Annex A: quasi-static force [N] and pressure
    [N/cm^2], effective spring constant k [N/mm], effective mass m_H [kg],
    and whether contact with it is permitted at all."""

    name: str
    force: float
    pressure: float
    spring: float
    mass: float
    permitted: bool = True


# Each region with the lowest pressure of its measuring points (Table
# A.2): chest (sternum), abdomen (abdominal muscle), upper arm (deltoid),
# lower arm (forearm muscle and arm nerve), hand (back of the hand),
# skull (forehead), face (temple, masticatory muscle), neck (neck muscle).
_CHEST = RegionLimits("chest", 140.0, 120.0, 25.0, 40.0)
_ABDOMEN = RegionLimits("abdomen", 110.0, 140.0, 10.0, 40.0)
_UPPER_ARM = RegionLimits("upper arm and elbow", 150.0, 190.0, 30.0, 3.0)
_LOWER_ARM = RegionLimits("lower arm and wrist", 160.0, 180.0, 40.0, 2.0)
_HAND = RegionLimits("hand and fingers", 140.0, 190.0, 75.0, 0.6)
_SKULL = RegionLimits("skull and forehead", 130.0, 130.0, 150.0, 4.4, False)
_FACE = RegionLimits("face", 65.0, 110.0, 75.0, 4.4, False)
_NECK = RegionLimits("neck", 150.0, 140.0, 50.0, 1.2)

# The regions each body capsule stands for: a contact with the capsule is
# judged against every one of them (the torso capsule reaches from the
# pelvis to the shoulders, the head capsule from the neck to the crown).
CAPSULE_REGIONS = {
    "torso": (_CHEST, _ABDOMEN),
    "head": (_SKULL, _FACE, _NECK),
    "upper_arm_left": (_UPPER_ARM,),
    "forearm_left": (_LOWER_ARM,),
    "hand_left": (_HAND,),
    "upper_arm_right": (_UPPER_ARM,),
    "forearm_right": (_LOWER_ARM,),
    "hand_right": (_HAND,),
}


def reduced_mass(human_mass, robot_mass):
    """mu = (1/m_H + 1/m_R)^-1 [kg] (A.3.2)."""
    return 1.0 / (1.0 / human_mass + 1.0 / robot_mass)


def ts_robot_mass(moving_mass, payload):
    """The robot's effective mass of Annex A.3.2: M/2 + m_L [kg], M the
    total mass of the robot's moving parts, m_L its payload (tool and
    part)."""
    return moving_mass / 2.0 + payload


def capsule_speed_limits(capsule_names, robot_mass):
    """The permissible contact speed [m/s] of each named body capsule (the
    least over the regions it stands for), [[transient, clamping], ...];
    0 where contact is not permitted (the head)."""
    return [[min(permissible_speed(region, robot_mass, contact_class)
                 for region in CAPSULE_REGIONS[name])
             for contact_class in CONTACT_CLASSES] for name in capsule_names]


def stiffest_spring(capsule_name):
    """k [N/m] of the stiffest region a body capsule stands for: the
    force a depth into the capsule makes, never underestimated."""
    return max(r.spring for r in CAPSULE_REGIONS[capsule_name]) * 1e3


def clamping_travel(capsule_name, robot_force_limit):
    """How far [m] the robot may go on pressing into a pinned body part
    once the force it senses has reached its own force limit
    `robot_force_limit` [N] (the protective stop's reaction and braking):
    the least over the capsule's regions of the depth at the region's
    clamping force, F / k, less the depth at which the robot senses its
    limit (it reads the capsule's stiffest region, as ContactForce in
    cell/task/contacts.py does). Negative where the robot's limit lies
    above a region's clamping force: no clamping contact is permitted
    there, however slow; -inf for a region contact with which is never
    permitted."""
    sensed = robot_force_limit / stiffest_spring(capsule_name)
    return min((force_limit(r, "clamping") / (r.spring * 1e3) if
                r.permitted else -math.inf)
               for r in CAPSULE_REGIONS[capsule_name]) - sensed


def force_limit(region, contact_class):
    """The largest permissible contact force [N]."""
    factor = TRANSIENT_FACTOR if contact_class == "transient" else 1.0
    return factor * region.force


def pressure_limit(region, contact_class):
    """The largest permissible contact pressure [N/cm^2]."""
    factor = TRANSIENT_FACTOR if contact_class == "transient" else 1.0
    return factor * region.pressure


def permissible_speed(region, robot_mass, contact_class):
    """The largest relative speed [m/s] of a contact with a region for a
    robot of effective mass robot_mass [kg]: v = F / sqrt(mu k) (A.3.2,
    the speed whose energy 1/2 mu v^2 the region's spring takes up at the
    force limit); 0 where contact is not permitted."""
    if not region.permitted:
        return 0.0
    mu = reduced_mass(region.mass, robot_mass)
    return force_limit(region, contact_class) / math.sqrt(
        mu * region.spring * 1000.0)


def contact_area(penetration, body_radius, robot_radius):
    """The area [cm^2] over which a contact of two capsules pressed
    `penetration` [m] into each other spreads, as the least of the
    capsules' cases: two spherical ends, whose overlap is a disc of area
    2 pi x r_b r_r / (r_b + r_r) (a cylinder side gives more)."""
    area = 2.0 * math.pi * max(penetration, 0.0) * body_radius * \
        robot_radius / (body_radius + robot_radius)
    return area * 1e4


@dataclasses.dataclass(frozen=True)
class ContactVerdict:
    """One contact judged against one region: the robot's peak speed into
    the body part [m/s] with the energy 1/2 mu v^2 [J] it brings, the
    force [N] and pressure [N/cm^2] of the region's spring, and their
    limits; beside them the peak relative speed [m/s], the body's own
    motion included, which the robot does not control."""

    region: str
    contact_class: str
    robot_mass: float
    robot_speed: float
    peak_relative_speed: float
    energy: float
    force: float
    pressure: float
    speed_limit: float
    energy_limit: float
    force_limit: float
    pressure_limit: float

    @property
    def within_limits(self):
        return (self.speed_limit > 0 and
                self.robot_speed <= self.speed_limit and
                self.force <= self.force_limit and
                self.pressure <= self.pressure_limit)

    @property
    def relative_within_limits(self):
        """Whether the relative speed, the body's motion into the robot
        included, is within the permissible speed as well."""
        return self.within_limits and \
            self.peak_relative_speed <= self.speed_limit

    def margin(self):
        """The largest ratio of a measured value to its limit (above 1:
        beyond it; inf where contact is not permitted)."""
        if self.speed_limit <= 0:
            return math.inf
        return max(self.robot_speed / self.speed_limit,
                   self.force / self.force_limit,
                   self.pressure / self.pressure_limit)


def judge_region(region, contact_class, robot_mass, robot_speed,
                 relative_speed, pressed, body_radius, robot_radius):
    """A contact's measured values against one region's limits:
    `robot_speed` the robot's peak speed into the body part [m/s],
    `relative_speed` the peak rate at which the two closed [m/s],
    `pressed` the depth the robot travelled into the part [m].

    The force is the peak of A.3.2's model at the robot's speed,
    v sqrt(mu k); for a clamping contact also k x the pressed depth (the
    part cannot recoil, so the robot's travel into it compresses it). A
    transient contact's part is free to recoil: the simulated body, which
    does not, passes through the robot instead, so its depth is not the
    robot's force. The pressure is that force over the area at the
    spring's deflection F / k."""
    mu = reduced_mass(region.mass, robot_mass)
    k = region.spring * 1000.0
    force = robot_speed * math.sqrt(mu * k)
    if contact_class == "clamping":
        force = max(force, k * max(pressed, 0.0))
    area = contact_area(force / k, body_radius, robot_radius)
    pressure = force / area if area > 0 else 0.0
    speed_limit = permissible_speed(region, robot_mass, contact_class)
    return ContactVerdict(
        region=region.name, contact_class=contact_class,
        robot_mass=float(robot_mass), robot_speed=float(robot_speed),
        peak_relative_speed=float(relative_speed),
        energy=0.5 * mu * robot_speed ** 2, force=float(force),
        pressure=float(pressure), speed_limit=float(speed_limit),
        energy_limit=0.5 * mu * speed_limit ** 2,
        force_limit=force_limit(region, contact_class),
        pressure_limit=pressure_limit(region, contact_class))


def judge_contact(capsule_name, contact_class, robot_mass, robot_speed,
                  relative_speed, pressed, body_radius, robot_radius):
    """A contact with a body capsule judged against every region the
    capsule stands for (judge_region's arguments); returns the verdict of
    the region it comes closest to exceeding (or exceeds the most)."""
    verdicts = [judge_region(region, contact_class, robot_mass, robot_speed,
                             relative_speed, pressed, body_radius,
                             robot_radius)
                for region in CAPSULE_REGIONS[capsule_name]]
    return max(verdicts, key=ContactVerdict.margin)
