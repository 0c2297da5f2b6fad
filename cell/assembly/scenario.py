"""The Scenario: every parameter of a cell simulation, as a dataclass tree
loaded from YAML with pydrake's yaml_load_typed (the pattern of Drake's
examples/hardware_sim), overridable from the command line."""

import dataclasses
import json
import math
from pathlib import Path
import re

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from yaml import safe_load

from cell.control.controller import AvoidanceConfig
from cell.control.safety import SafetyConfig, validate_safety
from cell.core.errors import CellInputError, did_you_mean
from cell.core.faults import Fault, validate_faults
from cell.core.rates import KINECT_PERIOD
from cell.human.operator import (
    COLLABORATION_MODES,
    INTRUSION_KINDS,
    OperatorConfig,
)
from cell.perception.calibration import load_extrinsics
from cell.perception.fusion import FusionConfig
from cell.perception.kinect import SYNC_MODES, KinectConfig
from cell.perception.kinect_errors import GUESSES
from cell.robot.kinematics import JOINT_NAMES, STANDSTILL_SPEED
from cell.robot.models import DEFAULT_DIRECTIVES
from cell.robot.ur3_station import RobotConfig
from cell.task.sequencer import TaskConfig


def _default_kinects():
    return [KinectConfig(name="master"), KinectConfig(name="slave")]


@dataclasses.dataclass
class Scenario:
    """A whole cell simulation."""

    name: str = "cell"
    description: str = ""
    # "responsive" (both in the collaborative zone at once) or
    # "sequential" (never both).
    collaboration: str = "responsive"
    # Seed of every random draw (noise, drops, jitter).
    seed: int = 0
    # Assembly cycles to simulate.
    cycles: int = 1
    # A cycle not finished after this long stops the run with an error [s].
    max_cycle_time: float = 400.0
    # Model directives (package://hrc_cell/... or a path relative to the
    # scenario file).
    model_directives: str = DEFAULT_DIRECTIVES
    robot: RobotConfig = dataclasses.field(default_factory=RobotConfig)
    operator: OperatorConfig = dataclasses.field(
        default_factory=OperatorConfig)
    # Two sensors: the first is the master, the second the slave.
    kinects: list[KinectConfig] = dataclasses.field(
        default_factory=_default_kinects)
    fusion: FusionConfig = dataclasses.field(default_factory=FusionConfig)
    avoidance: AvoidanceConfig = dataclasses.field(
        default_factory=AvoidanceConfig)
    task: TaskConfig = dataclasses.field(default_factory=TaskConfig)
    safety: SafetyConfig = dataclasses.field(default_factory=SafetyConfig)
    # Sensor faults injected at given times (cell/core/faults.py).
    faults: list[Fault] = dataclasses.field(default_factory=list)
    # Where the file came from (set by load_scenario, not read from YAML).
    source: str = ""

    def resolve(self, path):
        """A path from the scenario, relative to the scenario's folder."""
        if not path or path.startswith("package://"):
            return path
        base = Path(self.source).parent if self.source else Path.cwd()
        return str((base / path).resolve())


# Physical sense, field by field (a `*` matches every list entry): the
# open interval (low, high) a value must lie in; None leaves a side open.
# Every number of a scenario must be finite besides.
_POSITIVE = (0.0, None)
# The fields of _RANGES whose two ends are themselves allowed.
_CLOSED = {"robot.force_limit"}
_RANGES = {
    "max_cycle_time": (0.0, 86400.0),
    # From 0.1 ms (finer costs hours per cycle) to the 16 ms control period.
    "robot.time_step": (1e-4, 0.0161),
    "robot.kp[*]": _POSITIVE,
    "robot.kd[*]": _POSITIVE,
    "robot.speedj_acceleration": _POSITIVE,
    "robot.max_tracking_lead": _POSITIVE,
    # More than two control periods, or the watchdog trips in normal use.
    "robot.command_timeout": (0.032, 10.0),
    # A UR's safety configuration allows force limits of 50-250 N (both
    # ends included, _CLOSED).
    "robot.force_limit": (50.0, 250.0),
    "robot.gripper_speed": _POSITIVE,
    "robot.gripper_open_width": _POSITIVE,
    # A person: ISO 7250 statures run from about 1.4 to 2.0 m.
    "operator.stature": (1.0, 2.5),
    # The tallest operator the safety layer's bone bound admits.
    "safety.max_stature": (1.0, 2.5),
    "operator.peak_hand_speed": _POSITIVE,
    "operator.heading_deg": (-180.0, 180.0),
    "kinects[*].horizontal_fov_deg": (0.0, 180.0),
    "kinects[*].vertical_fov_deg": (0.0, 180.0),
    "kinects[*].max_range": _POSITIVE,
    "kinects[*].noise_reference_depth": _POSITIVE,
    "kinects[*].confusion_duration": _POSITIVE,
    "kinects[*].reacquire_time": _POSITIVE,
    # A crystal clock is off by ppm, not percent.
    "kinects[*].clock_drift_ppm": (-10000.0, 10000.0),
    "fusion.max_age": _POSITIVE,
    "fusion.weight_tracked": _POSITIVE,
    "fusion.outlier_gate": _POSITIVE,
    "fusion.sigma_torso": _POSITIVE,
    "fusion.sigma_limbs": _POSITIVE,
    "fusion.sigma_hands": _POSITIVE,
    "fusion.sigma_inferred": _POSITIVE,
    "avoidance.gain_position": _POSITIVE,
    "avoidance.gain_orientation": _POSITIVE,
    "avoidance.singular_threshold": _POSITIVE,
    "avoidance.max_skeleton_age": _POSITIVE,
    # Equation (1): the paper's 0.3 m/s and 0.4 m; a UR3's TCP moves at
    # most 1 m/s, and its cell is about 2 m across.
    "avoidance.v_max": (0.0, 3.0),
    "avoidance.rho": (0.0, 5.0),
    "avoidance.alpha": (0.0, 1000.0),
    "task.path_height": _POSITIVE,
    "task.lag_start": _POSITIVE,
    "task.zone_height": _POSITIVE,
}
# The largest magnitude of a number without a range of its own: nothing in
# a cell measured in metres, seconds and radians comes near it (1e308 is a
# mistake, not a cell).
_LARGEST = 1e6
# Upper bounds: of counts and rates whose work or memory grows with them (a
# latency of a billion frames would fill the memory before a step), and of
# masses beyond the robot's.
_AT_MOST = {
    "kinects[*].latency_frames": 30,            # 1 s of frames
    "kinects[*].min_tracked_joints": 21,        # the upper body's joints
    "fusion.iterations": 100,
    "kinects[*].noise_depth_exponent": 4.0,
    "kinects[*].jitter_correlation_time": 10.0,
    "operator.random_intrusions.rate_per_minute": 120.0,
    "task.stock": 10000,
    # The UR3's 3 kg payload; a rotor reflected through a 100:1 gear is
    # well under 10 kg m^2.
    "safety.part_mass": 3.0,
    "safety.joint_armature[*]": 10.0,
}
# Values that may be zero but never negative.
_NON_NEGATIVE = (
    "seed", "operator.start_delay", "operator.stature_jitter",
    "operator.duration_jitter", "operator.hand_speed_jitter",
    "operator.target_jitter", "kinects[*].min_range",
    "kinects[*].noise_torso", "kinects[*].noise_limbs",
    "kinects[*].noise_hands", "kinects[*].noise_inferred",
    "kinects[*].stamp_jitter", "kinects[*].noise_depth_exponent",
    "kinects[*].jitter_correlation_time", "kinects[*].bias_torso",
    "kinects[*].bias_limbs", "kinects[*].bias_hands",
    "kinects[*].bias_view_gain", "kinects[*].inferred_guesses[*]",
    "kinects[*].confusion_rate", "kinects[*].reacquire_rate",
    "fusion.alignment_speed_sigma", "fusion.unseen_speed",
    "kinects[*].latency_frames", "kinects[*].trigger_delay",
    "kinects[*].min_tracked_joints", "fusion.weight_inferred",
    "fusion.min_view_weight", "fusion.bone_weight", "fusion.iterations",
    "fusion.disagreement_smoothing", "fusion.processing_delay",
    "operator.random_intrusions.rate_per_minute",
    "avoidance.resume_hysteresis", "avoidance.damping", "task.grasp_dwell",
    "task.release_dwell", "task.zone_margin", "task.hand_margin",
    "task.stock", "safety.part_mass", "safety.joint_armature[*]",
)
# Relative jitters and weights that are fractions.
_BELOW_ONE = ("operator.stature_jitter", "operator.duration_jitter",
              "operator.hand_speed_jitter", "fusion.min_view_weight",
              "fusion.disagreement_smoothing")
# Fractions in (0, 1].
_FRACTIONS = ("fusion.velocity_smoothing",)


def _numbers(value, where):
    """(field path, number) for every number in a scenario value."""
    if dataclasses.is_dataclass(value):
        for field in dataclasses.fields(value):
            name = f"{where}.{field.name}" if where else field.name
            yield from _numbers(getattr(value, field.name), name)
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            yield from _numbers(item, f"{where}[{i}]")
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        yield where, value


def _pattern(field):
    """A field path with its list indices replaced by *."""
    return re.sub(r"\[\d+\]", "[*]", field)


ROBOT_INTERFACES = ("sim", "rtde")


def _check_physical_sense(scenario, fail):
    for field, value in _numbers(scenario, ""):
        if not math.isfinite(value):
            fail(field, f"must be a finite number, not {value}")
        pattern = _pattern(field)
        if pattern not in _RANGES and isinstance(value, float) and \
                abs(value) > _LARGEST:
            fail(field, f"must be within +/-{_LARGEST:g}, not {value:g}")
        low, high = _RANGES.get(pattern, (None, None))
        if pattern in _CLOSED and low <= value <= high:
            continue
        if high is not None and not low < value < high:
            fail(field, f"must be between {low:g} and {high:g}, not "
                 f"{value:g}")
        if low is not None and not value > low:
            fail(field, f"must be above {low:g}, not {value:g}")
        if pattern in _AT_MOST and value > _AT_MOST[pattern]:
            fail(field, f"must be at most {_AT_MOST[pattern]:g}, not "
                 f"{value:g}")
        if pattern in _NON_NEGATIVE and value < 0:
            fail(field, f"must be zero or positive, not {value:g}")
        if pattern in _BELOW_ONE and not value < 1:
            fail(field, f"must be below 1, not {value:g}")
        if pattern in _FRACTIONS and not 0 < value <= 1:
            fail(field, f"must be in (0, 1], not {value:g}")
    for i, kinect in enumerate(scenario.kinects):
        if not kinect.min_range < kinect.max_range:
            fail(f"kinects[{i}].min_range", "must be below max_range")


def validate(scenario, path="<scenario>"):
    """Checks what the schema cannot (ranges, physical sense, consistency);
    raises CellInputError naming the file and the field."""
    def fail(field, problem):
        raise CellInputError(path, f"{field}: {problem}")

    _check_physical_sense(scenario, fail)

    if not scenario.model_directives.strip():
        fail("model_directives", "names no file (the cell's Drake model "
             f"directives; the default is {DEFAULT_DIRECTIVES})")
    if scenario.collaboration not in COLLABORATION_MODES:
        fail("collaboration", f"must be one of {COLLABORATION_MODES}, "
             f"not {scenario.collaboration!r}")
    if scenario.cycles < 1:
        fail("cycles", "must be at least 1")
    if scenario.robot.interface not in ROBOT_INTERFACES:
        fail("robot.interface", f"must be one of {ROBOT_INTERFACES}, not "
             f"{scenario.robot.interface!r}")
    for i, fault in enumerate(scenario.faults):
        if scenario.robot.interface != "sim" and fault.kind in (
                "command_loss", "joint_limit"):
            fail(f"faults[{i}].kind", f"{fault.kind} is a fault of the "
                 "simulated station, not of a robot over RTDE")
    if len(scenario.kinects) != 2:
        fail("kinects", f"the cell has two Kinects (master, slave), not "
             f"{len(scenario.kinects)}")
    names = [k.name for k in scenario.kinects]
    if len(set(names)) != 2:
        fail("kinects", f"sensor names must differ: {names}")
    for i, kinect in enumerate(scenario.kinects):
        for field in ("position", "look_at"):
            if len(getattr(kinect, field)) != 3:
                fail(f"kinects[{i}].{field}", "needs 3 numbers")
        if not 0 <= kinect.drop_probability < 1:
            fail(f"kinects[{i}].drop_probability", "must be in [0, 1)")
        where = f"kinects[{i}]"
        if kinect.sync not in SYNC_MODES:
            fail(f"{where}.sync", f"must be one of {SYNC_MODES}, not "
                 f"{kinect.sync!r}")
        if i == 0 and kinect.sync != "free_running":
            fail(f"{where}.sync", "the master runs on its own clock "
                 "(free_running); only the slave can be triggered")
        if not kinect.phase < KINECT_PERIOD:
            fail(f"{where}.phase", f"must be below one frame period "
                 f"({KINECT_PERIOD:.4f} s), or negative to draw it from "
                 "the seed")
        if len(kinect.inferred_guesses) != len(GUESSES) or \
                not sum(kinect.inferred_guesses) > 0:
            fail(f"{where}.inferred_guesses", f"needs {len(GUESSES)} "
                 f"weights {GUESSES}, not all zero")
    durations = dataclasses.asdict(scenario.operator.durations)
    for name, value in durations.items():
        if not value > 0:
            fail(f"operator.durations.{name}", "must be positive")
    for i, intrusion in enumerate(scenario.operator.intrusions):
        field = f"operator.intrusions[{i}]"
        if intrusion.kind not in INTRUSION_KINDS:
            fail(f"{field}.kind", f"must be one of {INTRUSION_KINDS}, not "
                 f"{intrusion.kind!r}")
        if intrusion.hand not in ("right", "left"):
            fail(f"{field}.hand", "must be right or left")
        if intrusion.station not in ("", "A", "B", "C") or (
                intrusion.station and intrusion.kind != "hand_rest"):
            fail(f"{field}.station", "must be A, B or C, and only for a "
                 "hand_rest")
        if not intrusion.peak_hand_speed > 0 or not intrusion.hold >= 0 \
                or not np.isfinite(intrusion.time):
            fail(field, "needs a finite time, a positive peak_hand_speed "
                 "and a hold >= 0")
    randoms = scenario.operator.random_intrusions
    if not randoms.rate_per_minute >= 0:
        fail("operator.random_intrusions.rate_per_minute", "must be >= 0")
    if not set(randoms.kinds) <= set(INTRUSION_KINDS) or not randoms.kinds:
        fail("operator.random_intrusions.kinds", f"must be some of "
             f"{INTRUSION_KINDS}")
    for field in ("peak_hand_speed", "hold"):
        low_high = getattr(randoms, field)
        if len(low_high) != 2 or not 0 <= low_high[0] <= low_high[1]:
            fail(f"operator.random_intrusions.{field}", "needs [low, high] "
                 "with 0 <= low <= high")
    if not randoms.peak_hand_speed[0] > 0:
        fail("operator.random_intrusions.peak_hand_speed", "must be > 0")
    robot = scenario.robot
    if len(robot.kp) != 6 or len(robot.kd) != 6:
        fail("robot.kp/kd", "need 6 gains each")
    if not robot.time_step > 0:
        fail("robot.time_step", "must be positive")
    avoidance = scenario.avoidance
    clusters = [p.cluster for p in avoidance.control_points]
    if set(clusters) != {1, 2, 3, 4, 5} or clusters.count(5) != 1:
        fail("avoidance.control_points", "clusters must cover 1-5 (the "
             f"paper's Figure 6) with exactly one TCP point (cluster 5), "
             f"not {clusters}")
    for i, point in enumerate(avoidance.control_points):
        if len(point.offset) != 3:
            fail(f"avoidance.control_points[{i}].offset", "needs 3 numbers")
    for field in ("v_max", "rho", "alpha"):
        if not getattr(avoidance, field) > 0:
            fail(f"avoidance.{field}", "must be positive")
    if not 0 <= avoidance.rho_min < avoidance.rho:
        fail("avoidance.rho_min", "must be in [0, rho)")
    task = scenario.task
    for field in ("pick_zone_speed", "collaborative_zone_speed",
                  "acceleration"):
        if not getattr(task, field) > 0:
            fail(f"task.{field}", "must be positive")
    if not task.lag_start < task.lag_stop:
        fail("task.lag_start", "must be below task.lag_stop")
    validate_safety(scenario.safety, fail)
    validate_faults(scenario.faults, [k.name for k in scenario.kinects],
                    fail, JOINT_NAMES)


def explain_load_error(path, error, schema=None, text=None):
    """Drake's loader does not always say which field is wrong; find it by
    walking the raw YAML (the file at `path`, or `text`) against the schema
    (default: Scenario). One line."""
    try:
        data = safe_load(Path(path).read_text() if text is None else text)
    except Exception as e:
        return " ".join(f"not valid YAML: {e}".split())
    problem = _first_problem(schema or Scenario, data, "")
    return " ".join((problem or str(error)).split())


# What a run is measured with is not the scenario's to change (a scenario
# could otherwise make its own contacts vanish): the fields it once had.
_NOT_SETTINGS = {
    "monitor": "the monitor records every control period (16 ms), so that "
               "no contact falls between its samples",
    "safety.standstill_speed": "the arm counts as moving above "
                               f"{STANDSTILL_SPEED} rad/s on any joint, "
                               "fixed in cell/robot/kinematics.py",
}


def _suggestion(key, fields):
    """"; did you mean 'rho'?" for a near miss, then the block's fields."""
    return f"{did_you_mean(key, fields)} (its fields: {', '.join(fields)})"


def _first_problem(schema, data, where):
    """The first field of `data` that does not fit `schema`, or None."""
    if dataclasses.is_dataclass(schema):
        if not isinstance(data, dict):
            return f"{where or 'the file'}: expected a mapping of fields"
        fields = {f.name: f.type for f in dataclasses.fields(schema)}
        for key, value in data.items():
            name = f"{where}.{key}" if where else str(key)
            if name in _NOT_SETTINGS:
                return f"{name}: not a setting: {_NOT_SETTINGS[name]}"
            if key not in fields:
                return f"unknown field {name!r}{_suggestion(key, fields)}"
            problem = _first_problem(fields[key], value, name)
            if problem:
                return problem
        return None
    origin = getattr(schema, "__origin__", None)
    if origin is list:
        if not isinstance(data, list):
            return f"{where}: expected a list, got {data!r}"
        (item,) = schema.__args__
        for i, value in enumerate(data):
            problem = _first_problem(item, value, f"{where}[{i}]")
            if problem:
                return problem
        return None
    if schema is float and (isinstance(data, bool) or
                            not isinstance(data, (int, float))):
        return f"{where}: expected a number, got {data!r}"
    if schema is int and (isinstance(data, bool) or
                          not isinstance(data, int)):
        return f"{where}: expected an integer, got {data!r}"
    if schema is str and not isinstance(data, str):
        return f"{where}: expected text, got {data!r}"
    return None


def load_scenario(path, overrides=()):
    """Loads and validates a scenario file; `overrides` are
    "dotted.field=value" strings (value in YAML). Raises CellInputError
    naming the file and the problem."""
    path = Path(path)
    if not path.is_file():
        raise CellInputError(path, "scenario file not found")
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path),
                                   defaults=Scenario())
    except Exception as e:  # yaml_load_typed raises several types.
        raise CellInputError(path, f"cannot load the scenario: "
                             f"{explain_load_error(path, e)}") from None
    scenario.source = str(path.resolve())
    for override in overrides:
        scenario = apply_override(scenario, override, path)
    validate(scenario, path)
    return scenario


def recorded_scenario(recording, path, overrides=()):
    """The scenario stored in a log (a logs.replay.Recording), with
    `overrides` as load_scenario's."""
    if not recording.scenario_yaml:
        raise CellInputError(path, "the log holds no scenario; give one with "
                             "--scenario")
    try:
        scenario = yaml_load_typed(schema=Scenario,
                                   data=recording.scenario_yaml,
                                   defaults=Scenario())
    except Exception as e:  # yaml_load_typed raises several types.
        raise CellInputError(path, "cannot load the log's scenario: " +
                             explain_load_error(
                                 path, e, text=recording.scenario_yaml)
                             ) from None
    for override in overrides:
        scenario = apply_override(scenario, override, path)
    validate(scenario, path)
    return scenario


def apply_override(scenario, override, path="<command line>"):
    """Applies one "dotted.field=value" override (value parsed as YAML)."""
    if "=" not in override:
        raise CellInputError(path, f"override {override!r} is not "
                             "field=value")
    key, value = override.split("=", 1)
    try:
        parsed = safe_load(value)
    except Exception as e:
        raise CellInputError(path, f"override {override!r}: {e}") from None
    nested = _nested_override(scenario, key.strip().split("."), parsed,
                              override, path)
    source = scenario.source
    try:
        result = yaml_load_typed(schema=Scenario, data=json.dumps(nested),
                                 defaults=scenario)
    except Exception as e:
        problem = _first_problem(Scenario, nested, "") or str(e)
        raise CellInputError(path, f"override {override!r}: "
                             f"{' '.join(problem.split())}") from None
    result.source = source
    return result


def _nested_override(scenario, parts, value, override, path):
    """The override as the nested data yaml_load_typed reads. A part that
    is a number indexes a list (kinects.0.look_at=[...]): that list is
    given whole, the scenario's own with the one element changed."""
    index = next((k for k, part in enumerate(parts) if part.isdigit()),
                 None)
    if index is not None:
        current = safe_load(dump_scenario(scenario))
        for part in parts[:index]:
            current = current.get(part) if isinstance(current, dict) \
                else None
        position = int(parts[index])
        if not isinstance(current, list) or position >= len(current):
            raise CellInputError(path, f"override {override!r}: "
                                 f"{'.'.join(parts[:index])} has no "
                                 f"element {position}")
        element = current[position]
        if index + 1 < len(parts):
            target = element
            for part in parts[index + 1:-1]:
                target = target.setdefault(part, {})
            target[parts[-1]] = value
        else:
            element = value
        current[position] = element
        value, parts = current, parts[:index]
    for part in reversed(parts):
        value = {part: value}
    return value


def dump_scenario(scenario):
    """The scenario as YAML text (for logs and summaries)."""
    return yaml_dump_typed(scenario)


def sensor_extrinsics(scenario):
    """X_WC of each Kinect as the fusion should use it: from the
    calibration file if the scenario names one, else the nominal poses."""
    return load_extrinsics(scenario.resolve(scenario.fusion.extrinsics_file),
                           scenario.kinects)
