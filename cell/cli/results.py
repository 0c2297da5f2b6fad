"""The one document every `--json` writes: which schema and version, the
command, the scenario, the span that was asked for, the units, and the
command's results, each run as the same summary object (RunSummary's
fields; every count of episodes as {count, seconds}). The JSON Schema of
it is result.schema.json beside this module (docs/results.md)."""

import json
from pathlib import Path

SCHEMA_NAME = "hrc-cell-result"
SCHEMA_VERSION = 3
SCHEMA_FILE = Path(__file__).with_name("result.schema.json")
UNITS = {
    "time": "s", "distance": "m", "speed": "m/s",
    "joint_speed": "rad/s", "mass": "kg", "angle": "deg",
    "force": "N", "pressure": "N/cm^2", "energy": "J",
}


def scenario_reference(scenario):
    """{path, name} of a loaded scenario (path None when it came from a
    log)."""
    return {"path": scenario.source or None, "name": scenario.name}


def requested(cycles=None, duration=None, wall_time=None):
    """What the run was asked for: cycles, simulated seconds, or (real
    time) wall-clock seconds; None where not asked."""
    return {"cycles": cycles, "duration": duration, "wall_time": wall_time}


def result_document(command, scenario, span, **results):
    """The document of `command` (its scenario reference, the span it was
    asked for: requested()) holding `results` (summary=..., runs=...,
    faults=...)."""
    return {"schema": {"name": SCHEMA_NAME, "version": SCHEMA_VERSION},
            "command": command, "scenario": scenario, "requested": span,
            "units": UNITS, **results}


def load_schema():
    """The committed JSON Schema of the document (a dict)."""
    return json.loads(SCHEMA_FILE.read_text())
