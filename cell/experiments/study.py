"""A study: many randomized trials of a scenario. The study file names the
base scenario, the number of trials, a seed, distributions over any
scenario fields, an optional grid, and how long each trial runs. A trial
is a pure function of (study, trial number): its grid cell, its draws and
its scenario seed all come from them, so it gives the same result on any
engine and any number of workers."""

import copy
import dataclasses
import hashlib
import itertools
import math
from pathlib import Path
import time

import numpy as np
from pydrake.common.yaml import yaml_load_typed

from cell.assembly.scenario import (
    Scenario,
    apply_override,
    dump_scenario,
    explain_load_error,
    load_scenario,
    validate,
)
from cell.assembly.simulation import simulate
from cell.core.errors import CellInputError
from cell.robot.models import resolve_path

DISTRIBUTIONS = ("normal", "uniform", "choice")
# What every trial reports, beside its number, seed and drawn values.
METRICS = {
    "cycles_completed": "int64", "mean_cycle_time": "float64",
    "min_clearance": "float64", "min_separation": "float64",
    "contacts_while_moving": "int64", "ssm_violations": "int64",
    "protective_stops": "int64", "protective_stop_time": "float64",
    "fail_closed_time": "float64", "max_path_deviation": "float64",
    "moving_share": "float64", "task_progress": "int64",
    "true_ssm_violations": "int64", "unknown_while_moving": "int64",
    "contacts_above_limits": "int64", "relative_speed_above_limits": "int64",
    "head_contacts": "int64", "hands_tracked_share": "float64",
    "wall_time": "float64", "error": "string",
}
# Every contact of a trial, judged against ISO/TS 15066 Annex A
# (cell/task/contacts.py), in its row's "contacts" list: where and when,
# its class, the robot's and the relative speed, what the region allows;
# within_limits and relative_within_limits are null where the robot never
# moved into the body.
CONTACT_FIELDS = {
    "time": "float64", "end": "float64", "body_capsule": "string",
    "robot_capsule": "string", "region": "string", "class": "string",
    "robot_driven": "bool_", "peak_relative_speed": "float64",
    "robot_speed": "float64", "penetration": "float64",
    "pressed": "float64", "energy": "float64", "force": "float64",
    "pressure": "float64", "speed_limit": "float64",
    "energy_limit": "float64", "force_limit": "float64",
    "pressure_limit": "float64", "robot_mass": "float64",
    "within_limits": "bool_", "relative_within_limits": "bool_",
}


@dataclasses.dataclass
class Distribution:
    """One randomized scenario field (an entry of `randomize:`)."""

    # The dotted scenario field, e.g. operator.stature.
    field: str = ""
    distribution: str = "uniform"
    # normal: mean and std; uniform: low and high; normal within bounds:
    # redrawn until it falls in [low, high] (both needed).
    mean: float = 0.0
    std: float = 0.0
    low: float = -math.inf
    high: float = math.inf
    # choice: the values as YAML text, drawn with equal probability.
    values: list[str] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class GridAxis:
    """One grid axis (an entry of `grid:`): a field and its values (YAML
    text); every trial runs in one cell of the grid, in turn. implies:
    overrides ("field=value") that a value brings with it, e.g. the
    shield's braking and speed policy with `safety.mode: pfl`."""

    field: str = ""
    values: list[str] = dataclasses.field(default_factory=list)
    implies: dict[str, list[str]] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class Study:
    """A study file."""

    # The base scenario, relative to the study file.
    scenario: str = ""
    trials: int = 100
    seed: int = 0
    # Each trial runs this many cycles; duration > 0 [s] ends it after
    # that much simulated time even if they are not done (SSM trials that
    # crawl, short test studies).
    cycles: int = 1
    duration: float = 0.0
    randomize: list[Distribution] = dataclasses.field(default_factory=list)
    grid: list[GridAxis] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class LoadedStudy:
    """A study with its base scenario's text (what a worker needs; no file
    is read on the worker) and a fingerprint of the files it is made of
    (the study, the scenario, the scenario's model directives)."""

    study: Study
    scenario_yaml: str
    scenario_source: str
    fingerprint: str
    path: str
    # A digest of the scenario's and its models' files alone.
    sources: str = ""

    def cell_fingerprints(self):
        """A fingerprint of each grid cell's trials: what they are made of
        (the scenario's and its models' files, the study's seed, cycles,
        duration and draws, the grid's shape, the cell's values and what
        they imply; not where the files are), so that a change to one
        cell leaves the others' results standing."""
        study = self.study
        shared = repr((self.sources, study.seed, study.cycles,
                       study.duration, study.randomize,
                       [(axis.field, axis.values) for axis in study.grid]))
        return [hashlib.sha256((shared + repr((cell, self.implied(cell))))
                               .encode()).hexdigest()
                for cell in self.cells()]

    def cells(self):
        """The grid's cells: tuples of (field, value text)."""
        axes = [[(axis.field, v) for v in axis.values]
                for axis in self.study.grid]
        return list(itertools.product(*axes)) or [()]

    def select_cells(self, selection):
        """The indices of the grid cells that match every "field=value" of
        `selection` (all cells for none); raises CellInputError for a
        field that is not a grid axis or a value that is not one of its
        values."""
        axes = {axis.field: axis.values for axis in self.study.grid}
        wanted = {}
        for text in selection:
            field, _, value = text.partition("=")
            if field not in axes:
                raise CellInputError(self.path, f"--cell {text}: "
                                     f"{field!r} is not a grid field ("
                                     f"{', '.join(axes) or 'no grid'})")
            if value not in axes[field]:
                raise CellInputError(self.path, f"--cell {text}: {value!r} "
                                     f"is not one of {axes[field]}")
            wanted[field] = value
        return [i for i, cell in enumerate(self.cells())
                if all(dict(cell)[f] == v for f, v in wanted.items())]

    def implied(self, cell):
        """The overrides a grid cell's values bring with them."""
        return [override for axis, (_, value) in zip(self.study.grid, cell)
                for override in axis.implies.get(value, [])]

    def columns(self):
        """The drawn and grid columns, in file order."""
        return [d.field for d in self.study.randomize] + \
            [axis.field for axis in self.study.grid]


def _check_study(study, path):
    def fail(field, problem):
        raise CellInputError(path, f"{field}: {problem}")
    if not study.scenario:
        fail("scenario", "names no base scenario")
    if study.trials < 1:
        fail("trials", "must be at least 1")
    if study.cycles < 1:
        fail("cycles", "must be at least 1")
    if not study.duration >= 0:
        fail("duration", "must be zero (run the cycles) or positive")
    seen = set()
    entries = [(f"randomize[{i}]", d) for i, d in enumerate(study.randomize)]
    entries += [(f"grid[{i}]", g) for i, g in enumerate(study.grid)]
    for where, entry in entries:
        if not entry.field:
            fail(f"{where}.field", "is empty")
        if entry.field in seen:
            fail(f"{where}.field", f"{entry.field} is randomized twice")
        seen.add(entry.field)
    for i, d in enumerate(study.randomize):
        where = f"randomize[{i}]"
        if d.distribution not in DISTRIBUTIONS:
            fail(f"{where}.distribution", f"must be one of {DISTRIBUTIONS}"
                 f", not {d.distribution!r}")
        if d.distribution == "uniform" and not (
                math.isfinite(d.low) and math.isfinite(d.high) and
                d.low < d.high):
            fail(where, "a uniform distribution needs finite low < high")
        if d.distribution == "normal" and not (
                math.isfinite(d.mean) and d.std > 0 and d.low < d.high and
                d.low <= d.mean <= d.high):
            fail(where, "a normal distribution needs a finite mean, std > 0"
                 " and low <= mean <= high")
        if d.distribution == "choice" and not d.values:
            fail(f"{where}.values", "a choice needs values")
    for i, axis in enumerate(study.grid):
        if not axis.values:
            fail(f"grid[{i}].values", "a grid axis needs values")
        for value in axis.implies:
            if value not in axis.values:
                fail(f"grid[{i}].implies", f"{value!r} is not one of the "
                     f"axis's values {axis.values}")


def load_study(path):
    """Loads and checks a study file and its base scenario; raises
    CellInputError naming the file and the field."""
    path = Path(path)
    if not path.is_file():
        raise CellInputError(path, "study file not found")
    try:
        study = yaml_load_typed(schema=Study, filename=str(path),
                                defaults=Study())
    except Exception as e:  # yaml_load_typed raises several types.
        raise CellInputError(path, "cannot load the study: " +
                             explain_load_error(path, e, Study)) from None
    _check_study(study, path)
    scenario_path = (path.parent / study.scenario).resolve()
    try:
        scenario = load_scenario(scenario_path)
    except CellInputError as e:
        raise CellInputError(path, f"scenario: {e}") from None
    text = dump_scenario(scenario)
    loaded = LoadedStudy(study, text, str(scenario_path), "", str(path))
    # Every field and value must apply to the scenario: checked here,
    # once, with the value the study would draw first.
    for field, value in _first_values(loaded):
        try:
            apply_override(scenario, f"{field}={value}", path)
        except CellInputError as e:
            raise CellInputError(path, f"{field}: {e.problem}") from None
    for i, axis in enumerate(study.grid):
        for override in itertools.chain(*axis.implies.values()):
            try:
                apply_override(copy.deepcopy(scenario), override, path)
            except CellInputError as e:
                raise CellInputError(path, f"grid[{i}].implies: "
                                     f"{e.problem}") from None
    # The files the study is made of: the study, its scenario and the
    # scenario's models. What the code makes of them (the defaults, the
    # cell) is checked when a study resumes (study_runner.run_study).
    directives = resolve_path(scenario.resolve(scenario.model_directives))
    sources = scenario_path.read_bytes() + Path(directives).read_bytes()
    return dataclasses.replace(
        loaded, fingerprint=hashlib.sha256(
            path.read_bytes() + sources).hexdigest(),
        sources=hashlib.sha256(sources).hexdigest())


def _first_values(loaded):
    for d in loaded.study.randomize:
        if d.distribution == "choice":
            yield d.field, d.values[0]
        elif d.distribution == "uniform":
            yield d.field, repr((d.low + d.high) / 2)
        else:
            yield d.field, repr(d.mean)
    for field, value in loaded.cells()[0]:
        yield field, value


def _draw(distribution, rng):
    """One value of a distribution: a float, or the YAML text of a
    choice."""
    d = distribution
    if d.distribution == "choice":
        return d.values[int(rng.integers(len(d.values)))]
    if d.distribution == "uniform":
        return float(rng.uniform(d.low, d.high))
    for _ in range(1000):
        value = float(rng.normal(d.mean, d.std))
        if d.low <= value <= d.high:
            return value
    return float(np.clip(d.mean, d.low, d.high))


def trial_values(loaded, trial):
    """The trial's scenario seed and its values {field: value} (drawn
    values as floats or YAML text, grid values as YAML text)."""
    rng = np.random.default_rng([loaded.study.seed, 500, trial])
    seed = int(rng.integers(2**31))
    values = {d.field: _draw(d, rng) for d in loaded.study.randomize}
    values.update(dict(trial_cell(loaded, trial)))
    return seed, values


def trial_cell(loaded, trial):
    """The grid cell a trial runs in: ((field, value text), ...)."""
    cells = loaded.cells()
    return cells[trial % len(cells)]


def trial_scenario(loaded, trial):
    """The trial's Scenario (validated)."""
    seed, values = trial_values(loaded, trial)
    scenario = yaml_load_typed(schema=Scenario, data=loaded.scenario_yaml,
                               defaults=Scenario())
    scenario.source = loaded.scenario_source
    scenario.seed = seed
    scenario.cycles = loaded.study.cycles
    for field, value in values.items():
        text = value if isinstance(value, str) else repr(value)
        scenario = apply_override(scenario, f"{field}={text}", loaded.path)
    for override in loaded.implied(trial_cell(loaded, trial)):
        scenario = apply_override(scenario, override, loaded.path)
    validate(scenario, f"{loaded.path} (trial {trial})")
    return scenario


def run_trial(loaded, trial, log_path=None):
    """Runs one trial; returns its row (a dict of plain values). A trial
    that fails is recorded with its error message, never raised."""
    return run_trial_summary(loaded, trial, log_path)[0]


def run_trial_summary(loaded, trial, log_path=None):
    """Runs one trial; returns (its row, its scenario, its RunSummary), the
    summary None when the trial failed (the row says why)."""
    seed, values = trial_values(loaded, trial)
    row = {"trial": int(trial), "seed": seed}
    row.update({k: (v if isinstance(v, float) else str(v))
                for k, v in values.items()})
    start = time.perf_counter()
    scenario = summary = None
    try:
        scenario = trial_scenario(loaded, trial)
        duration = loaded.study.duration or None
        summary = simulate(scenario, duration=duration,
                           log_path=log_path).summary
        row.update(trial_metrics(summary))
        row["error"] = None
    except Exception as e:  # Every failure is a result of the study.
        row.update({k: (0 if kind == "int64" else math.nan)
                    for k, kind in METRICS.items()})
        row["error"] = f"{type(e).__name__}: {e}"
    row["wall_time"] = time.perf_counter() - start
    return row, scenario, summary


def trial_metrics(summary):
    """A trial's row from its RunSummary: the METRICS it measured, and its
    contacts (CONTACT_FIELDS of each)."""
    return {
        "cycles_completed": len(summary.cycles),
        "mean_cycle_time": float(summary.mean_cycle_time),
        "min_clearance": float(summary.min_clearance),
        "min_separation": float(summary.min_separation),
        "contacts_while_moving": int(summary.contacts_while_moving["count"]),
        "ssm_violations": int(summary.ssm_violations["count"]),
        "protective_stops": summary.protective_stops["count"],
        "protective_stop_time": summary.protective_stops["seconds"],
        "fail_closed_time": summary.fail_closed_stops["seconds"],
        "max_path_deviation": float(summary.max_path_deviation),
        "moving_share": float(summary.moving_share),
        "task_progress": int(summary.task_progress),
        "true_ssm_violations": int(summary.true_ssm_violations["count"]),
        "unknown_while_moving": int(summary.unknown_while_moving["count"]),
        "contacts_above_limits": int(
            summary.contacts_above_limits["count"]),
        "relative_speed_above_limits": int(
            summary.relative_speed_above_limits["count"]),
        "head_contacts": int(summary.head_contacts["count"]),
        "hands_tracked_share": float(summary.hands_tracked_share),
        "contacts": [{name: c[name] for name in CONTACT_FIELDS}
                     for c in summary.contacts],
    }
