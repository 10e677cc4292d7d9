"""The options of a run, described once: every field of `RunOptions` is an option of
`ccdyn simulate` (a flag), a key of a robot file (docs/robot-files.md), or both, and its
metadata says everything each of them needs. From these fields come

- the flags of `ccdyn simulate` (`add_flags`: flag, help text with its unit, parser with its
  limits, choices, default),
- the robot-file schema (`robot_keys`, `table_keys`, `top_level_keys`, `read_robot_options`,
  `key_of_error`, used by files/robotfile.py to read a file and to name the key of a bad
  value) and what `to_file` writes (`robot_file_lines`),
- the run-folder name and the figures' titles (`run_parts`: the options that differ from the
  defaults, in the fields' order).

So a new option or robot-file key is one new field here (and, for a flag, the code in
cli/simulate_case.py's run_case that acts on it; for a robot-file key, the Robot
constructor's keyword of the same name). The fields' order is the order of the flags in
`ccdyn simulate --help`, of the keys in a written robot file and of the parts of a run's
folder name.
"""
import argparse
import dataclasses
import math
from pathlib import Path

import numpy as np

#: The simulated time of a run when the command line names none (s).
DEFAULT_DURATION = 2.0
#: The longest `ccdyn simulate --duration` (s): its output, one sample per ms, is limited to
#: a million samples (simulate's MAX_DEFAULT_DURATION; core/validation.py, MAX_SAMPLES).
MAX_DURATION = 1000.0
#: How long a run must take before `ccdyn simulate` shows its progress line (s).
PROGRESS_AFTER = 1.0


# ---- parsers of flag values (argparse types: the limits in the message) -------------------
def number(kind, minimum, inclusive, unit="", maximum=None):
    """An argparse type: a finite float (or int) >= minimum (> minimum when not inclusive)
    and, if given, <= maximum."""
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            value = None
        ok = value is not None and math.isfinite(value) and (
            value >= minimum if inclusive else value > minimum) and (
            maximum is None or value <= maximum)
        if not ok:
            bound = f">= {minimum:g}" if inclusive else f"> {minimum:g}"
            bound += f" and <= {maximum:g}" if maximum is not None else ""
            what = "an integer" if kind is int else "a finite number"
            raise argparse.ArgumentTypeError(f"must be {what} {bound}{unit}, got {text!r}")
        return value
    return parse


def _finite_list(text):
    """The comma-separated numbers of text, or [] when any is not a finite number."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        return []
    return values if all(math.isfinite(v) for v in values) else []


def vector3(text):
    """An argparse type: FX,FY,FZ, three finite numbers."""
    values = _finite_list(text)
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected FX,FY,FZ (three finite numbers, N), got "
                                         f"{text!r}")
    return values


def point_load(text):
    """An argparse type: S,FX,FY,FZ[,MX,MY,MZ], a station (m of rest arc length from the
    base, >= 0) and a force (N), optionally a moment (N m), world frame."""
    values = _finite_list(text)
    if len(values) not in (4, 7) or values[0] < 0:
        raise argparse.ArgumentTypeError(
            f"expected S,FX,FY,FZ or S,FX,FY,FZ,MX,MY,MZ (finite numbers: the station S >= 0 "
            f"in m of rest arc length from the base, the force in N, the moment in N m, world "
            f"frame), got {text!r}")
    return values


#: --obstacle KIND:V1,V2,...: the numbers of each kind (and the optional last one)
OBSTACLE_FORMS = {"plane": ("PX,PY,PZ,NX,NY,NZ", (6,)), "sphere": ("CX,CY,CZ,R", (4,)),
                  "cylinder": ("PX,PY,PZ,AX,AY,AZ,R[,LENGTH]", (7, 8)),
                  "tube": ("PX,PY,PZ,AX,AY,AZ,R", (7,))}


def make_obstacle(kind, values):
    """The obstacle of an --obstacle flag's kind and numbers (model/contact/obstacles.py)."""
    from ..model.contact.obstacles import OBSTACLES
    v = list(values)
    if kind == "plane":
        return OBSTACLES[kind](point=v[:3], normal=v[3:6])
    if kind == "sphere":
        return OBSTACLES[kind](center=v[:3], radius=v[3])
    extra = {"length": v[7]} if len(v) == 8 else {}
    return OBSTACLES[kind](point=v[:3], axis=v[3:6], radius=v[6], **extra)


def obstacle(text):
    """An argparse type: plane:PX,PY,PZ,NX,NY,NZ | sphere:CX,CY,CZ,R |
    cylinder:PX,PY,PZ,AX,AY,AZ,R[,LENGTH] | tube:PX,PY,PZ,AX,AY,AZ,R (m, world frame): (kind,
    numbers), checked by making the obstacle (make_obstacle)."""
    kind, _, rest = text.partition(":")
    forms = " | ".join(f"{k}:{form}" for k, (form, _) in OBSTACLE_FORMS.items())
    values = _finite_list(rest)
    if kind not in OBSTACLE_FORMS or len(values) not in OBSTACLE_FORMS[kind][1]:
        raise argparse.ArgumentTypeError(f"expected {forms} (finite numbers, m, world frame), "
                                         f"got {text!r}")
    try:
        make_obstacle(kind, values)
    except (TypeError, ValueError) as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: {exc}") from None
    return kind, tuple(values)


def tensions(text):
    """An argparse type: T1,T2,..., one or more finite numbers."""
    values = _finite_list(text)
    if not values:
        raise argparse.ArgumentTypeError(f"expected T1,T2,... (finite numbers, N, one per "
                                         f"tendon), got {text!r}")
    return values


# ---- how a field is described ----------------------------------------------------------
def option(default=None, *, flag=None, help=None, parse=None, choices=None, metavar=None,
           switch=None, key=None, write=None, folder=None, repeat=False):
    """A field of RunOptions. default: the flag's default (None: not named, so the robot's
    or the case's own value holds). flag: the `ccdyn simulate` option ("--tip-mass"), with
    help (the text, its unit and its default), parse (the argparse type, with its limits),
    choices, metavar; switch: for a flag without a value, the value it sets; repeat: the flag
    may be given several times (its value: the list of the parsed values).
    key: the robot-file key ("coordinates", or "tip.mass" for a key of the [tip] table),
    which the Robot constructor takes as the keyword of the field's name; write(robot): the
    value to_file writes (default: the robot's attribute of the field's name). folder(value,
    case): None when the value is the default, else (folder part, title phrase) of the run's
    folder name and figure titles."""
    return dataclasses.field(default=default, metadata=dict(
        flag=flag, help=help, parse=parse, choices=choices, metavar=metavar, switch=switch,
        key=key, write=write, folder=folder, repeat=repeat))


def _floats(value):
    """A robot's array as TOML-ready nested lists of floats (a scalar as a float)."""
    return np.asarray(value, dtype=float).tolist()


def _arcs_text(arcs):
    return "-".join(str(k) for k in arcs) if np.ndim(arcs) else str(arcs)


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """Every option of a `ccdyn simulate` run: the command's flags and the robot-file keys
    (each field's metadata: see `option`). The values of a run are these fields by name:
    run_case's keywords, the Robot constructor's keywords for the robot-file keys."""
    robot_file: object = option(
        flag="--robot", metavar="FILE",
        help="a TOML robot file (default: the paper's robot, which "
             "ccdyn_gen/files/robots/paper.toml describes)",
        folder=lambda v, case: (Path(v).stem, f"robot {Path(v).name}"))
    backend: str = option(
        "c", flag="--backend", choices=("c", "numpy"),
        help="c (default: compiled kernels, CVODE) or numpy (no compiler; slower)",
        folder=lambda v, case: None if v == "c" else (v, f"{v} backend"))
    arcs: object = option(
        flag="--arcs", parse=number(int, 1, True), metavar="K", key="arcs",
        help="constant-curvature arcs per actuated section (integer >= 1, default 1)",
        write=lambda robot: (list(robot.arcs) if len(set(robot.arcs)) > 1
                             else int(robot.arcs[0])),
        folder=lambda v, case: None if np.max(v) <= 1 else (
            "arcs" + _arcs_text(v), f"{_arcs_text(v)} arcs per section"))
    coordinates: str = option(
        flag="--coordinates", choices=("paper", "bending"), key="coordinates",
        help="the robot's chart: paper (theta, r, phi) or bending (tx, ty, L) "
             "(default: paper; bending for straight-sag and with --arcs > 1)",
        folder=lambda v, case: None if v == case.get("coordinates", "paper") else (
            v, f"{v} chart"))
    damping_model: str = option(
        flag="--damping-model", choices=("paper", "isotropic"), key="damping_model",
        help="paper (damps the curvature's magnitude, Eq. 30; the default) or "
             "isotropic (damps the curvature vector; the default with --arcs > 1)",
        folder=lambda v, case: None if v == "paper" else (v, f"{v} damping"))
    mass_model: str = option(
        flag="--mass-model", choices=("consistent", "paper"), key="mass_model",
        help="consistent (default: each segment keeps its mass M) or paper "
             "(m = M/L, Eq. 5 as printed; for comparison only)",
        folder=lambda v, case: None if v == "consistent" else (f"{v}-mass", f"{v} mass"))
    slice_inertia: str = option(
        flag="--slice-inertia", choices=("none", "disk"), key="slice_inertia",
        help="slices' rotational inertia: none (the paper's A5; the default) or "
             "disk (thin disks of the segment radius; the default with --arcs > 1)",
        folder=lambda v, case: None if v == "none" else (f"{v}-slices", f"{v} slices"))
    gravity: object = option(key="gravity", write=lambda robot: _floats(robot.gravity))
    base_position: object = option(key="base_position",
                                   write=lambda robot: _floats(robot.base_position))
    base_rotation: object = option(key="base_rotation",
                                   write=lambda robot: _floats(robot.base_rotation))
    damping: object = option(
        flag="--damping", parse=number(float, 0, True), metavar="C",
        help="override every section's damping c (N m^3 s, >= 0; default: the "
             "robot's, 0.05 for the paper's; 0: undamped, the summary then prints "
             "the energy error)",
        folder=lambda v, case: (f"damping{v:g}", f"c = {v:g} N m^3 s"))
    tip_mass: object = option(
        flag="--tip-mass", parse=number(float, 0, True, " kg"), metavar="KG", key="tip.mass",
        help="a point payload at the tip in kg (default: none)",
        write=lambda robot: float(robot.tip_mass),
        folder=lambda v, case: (f"tip{v:g}kg", f"tip mass {v:g} kg"))
    tip_offset: object = option(key="tip.offset", write=lambda robot: _floats(robot.tip_offset))
    tip_force: object = option(
        flag="--tip-force", parse=vector3, metavar="FX,FY,FZ",
        help="a constant force at the tip in N, world frame (default: none)",
        folder=lambda v, case: ("force" + ",".join(f"{f:g}" for f in v),
                                "tip force (" + ",".join(f"{f:g}" for f in v) + ") N"))
    point_load: object = option(
        flag="--point-load", parse=point_load, metavar="S,FX,FY,FZ[,MX,MY,MZ]", repeat=True,
        help="a constant force (N) and moment (N m), world frame, at the station S (m of rest "
             "arc length from the base; the tip is the total rest length); repeatable, added "
             "to the robot file's [[loads]] (default: none)",
        folder=lambda v, case: ("load" + "_".join(",".join(f"{x:g}" for x in load)
                                                  for load in v),
                                "loads " + "; ".join(",".join(f"{x:g}" for x in load)
                                                     for load in v)))
    obstacle: object = option(
        flag="--obstacle", parse=obstacle, metavar="KIND:V1,V2,...", repeat=True,
        help="an obstacle the robot touches (m, world frame): plane:PX,PY,PZ,NX,NY,NZ, "
             "sphere:CX,CY,CZ,R, cylinder:PX,PY,PZ,AX,AY,AZ,R[,LENGTH] (a peg) or "
             "tube:PX,PY,PZ,AX,AY,AZ,R (the robot inside it); repeatable, added to the robot "
             "file's [[obstacles]], under its [contact] law (default: none; docs/contact.md)",
        folder=lambda v, case: ("obstacles" + "-".join(kind for kind, _ in v),
                                "obstacles " + ", ".join(kind for kind, _ in v)))
    tension: object = option(
        flag="--tension", parse=tensions, metavar="T1,T2,...",
        help="constant tendon tensions in N (>= 0, one per [[tendons]] table of "
             "the --robot file; default: zero)",
        folder=lambda v, case: ("tension" + ",".join(f"{t:g}" for t in v),
                                "tensions " + ",".join(f"{t:g}" for t in v) + " N"))
    duration: float = option(
        DEFAULT_DURATION, flag="--duration", parse=number(float, 0, False, " s", MAX_DURATION),
        metavar="SECONDS",
        help=f"simulated time in s (at most {MAX_DURATION:g}: one sample per ms; "
             f"default {DEFAULT_DURATION:g})",
        folder=lambda v, case: None if v == DEFAULT_DURATION else (f"{v:g}s", f"{v:g} s"))
    out: str = option(
        "out", flag="--out", metavar="DIR",
        help="output directory (default ./out); the run goes into DIR/RUN/")
    figures: bool = option(
        True, flag="--no-figures", switch=False,
        help="write the trajectory only (default: also curvature.png, "
             "curvature_phi.png, timelapse.png, energy.png)")
    animation: bool = option(
        False, flag="--animation", switch=True,
        help="also write animation.gif (needs pillow; after the summary, 4x slower "
             "than real time at 25 frames/s, about 200 frames for 2 s)")
    # progress: None is simulate's own rule (on a terminal, after a second); ccdyn simulate
    # passes PROGRESS_AFTER instead (cli/simulate.py).
    progress: object = option(
        None, flag="--no-progress", switch=False,
        help=f"no progress lines on stderr (default: shown for runs longer than "
             f"{PROGRESS_AFTER:g} s and for the animation)")


def fields():
    """RunOptions' fields, in order."""
    return dataclasses.fields(RunOptions)


# ---- the command line ----------------------------------------------------------------------
def flag_fields():
    """The fields that are `ccdyn simulate` flags."""
    return [f for f in fields() if f.metadata["flag"]]


def add_flags(parser):
    """Add every flag of RunOptions to an argparse parser; each stores its value under the
    field's name (a switch stores its `switch` value)."""
    for f in flag_fields():
        meta = f.metadata
        if meta["switch"] is not None:
            parser.add_argument(meta["flag"], dest=f.name, default=f.default,
                                action="store_const", const=meta["switch"], help=meta["help"])
            continue
        extra = {k: meta[k] for k in ("choices", "metavar") if meta[k] is not None}
        if meta["parse"] is not None:
            extra["type"] = meta["parse"]
        if meta["repeat"]:
            extra["action"] = "append"
        parser.add_argument(meta["flag"], dest=f.name, default=f.default, help=meta["help"],
                            **extra)


def flag_values(namespace):
    """{field name: value} of every flag in an argparse namespace add_flags filled."""
    return {f.name: getattr(namespace, f.name) for f in flag_fields()}


# ---- the robot file ------------------------------------------------------------------------
#: The robot file's arrays of tables ([[sections]], [[tendons]], [[loads]], [[obstacles]])
#: and the [contact] table (its keys: files/robotfile.py, CONTACT_KEYS), after the other keys.
ARRAYS_OF_TABLES = ("sections", "tendons", "loads", "obstacles", "contact")


def robot_keys():
    """{field name: robot-file key} of every field that is a robot-file key, in order
    ("tip_mass": "tip.mass" for a key of the [tip] table)."""
    return {f.name: f.metadata["key"] for f in fields() if f.metadata["key"]}


def top_level_keys():
    """The keys allowed at the top of a robot file: the plain keys and the tables of
    RunOptions (in the fields' order), then the arrays of tables."""
    keys = [key.split(".")[0] for key in robot_keys().values()]
    return tuple(dict.fromkeys(keys)) + ARRAYS_OF_TABLES


def table_keys(table):
    """The keys allowed in the table [table] of a robot file ("tip": ("mass", "offset"))."""
    return tuple(key.split(".", 1)[1] for key in robot_keys().values()
                 if key.startswith(table + "."))


def read_robot_options(data):
    """{field name: value} of the robot-file keys present in data (the parsed TOML, whose
    keys and tables the caller has checked)."""
    options = {}
    for name, key in robot_keys().items():
        table, _, inner = key.rpartition(".")
        where = data.get(table, {}) if table else data
        if inner in where:
            options[name] = where[inner]
    return options


def key_of_error(message):
    """The robot-file key an error of the Robot constructor is about: the option (or
    "tendons", "loads") named first in its message; "robot" if it names none."""
    keys = {**robot_keys(), "tendons": "tendons", "loads": "loads", "obstacles": "obstacles",
            "contact": "contact", "contact_stations": "contact.stations_per_arc",
            "contact_radius": "contact.radius"}
    found = [(message.find(name), -len(name), name) for name in keys if name in message]
    return keys[min(found)[2]] if found else "robot"


def robot_file_lines(robot, value_text):
    """The lines to_file writes for the robot's options: the top-level keys, then each table
    ([tip]) with its keys. value_text(value) writes a value as TOML."""
    top, tables = [], {}
    for f in fields():
        key = f.metadata["key"]
        if not key:
            continue
        write = f.metadata["write"] or (lambda robot, name=f.name: getattr(robot, name))
        table, _, inner = key.rpartition(".")
        line = f"{inner} = {value_text(write(robot))}"
        (tables.setdefault(table, []) if table else top).append(line)
    for table, lines in tables.items():
        top += ["", f"[{table}]"] + lines
    return top


# ---- the run's folder name --------------------------------------------------------------------
def run_parts(case, values):
    """(folder part, title phrase) of every option in values (field name: value) that
    differs from its default, in the fields' order; values that are None are not named.
    case: the case's own options (a dict, PAPER_CASES[name])."""
    parts = []
    for f in fields():
        folder = f.metadata["folder"]
        value = values.get(f.name, f.default)
        if folder is not None and value is not None:
            part = folder(value, case)
            if part is not None:
                parts.append(part)
    return parts
