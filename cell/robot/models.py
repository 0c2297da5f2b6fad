"""Loads the cell's models (robot, gripper, table, stations, cubes) into a
MultibodyPlant from Drake model directives, with clear errors."""

import dataclasses
from pathlib import Path

from pydrake.multibody.parsing import (
    LoadModelDirectives,
    Parser,
    ProcessModelDirectives,
)

from cell.core.errors import CellInputError

MODELS_DIR = Path(__file__).resolve().parents[2] / "models"
PACKAGE_NAME = "hrc_cell"
DEFAULT_DIRECTIVES = f"package://{PACKAGE_NAME}/cell.dmd.yaml"
STATION_NAMES = ("a", "b", "c", "A", "B", "C")
ROBOT_INSTANCE = "ur3"
GRIPPER_INSTANCE = "gripper"


@dataclasses.dataclass(frozen=True)
class CellModels:
    """What the rest of the cell needs to know about the loaded models."""

    ur3: object                 # ModelInstanceIndex of the arm
    gripper: object             # ModelInstanceIndex of the gripper


def resolve_path(url):
    """Resolves a package://hrc_cell/... URL or a plain path to a Path."""
    prefix = f"package://{PACKAGE_NAME}/"
    if url.startswith(prefix):
        return MODELS_DIR / url[len(prefix):]
    return Path(url)


def make_parser(plant):
    """A Parser that knows the hrc_cell package (our models/ folder)."""
    parser = Parser(plant)
    parser.package_map().Add(PACKAGE_NAME, str(MODELS_DIR))
    return parser


def add_cell_models(plant, directives=DEFAULT_DIRECTIVES):
    """Adds every model of the directives file to an unfinalized plant.

    Raises CellInputError naming the file when it is missing or does not
    parse, or when it lacks the robot, the gripper or a station.
    """
    path = resolve_path(directives)
    if not path.is_file():
        raise CellInputError(path, "model directives file not found")
    parser = make_parser(plant)
    try:
        ProcessModelDirectives(LoadModelDirectives(str(path)), plant, parser)
    except Exception as e:  # Drake raises RuntimeError/ValueError variants.
        raise CellInputError(path, f"cannot load model directives: {e}") \
            from None
    for name in (ROBOT_INSTANCE, GRIPPER_INSTANCE) + tuple(
            f"station_{s}" for s in STATION_NAMES) + tuple(
            f"cube_{s}" for s in "ABC"):
        if not plant.HasModelInstanceNamed(name):
            raise CellInputError(path, f"no model instance named '{name}'")
    return CellModels(
        ur3=plant.GetModelInstanceByName(ROBOT_INSTANCE),
        gripper=plant.GetModelInstanceByName(GRIPPER_INSTANCE),
    )


@dataclasses.dataclass(frozen=True)
class StationLayout:
    """Where the stations are, read from the plant (the directives are the
    one source of truth).

    slots: station name -> centre of its plate's top face in W (3,).
    cube_edges: "A", "B", "C" -> the edge of the cube that station (and
    its pick-zone twin a, b, c) holds [m].
    """

    slots: dict
    cube_edges: dict

    def cube_top(self, station):
        """Centre of the top face of the cube stored at `station`."""
        return self.slots[station] + [0.0, 0.0,
                                      self.cube_edges[station.upper()]]


def station_layout(plant):
    """The StationLayout of a finalized plant, at its default context."""
    context = plant.CreateDefaultContext()
    slots = {}
    for name in STATION_NAMES:
        instance = plant.GetModelInstanceByName(f"station_{name}")
        frame = plant.GetFrameByName("slot", instance)
        slots[name] = frame.CalcPoseInWorld(context).translation().copy()
    edges = {}
    for name in "ABC":
        cube = plant.GetModelInstanceByName(f"cube_{name}")
        top = plant.GetFrameByName("top", cube).CalcPoseInWorld(context)
        bottom = plant.GetFrameByName("bottom", cube).CalcPoseInWorld(context)
        edges[name] = float(top.translation()[2] - bottom.translation()[2])
    return StationLayout(slots, edges)
