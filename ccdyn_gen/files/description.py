"""Robot descriptions: the JSON-able dict a Trajectory keeps of the robot it was computed with."""
import dataclasses

from ..model.robot import Robot
from ..model.segment import Segment

#: Constructor options a description records beyond the segments (when the Robot has them).
_OPTIONS = ("mass_model", "coordinates", "damping_model", "slice_inertia")
#: A Segment's fields, in order: its description is {name: value}, what dataclasses.asdict
#: returns for its float fields without asdict's recursion and deep copies (a quarter of a
#: 1 s simulation's Python time at 16 arcs).
_SEGMENT_FIELDS = tuple(f.name for f in dataclasses.fields(Segment))


def segment_description(seg):
    """The dict of a Segment's fields (float values), equal to dataclasses.asdict(seg)."""
    return {name: getattr(seg, name) for name in _SEGMENT_FIELDS}


def robot_description(robot):
    """A JSON-able description of a Robot (what Trajectory.robot holds)."""
    desc = dict(n_segments=robot.n_segments, backend=robot.backend,
                mass_model=robot.mass_model, gravity=[float(g) for g in robot.gravity],
                base_rotation=robot.base_rotation.tolist(),
                base_position=[float(p) for p in robot.base_position],
                segments=[segment_description(seg) for seg in robot.segments],
                tip_mass=float(getattr(robot, "tip_mass", 0.0)),
                tip_offset=[float(o) for o in getattr(robot, "tip_offset", (0.0, 0.0, 0.0))])
    for name in _OPTIONS[1:]:
        if hasattr(robot, name):
            desc[name] = getattr(robot, name)
    if getattr(robot, "obstacles", ()):   # what the figures draw (docs/contact.md)
        from ..model.contact.loads import obstacle_table
        desc["obstacles"] = [obstacle_table(o) for o in robot.obstacles]
        desc["contact"] = dataclasses.asdict(robot.contact)
        desc["contact_stations"] = (list(robot.contact_stations)
                                    if isinstance(robot.contact_stations, tuple)
                                    else robot.contact_stations)
        desc["contact_radius"] = robot.contact_radius
    return desc


def robot_from_description(desc, **overrides):
    """Rebuild the Robot that a Trajectory was computed with (backend etc. may be changed)."""
    options = dict(gravity=desc["gravity"], base_rotation=desc["base_rotation"],
                   base_position=desc["base_position"], mass_model=desc["mass_model"],
                   backend=desc.get("backend", "c"))
    for name in _OPTIONS[1:] + ("tip_mass", "tip_offset"):
        if name in desc:
            options[name] = desc[name]
    if desc.get("obstacles"):
        from ..model.contact import Contact
        from ..model.contact.obstacles import OBSTACLES
        options["obstacles"] = [OBSTACLES[table["type"]](**{k: v for k, v in table.items()
                                                           if k != "type"})
                                for table in desc["obstacles"]]
        options["contact"] = Contact(**desc.get("contact", {}))
        options["contact_stations"] = desc.get("contact_stations")
        options["contact_radius"] = desc.get("contact_radius")
    options.update(overrides)
    return Robot([Segment(**s) for s in desc["segments"]], **options)
