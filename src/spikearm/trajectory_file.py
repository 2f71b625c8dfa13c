"""Trajectory files (TOML) → JointTasks: per joint its range, C, F, offset and points as cells or degrees.

    [defaults]            # optional, for every joint
    coarse = 4
    fine = 4
    offset = 1

    [[joint]]
    name = "J1"
    range_deg = [-60, 60]
    points = [0, 3, 1, 2]          # coarse cell indices ...

    [[joint]]
    name = "J2"
    points_deg = [-20.0, 25.0]     # ... or angles, snapped to the nearest cell centre (with a warning)
    comparator_shunt_gain = [0, 18]  # optional: its chip's tuned DESC_IGAIN_P (`spikearm tune`)
    redundancy = 2                 # optional (also in [defaults]): copies per AND unit
"""

import tomllib
import warnings

from .loop import JointTask
from .robot import joints as J

KEYS = {"name", "range_deg", "points", "points_deg", "coarse", "fine", "offset", "fine_threshold", "start_deg",
        "comparator_shunt_gain", "redundancy"}
DEFAULT_KEYS = {"coarse", "fine", "offset", "fine_threshold", "redundancy"}


def snap_deg(task_kwargs: dict, joint: J.Joint, points_deg, where: str) -> list:
    """Angles → coarse cells of the task's range; warns for every angle not on a cell centre."""
    probe = JointTask(joint, (0,), **{k: v for k, v in task_kwargs.items() if k != "start_deg"})
    lo, hi = probe.range_deg
    cells = []
    for a in points_deg:
        if not isinstance(a, (int, float)) or isinstance(a, bool):
            raise ValueError(f"{where}: point {a!r} is not a number of degrees")
        if not lo <= a <= hi:
            raise ValueError(f"{where}: point {a:g}° is outside the range [{lo:g}, {hi:g}]°; "
                             f"move it inside or widen range_deg")
        cell = probe.cell_of_deg(a)
        centre = probe.cell_centre_deg(cell)
        if abs(centre - a) > 1e-6:
            warnings.warn(f"{where}: {a:g}° snapped to cell {cell} (centre {centre:g}°)", stacklevel=2)
        cells.append(cell)
    return cells


def load(path, redundancy=1) -> list:
    """The JointTasks of a trajectory file, validated (clear errors name the joint and key); a joint
    without its own `redundancy` (nor one in [defaults]) gets `redundancy` copies per AND unit."""
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except FileNotFoundError:
        raise ValueError(f"trajectory file {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"trajectory file {str(path)!r} is not valid TOML: {err}") from None
    defaults = doc.get("defaults", {})
    unknown = set(defaults) - DEFAULT_KEYS
    if unknown:
        raise ValueError(f"{path}: unknown [defaults] keys {sorted(unknown)}; allowed: {sorted(DEFAULT_KEYS)}")
    entries = doc.get("joint")
    if not isinstance(entries, list) or not entries:
        raise ValueError(f"{path}: no [[joint]] tables; give one per joint with name and points")
    tasks = []
    for k, entry in enumerate(entries):
        where = f"{path}: joint #{k + 1}"
        unknown = set(entry) - KEYS
        if unknown:
            raise ValueError(f"{where}: unknown keys {sorted(unknown)}; allowed: {sorted(KEYS)}")
        if "name" not in entry:
            raise ValueError(f"{where}: missing name (J1..J6)")
        joint = J.joint(entry["name"])
        where = f"{path}: {joint.name}"
        kwargs = {"redundancy": redundancy, **defaults,
                  **{key: entry[key] for key in entry if key not in ("name", "points", "points_deg")}}
        if "range_deg" in kwargs:
            kwargs["range_deg"] = tuple(kwargs["range_deg"])
        if ("points" in entry) == ("points_deg" in entry):
            raise ValueError(f"{where}: give exactly one of points (cells) or points_deg (angles)")
        points = entry["points"] if "points" in entry else snap_deg(kwargs, joint, entry["points_deg"], where)
        if not isinstance(points, list):
            raise ValueError(f"{where}: points must be a list, got {points!r}")
        tasks.append(JointTask(joint, tuple(points), **kwargs))
    return tasks
