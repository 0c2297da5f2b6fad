"""The one place a scenario's robot is made: the simulated UR3 station or,
on hardware, the RTDE station that drives a real UR3 (or the emulator).
Both have the same ports and a `control_loop()` report, so nothing above
needs to know which one it has."""

from cell.core.errors import CellInputError
from cell.robot.rtde_station import RtdeStation
from cell.robot.ur3_station import Ur3Station


def make_station(scenario, q_home, *, hardware=False, go_home=False,
                 meshcat=None):
    """The scenario's station, at rest at q_home (a real robot must be
    there already, or go_home moves it there). hardware: over RTDE to
    robot.host; meshcat: refused on hardware (Meshcat draws the simulated
    plant)."""
    directives = scenario.resolve(scenario.model_directives)
    if not hardware:
        return Ur3Station(scenario.robot, directives, q_home, scenario.faults)
    if meshcat is not None:
        raise CellInputError(scenario.source or "<scenario>",
                             "robot.interface rtde: Meshcat draws the "
                             "simulated station; log the run (--log) and "
                             "open it in Foxglove")
    return RtdeStation(scenario.robot, directives, q_home,
                       scenario.robot.host, go_home)
