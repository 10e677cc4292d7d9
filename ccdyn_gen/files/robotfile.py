"""Robot files: a robot described in TOML (read with the standard library's tomllib).

    coordinates = "bending"        # "paper" | "bending"
    mass_model = "consistent"      # "consistent" | "paper"
    damping_model = "isotropic"    # "paper" | "isotropic"
    slice_inertia = "none"         # "none" (the paper's A5) | "disk" (rotating slices)
    gravity = [0.0, -9.8067, 0.0]
    base_position = [0.0, 0.0, 0.0]
    base_rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    arcs = 1                       # or one integer per section (at most 64 each, 256 in all)
    [tip]
    mass = 0.05                    # kg, a point payload at the tip (0: none)
    offset = [0.0, 0.0, 0.02]      # m, in the tip frame
    [[sections]]                   # one table per actuated section, base to tip
    radius = 0.0325                # R, m
    rest_length = 0.24             # L0, m
    youngs_modulus = 15e6          # E, Pa
    bending_stiffness = 0.25       # K, N m^3 (K = EI L0; or flexural_rigidity = EI, N m^2)
    mass = 0.255                   # M, kg
    damping = 0.05                 # c, N m^3 s (optional, 0: none)
    axial_damping = 0.0            # c_a, N s, Kelvin-Voigt damping of extension (optional)
    [[tendons]]                    # optional: tendons replace the paper's actuators
    end_section = 1                # 0-based: fixed at the tip of this section
    start_section = 0              # runs from the base of this section (optional, 0)
    angle = 1.5708                 # rad, or one per section passed
    offset = 0.02                  # m, or one per section passed
    stiffness = 2000.0             # N/m (optional: a displacement-controlled drive)
    slack_length = 0.48            # m (optional; default the straight rest length)
    [[loads]]                      # optional: constant loads along the backbone
    type = "point"                 # "point": at s | "line": per metre of rest length on [s0, s1]
    s = 0.24                       # m of rest arc length from the base (line: s0, s1)
    force = [0.0, 0.0, -1.0]       # N (line: force_per_length, N/m; optional)
    moment = [0.0, 0.0, 0.0]       # N m (line: moment_per_length, N m/m; optional)
    frame = "world"                # "world" | "body" (the station's frame; optional)
    [[obstacles]]                  # optional: what the robot touches (docs/contact.md)
    type = "plane"                 # "plane" | "sphere" | "cylinder" | "tube"
    point = [0.0, -0.1, 0.0]       # m (sphere: center; cylinder, tube: point, axis, radius;
    normal = [0.0, 1.0, 0.0]       #  cylinder: length, optional)
    [contact]                      # optional: the contact law and stations
    stiffness = 2e5                # k, N/m^p (Contact's fields, each optional)
    exponent = 1.5                 # p
    damping = 1.0                  # b, s/m
    friction = 0.3                 # mu
    slip_velocity = 0.01           # v_s, m/s
    stations_per_arc = 8           # or one per arc (optional; default ceil(L0 / R))
    radius = 0.0325                # m, the robot's radius for contact (optional; R)

Every key is optional except the sections (defaults: the Robot constructor's). A section may
give flexural_rigidity (EI, N m^2) instead of bending_stiffness: K = EI L0 (Segment.from_rod).
Errors name the file, the key and the rule. `ccdyn_gen/files/robots/paper.toml` is the paper's robot (Table 1).
The keys other than the sections' and the tendons' (and the [tip] table's) are the fields of
files/options.py's RunOptions that have a `key`: their reading, the allowed keys and what
to_file writes come from there; a section's keys are Segment's fields, a tendon's Tendon's,
a load's PointLoad's or LineLoad's (model/point_loads.py, TABLE_TYPES; the Robot's loads=).
"""
import dataclasses
import math
from pathlib import Path

from ..model.segment import Segment
from ..model.tendons import Tendon
from ..model import point_loads
from ..model.contact import Contact
from ..model.contact.loads import obstacle_table
from ..model.contact.obstacles import OBSTACLES
from . import options as run_options

PAPER_FILE = Path(__file__).with_name("robots") / "paper.toml"
#: The keys of a [[sections]] table: Segment's fields (those without a default required).
_SECTION = tuple(f.name for f in dataclasses.fields(Segment))
#: The unit comment to_file writes after each section key (docs/model.md's units).
SECTION_UNITS = dict(radius="R, m", rest_length="L0, m", youngs_modulus="E, Pa",
                     bending_stiffness="K, N m^3 (K = EI L0)", mass="M, kg",
                     damping="c, N m^3 s", axial_damping="c_a, N s")
#: The keys of a [[tendons]] table: Tendon's fields (those without a default required).
_TENDON = tuple(f.name for f in dataclasses.fields(Tendon))
#: The keys of the [contact] table: Contact's fields, then the stations and the radius
#: (the Robot's contact_stations, contact_radius).
CONTACT_KEYS = tuple(f.name for f in dataclasses.fields(Contact)) + ("stations_per_arc",
                                                                     "radius")


def _required(cls):
    return sum(f.default is dataclasses.MISSING for f in dataclasses.fields(cls))


def _fail(path, key, rule):
    raise ValueError(f"{path}: {key}: {rule}")


def _check_keys(path, where, table, allowed):
    if not isinstance(table, dict):
        _fail(path, where, "must be a table")
    for key in table:
        if key not in allowed:
            _fail(path, f"{where}{key}" if where else key,
                  f"unknown key (allowed: {', '.join(allowed)})")


def robot_options_from_file(path):
    """(sections, options) of the Robot a TOML file describes."""
    import tomllib
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ValueError(f"{path}: cannot be read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML ({exc})") from None
    except RecursionError:
        raise ValueError(f"{path}: not a robot file (arrays or tables nested too deeply for "
                         f"the TOML reader)") from None
    _check_keys(path, "", data, run_options.top_level_keys())
    sections = data.get("sections")
    if isinstance(sections, list):
        sections = [_stiffness_from_rigidity(path, k, table) for k, table in enumerate(sections)]
    segs = _objects(path, "sections", sections, Segment, _SECTION, _required(Segment),
                    "at least one [[sections]] table is needed")
    for table in run_options.top_level_keys():
        if table in data and run_options.table_keys(table):
            _check_keys(path, f"{table}.", data[table], run_options.table_keys(table))
    options = run_options.read_robot_options(data)
    if "tendons" in data:
        options["tendons"] = _tendons(path, data["tendons"])
    if "loads" in data:
        options["loads"] = _loads(path, data["loads"])
    if "obstacles" in data:
        options["obstacles"] = _obstacles(path, data["obstacles"])
    if "contact" in data:
        options.update(_contact(path, data["contact"]))
    return segs, options, path


def _obstacles(path, tables):
    """The Plane / Sphere / Cylinder / Tube of the [[obstacles]] tables (each with its type)."""
    if not isinstance(tables, list) or not tables:
        _fail(path, "obstacles", "must be one or more [[obstacles]] tables")
    out = []
    for k, table in enumerate(tables):
        if not isinstance(table, dict):
            _fail(path, f"obstacles[{k}]", "must be a table")
        kind = table.get("type")
        if kind not in OBSTACLES:
            _fail(path, f"obstacles[{k}].type", f"must be one of "
                  f"{', '.join(repr(t) for t in OBSTACLES)}, got {kind!r}")
        cls = OBSTACLES[kind]
        keys = tuple(f.name for f in dataclasses.fields(cls))
        rest = {key: value for key, value in table.items() if key != "type"}
        try:
            out.append(_objects(path, "obstacles", [rest], cls, keys, _required(cls), "")[0])
        except ValueError as exc:   # the table's number in the key
            raise ValueError(str(exc).replace(": obstacles[0].", f": obstacles[{k}].", 1)
                             ) from None
    return out


def _contact(path, table):
    """The Robot's contact, contact_stations and contact_radius of the [contact] table."""
    _check_keys(path, "contact.", table, CONTACT_KEYS)
    law = {key: value for key, value in table.items() if key in CONTACT_KEYS[:-2]}
    try:
        contact = Contact(**law)
    except (TypeError, ValueError) as exc:
        key = next((key for key in law if f"Contact.{key}" in str(exc)), "")
        _fail(path, f"contact.{key}", str(exc).replace(f"Contact.{key} ", ""))
    return {"contact": contact, "contact_stations": table.get("stations_per_arc"),
            "contact_radius": table.get("radius")}


def _stiffness_from_rigidity(path, k, table):
    """A section table with flexural_rigidity (EI, N m^2) as one with bending_stiffness
    K = EI L0 (N m^3); other tables unchanged."""
    if not isinstance(table, dict) or "flexural_rigidity" not in table:
        return table
    where = f"sections[{k}]."
    table = dict(table)
    rigidity = table.pop("flexural_rigidity")
    if "bending_stiffness" in table:
        _fail(path, where + "flexural_rigidity", "give bending_stiffness (K, N m^3) or "
              "flexural_rigidity (EI, N m^2; K = EI L0), not both")
    from ..core import validation
    try:
        rigidity = validation.positive_parameter("Segment", "flexural_rigidity", rigidity)
        rest_length = validation.positive_parameter("Segment", "rest_length",
                                                    table.get("rest_length", 1.0))
    except (TypeError, ValueError) as exc:
        key = "flexural_rigidity" if "flexural_rigidity" in str(exc) else "rest_length"
        _fail(path, where + key, str(exc).replace(f"Segment.{key} ", ""))
    if "rest_length" in table:
        table["bending_stiffness"] = rigidity * rest_length
    return table


def _tendons(path, tables):
    return _objects(path, "tendons", tables, Tendon, _TENDON, _required(Tendon),
                    "must be one or more [[tendons]] tables")


def _loads(path, tables):
    """The PointLoad / LineLoad of the [[loads]] tables (each with its type)."""
    if not isinstance(tables, list) or not tables:
        _fail(path, "loads", "must be one or more [[loads]] tables")
    out = []
    for k, table in enumerate(tables):
        if not isinstance(table, dict):
            _fail(path, f"loads[{k}]", "must be a table")
        kind = table.get("type")
        if kind not in point_loads.TABLE_TYPES:
            _fail(path, f"loads[{k}].type", f"must be one of "
                  f"{', '.join(repr(t) for t in point_loads.TABLE_TYPES)}, got {kind!r}")
        cls, keys = point_loads.TABLE_TYPES[kind]
        rest = {key: value for key, value in table.items() if key != "type"}
        try:
            out.append(_objects(path, "loads", [rest], cls, keys, 1 if kind == "point" else 2,
                                "")[0])
        except ValueError as exc:   # the table's number in the key
            raise ValueError(str(exc).replace(": loads[0].", f": loads[{k}].", 1)) from None
    return out


def _objects(path, name, tables, cls, keys, n_required, empty):
    """The objects cls(**table) of an array of tables [[name]]: the tables' keys checked
    against keys (the first n_required required), errors naming the table and the key."""
    if not isinstance(tables, list) or not tables:
        _fail(path, name, empty)
    out = []
    for k, table in enumerate(tables):
        where = f"{name}[{k}]."
        _check_keys(path, where, table, keys)
        missing = [key for key in keys[:n_required] if key not in table]
        if missing:
            _fail(path, where + missing[0], f"missing (every {name[:-1]} needs "
                  + ", ".join(keys[:n_required]) + ")")
        try:
            out.append(cls(**table))
        except (TypeError, ValueError) as exc:
            owner = cls.__name__
            key = next((key for key in keys if f"{owner}.{key}" in str(exc)), "")
            _fail(path, where + key, str(exc).replace(f"{owner}.{key} ", ""))
    return out


def read(path):
    """(segments, options, path) of the Robot a TOML file describes: the Segments of its
    sections and the other constructor options. Errors name the file, the key and the rule."""
    return robot_options_from_file(path)


def error_in(path, exc):
    """The ValueError that names the file and the key for an error the Robot constructor
    raised on options read from `path`."""
    message = str(exc)
    return ValueError(f"{path}: {run_options.key_of_error(message)}: {message}")


def _value(v):
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else _fail("robot", "value", "must be finite")
    return str(v)


def to_file(robot, path):
    """Write the robot as TOML; from_file(path) rebuilds it (except the backend)."""
    lines = ["# ccdyn robot file (see docs/robot-files.md)"]
    lines += run_options.robot_file_lines(robot, _value)
    for seg in robot.sections:
        lines += ["", "[[sections]]"] + [
            f"{name} = {_value(float(getattr(seg, name)))}".ljust(31) + f"# {SECTION_UNITS[name]}"
            for name in _SECTION]
    for t in robot.tendons or ():
        lines += ["", "[[tendons]]", f"end_section = {t.end_section}",
                  f"start_section = {t.start_section}"]
        for name in ("angle", "offset"):
            values = [float(v) for v in getattr(t, name)]
            lines.append(f"{name} = {_value(values[0] if len(set(values)) == 1 else values)}")
        lines += [f"{name} = {_value(float(getattr(t, name)))}"
                  for name in ("stiffness", "slack_length") if getattr(t, name) is not None]
    for k, load in enumerate(robot.loads):
        if not load.constant:
            _fail("robot", f"loads[{k}]", "a load given by a function cannot be written to a "
                  "robot file (constant values only)")
        lines += ["", "[[loads]]"] + [f"{key} = {_value(value)}"
                                      for key, value in load.describe().items()]
    for obstacle in robot.obstacles:
        lines += ["", "[[obstacles]]"] + [f"{key} = {_value(value)}"
                                          for key, value in obstacle_table(obstacle).items()]
    law = dataclasses.asdict(robot.contact)
    if robot.obstacles or law != dataclasses.asdict(Contact()) or (
            robot.contact_stations is not None or robot.contact_radius is not None):
        lines += ["", "[contact]"] + [f"{key} = {_value(float(value))}"
                                      for key, value in law.items()]
        per_arc = robot.contact_stations
        if per_arc is not None:
            per_arc = list(per_arc) if isinstance(per_arc, tuple) else per_arc
            lines.append(f"stations_per_arc = {_value(per_arc)}")
        if robot.contact_radius is not None:
            lines.append(f"radius = {_value(float(robot.contact_radius))}")
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)
