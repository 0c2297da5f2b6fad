"""A layout search file and its candidates. The file names the base
scenario, the design variables with their bounds, the objectives, the
randomized operators every candidate is tried with (a study's `trials`,
`seed`, `cycles`, `duration` and `randomize`) and the number of
candidates. A candidate is one value per variable; its scenario and the
model directives that place its stations are a pure function of the file
and those values, so a worker needs no file but the models.

Coordinates are the table's frame T: the paper's W, in which the robot's
base stands at the origin. Moving the base by (robot.x, robot.y) on the
table and turning it by robot.yaw moves and turns everything else the
other way in W, the robot's own frame: a point p of T is R(-yaw) (p -
base) in W. The table, the operator (their heading with it) and the
Kinects turn; the stations' plates move but stay square to the robot, so
that the gripper takes each cube as in the paper's cell; the task's home
and gate are the arm's and stay."""

import contextlib
import dataclasses
import hashlib
import math
from pathlib import Path
import tempfile

import numpy as np
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_dump, yaml_load, yaml_load_typed
from pydrake.math import RollPitchYaw, RotationMatrix

from cell.assembly.scenario import (
    Scenario,
    dump_scenario,
    explain_load_error,
    load_scenario,
)
from cell.core.errors import CellInputError, did_you_mean
from cell.experiments.study import Distribution, LoadedStudy, Study
from cell.robot.models import ROBOT_INSTANCE, resolve_path

# The collaborative stations a search may move.
MOVABLE_STATIONS = ("A", "B", "C")
# Objectives: what they aggregate over a candidate's operator trials,
# which way is better, and a figure's axis label.
OBJECTIVES = {
    "mean_cycle_time": ("the mean cycle [s]; a trial that finished no "
                        "cycle counts as its duration", "minimize",
                        "mean cycle time [s]"),
    "contacts_above_limits_rate": ("the share of trials with a contact "
                                   "above the Annex A limits", "minimize",
                                   "share of trials with a contact above\n"
                                   "Annex A"),
    "head_contact_rate": ("the share of trials with a head contact",
                          "minimize", "share of trials with a head contact"),
    "clearance_p5": ("the 5th percentile of the trials' least true "
                     "clearance [m]", "maximize",
                     "5th percentile of the least true clearance [m]"),
    "unfinished_share": ("the share of trials that finished no cycle",
                         "minimize", "share of trials that finished no cycle"),
    "moving_share": ("the mean share of the time the arm moved",
                     "maximize", "share of the time the arm moved"),
    "hands_tracked_share": ("the mean share of the fusion's frames in "
                            "which both Kinects tracked both hands",
                            "maximize", "share of frames in which both "
                            "Kinects\ntrack both hands"),
}
DIRECTIONS = ("minimize", "maximize")
SAMPLERS = ("nsga2", "tpe")


def variable_names(kinects):
    """The variables a search may vary, for a scenario's Kinect names."""
    names = [f"station_{s}.{axis}" for s in MOVABLE_STATIONS
             for axis in "xy"]
    names += ["operator.x", "operator.y", "robot.x", "robot.y",
              "robot.yaw"]
    names += [f"kinect.{k.name}.{axis}" for k in kinects for axis in "xyz"]
    names += [f"kinect.{k.name}.look_{axis}" for k in kinects
              for axis in "xyz"]
    return names


def variable_unit(name):
    """The unit of a design variable's value: the yaw's degrees, or m."""
    return "deg" if name == "robot.yaw" else "m"


@dataclasses.dataclass
class Variable:
    """One design variable (an entry of `variables:`) and its bounds [m;
    robot.yaw in deg]."""

    name: str = ""
    low: float = math.nan
    high: float = math.nan


@dataclasses.dataclass
class Objective:
    """One objective (an entry of `objectives:`); direction defaults to
    the metric's own (OBJECTIVES)."""

    metric: str = ""
    direction: str = ""


@dataclasses.dataclass
class Operators:
    """The randomized operators every candidate is tried with: trial k of
    every candidate draws the same operator (common random numbers)."""

    trials: int = 10
    seed: int = 0
    cycles: int = 1
    duration: float = 150.0
    randomize: list[Distribution] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class LayoutSearch:
    """A layout search file."""

    # The base scenario, relative to this file.
    scenario: str = ""
    candidates: int = 40
    # "nsga2" (NSGA-II) or "tpe" (Optuna's multi-objective TPE).
    sampler: str = "nsga2"
    # Seed of the sampler.
    seed: int = 0
    # Joint-limit margin of the arm's IK at every task point [rad].
    joint_margin: float = 0.1
    variables: list[Variable] = dataclasses.field(default_factory=list)
    objectives: list[Objective] = dataclasses.field(default_factory=list)
    operators: Operators = dataclasses.field(default_factory=Operators)


@dataclasses.dataclass
class LoadedLayout:
    """A layout search with its base scenario's and directives' text and a
    fingerprint of the three."""

    search: LayoutSearch
    scenario_yaml: str
    scenario_source: str
    directives_yaml: str
    base_values: dict
    fingerprint: str
    path: str

    def directions(self):
        return [o.direction for o in self.search.objectives]

    def operators_study(self, scenario_yaml, fingerprint=""):
        """The Study of one candidate's operator trials."""
        o = self.search.operators
        study = Study(scenario=self.scenario_source, trials=o.trials,
                      seed=o.seed, cycles=o.cycles, duration=o.duration,
                      randomize=o.randomize)
        return LoadedStudy(study, scenario_yaml, self.scenario_source,
                           fingerprint, self.path)


def _world_welds(directives):
    """{child frame: the weld's X_PC dict} of a directives dict's welds to
    the world, but the robot's (what moves with the table in W)."""
    welds = {}
    for entry in directives.get("directives", []):
        weld = entry.get("add_weld")
        if weld is not None and weld["parent"] == "world" and \
                not weld["child"].startswith(f"{ROBOT_INSTANCE}::"):
            welds[weld["child"]] = weld.setdefault("X_PC", {})
    return welds


def _weld_rotation(pose):
    """The rotation of a weld's X_PC dict (a RotationMatrix)."""
    if "rotation" not in pose:
        return RotationMatrix()
    transform = yaml_load_typed(schema=Transform, data=yaml_dump(
        {"rotation": pose["rotation"]}))
    return transform.GetDeterministicValue().rotation()


def base_values(scenario, directives):
    """The base layout's value of every variable (the robot at T's
    origin)."""
    welds = _world_welds(yaml_load(data=directives))
    values = {}
    for s in MOVABLE_STATIONS:
        x, y = welds[f"station_{s}::plate"].get("translation", [0, 0])[:2]
        values[f"station_{s}.x"], values[f"station_{s}.y"] = x, y
    values["operator.x"], values["operator.y"] = scenario.operator.position
    values["robot.x"] = values["robot.y"] = values["robot.yaw"] = 0.0
    for k in scenario.kinects:
        for axis, v, aim in zip("xyz", k.position, k.look_at):
            values[f"kinect.{k.name}.{axis}"] = v
            values[f"kinect.{k.name}.look_{axis}"] = aim
    return values


def _check(search, path, scenario, values):
    def fail(field, problem):
        raise CellInputError(path, f"{field}: {problem}")
    if search.candidates < 1:
        fail("candidates", "must be at least 1")
    if search.sampler not in SAMPLERS:
        fail("sampler", f"must be one of {SAMPLERS}, not "
             f"{search.sampler!r}{did_you_mean(search.sampler, SAMPLERS)}")
    if not 0 <= search.joint_margin < 1:
        fail("joint_margin", "must be in [0, 1) rad")
    if search.operators.trials < 1:
        fail("operators.trials", "must be at least 1")
    if not search.operators.duration > 0:
        fail("operators.duration", "must be positive [s] (a trial that "
             "never finishes needs an end)")
    if not search.variables:
        fail("variables", "names no design variable")
    names = variable_names(scenario.kinects)
    seen = set()
    for i, v in enumerate(search.variables):
        where = f"variables[{i}]"
        if v.name not in names:
            fail(f"{where}.name", f"{v.name!r} is not a layout variable"
                 f"{did_you_mean(v.name, names)} (they are: "
                 f"{', '.join(names)})")
        if v.name in seen:
            fail(f"{where}.name", f"{v.name} is listed twice")
        seen.add(v.name)
        if v.name == "robot.yaw":
            if not (math.isfinite(v.low) and math.isfinite(v.high) and
                    -90.0 <= v.low < v.high <= 90.0):
                fail(where, "needs finite low < high within [-90, 90] deg")
        elif not (math.isfinite(v.low) and math.isfinite(v.high) and
                  v.low < v.high and v.high - v.low <= 2.0):
            fail(where, "needs finite low < high, at most 2 m apart")
        if not v.low <= values[v.name] <= v.high:
            fail(where, f"the base layout's {v.name} = "
                 f"{values[v.name]:.3f} {variable_unit(v.name)} lies "
                 f"outside [{v.low}, {v.high}]: the bounds must hold "
                 "the base layout, which the search evaluates first")
    if not search.objectives:
        fail("objectives", "names no objective")
    for i, o in enumerate(search.objectives):
        if o.metric not in OBJECTIVES:
            fail(f"objectives[{i}].metric", f"{o.metric!r} is not one of "
                 f"{list(OBJECTIVES)}{did_you_mean(o.metric, OBJECTIVES)}")
        o.direction = o.direction or OBJECTIVES[o.metric][1]
        if o.direction not in DIRECTIONS:
            fail(f"objectives[{i}].direction", f"must be one of "
                 f"{DIRECTIONS}, not {o.direction!r}")
    if len({o.metric for o in search.objectives}) < len(search.objectives):
        fail("objectives", "lists a metric twice")


def load_layout(path):
    """Loads and checks a layout search file, its base scenario and the
    scenario's model directives; raises CellInputError naming the file
    and the field."""
    path = Path(path)
    if not path.is_file():
        raise CellInputError(path, "layout search file not found")
    try:
        search = yaml_load_typed(schema=LayoutSearch, filename=str(path),
                                 defaults=LayoutSearch())
    except Exception as e:  # yaml_load_typed raises several types.
        raise CellInputError(path, "cannot load the layout search: " +
                             explain_load_error(path, e, LayoutSearch)) \
            from None
    if not search.scenario:
        raise CellInputError(path, "scenario: names no base scenario")
    scenario_path = (path.parent / search.scenario).resolve()
    try:
        scenario = load_scenario(scenario_path)
    except CellInputError as e:
        raise CellInputError(path, f"scenario: {e}") from None
    directives = resolve_path(scenario.resolve(scenario.model_directives))
    directives_yaml = Path(directives).read_text()
    values = base_values(scenario, directives_yaml)
    _check(search, path, scenario, values)
    text = dump_scenario(scenario)
    # What the scenario says, not where the checkout holding it is.
    located = dump_scenario(dataclasses.replace(scenario, source=""))
    digest = hashlib.sha256(path.read_bytes() + located.encode() +
                            directives_yaml.encode()).hexdigest()
    return LoadedLayout(search, text, str(scenario_path), directives_yaml,
                        values, digest, str(path))


def candidate_layout(loaded, values):
    """(Scenario, model directives YAML text) of a candidate: `values`
    {variable: value} over the base layout's; the scenario's
    model_directives is left for the caller to point at the text."""
    full = dict(loaded.base_values)
    full.update(values)
    scenario = yaml_load_typed(schema=Scenario, data=loaded.scenario_yaml,
                               defaults=Scenario())
    scenario.source = loaded.scenario_source
    yaw = full["robot.yaw"]
    R = RotationMatrix.MakeZRotation(math.radians(-yaw))
    base = np.array([full["robot.x"], full["robot.y"], 0.0])

    def in_robot_frame(point):
        """A point of T (2 or 3 numbers) in W, as a list of as many."""
        p = np.zeros(3)
        p[:len(point)] = point
        return (R @ (p - base))[:len(point)].tolist()

    directives = yaml_load(data=loaded.directives_yaml)
    for child, pose in _world_welds(directives).items():
        station = child[len("station_"):].split("::")[0] \
            if child.startswith("station_") else None
        translation = pose.setdefault("translation", [0.0, 0.0, 0.0])
        if station in MOVABLE_STATIONS:
            translation[0] = full[f"station_{station}.x"]
            translation[1] = full[f"station_{station}.y"]
        pose["translation"] = in_robot_frame(translation)
        if yaw and station is None:
            # The table turns; the plates stay square to the robot.
            turned = R @ _weld_rotation(pose)
            pose["rotation"] = {"_tag": "!Rpy", "deg": np.degrees(
                RollPitchYaw(turned).vector()).tolist()}
    operator = scenario.operator
    moved = [full["operator.x"] - operator.position[0],
             full["operator.y"] - operator.position[1]]
    operator.position = in_robot_frame([full["operator.x"],
                                        full["operator.y"]])
    operator.heading_deg -= yaw
    operator.work_right, operator.work_left = (
        in_robot_frame([work[0] + moved[0], work[1] + moved[1], work[2]])
        for work in (operator.work_right, operator.work_left))
    for k in scenario.kinects:
        k.position = in_robot_frame([full[f"kinect.{k.name}.{axis}"]
                                     for axis in "xyz"])
        aim = [full[f"kinect.{k.name}.look_{axis}"] for axis in "xyz"]
        k.look_at = in_robot_frame([aim[0] + moved[0], aim[1] + moved[1],
                                    aim[2]])
    if any(name.startswith("kinect.") or name.startswith("robot.")
           for name in values):
        # A calibration belongs to the sensors where they were.
        scenario.fusion.extrinsics_file = ""
    return scenario, yaml_dump(directives)


@contextlib.contextmanager
def candidate_on_disk(loaded, values):
    """A candidate's Scenario with its model directives written to a
    temporary file of its own (the scenario's model_directives points
    there) for the `with` block; the file is removed after."""
    scenario, directives = candidate_layout(loaded, values)
    with tempfile.TemporaryDirectory(prefix="hrc-layout-") as folder:
        path = Path(folder) / "cell.dmd.yaml"
        path.write_text(directives)
        scenario.model_directives = str(path)
        yield scenario


def write_candidate(loaded, values, folder, name):
    """Writes a candidate as FOLDER/NAME.yaml (a scenario `hrc-cell
    simulate` runs) beside FOLDER/NAME.dmd.yaml (its model directives);
    returns the scenario's path."""
    scenario, directives = candidate_layout(loaded, values)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.dmd.yaml").write_text(directives)
    scenario.model_directives = f"{name}.dmd.yaml"
    extrinsics = scenario.fusion.extrinsics_file
    scenario.fusion.extrinsics_file = scenario.resolve(extrinsics)
    scenario.source = ""          # the file's own path, once it is read
    scenario.name = f"{scenario.name}-{name}"
    scenario.description = (f"layout {name} of {Path(loaded.path).name}: "
                            + ", ".join(f"{k} = {v:.3f} {variable_unit(k)}"
                                        for k, v in values.items()))
    path = folder / f"{name}.yaml"
    path.write_text(dump_scenario(scenario))
    return path
