"""The identifiable parameters: what each one is, how to read it from a robot and how to make
the robot with other values (docs/identification.md, docs/model.md "Identification").

The generalized forces are affine in each of these parameters (docs/model.md, Energies,
Damping models, Mass models, Loads), which is what makes the regressor of the equation error
exact and the output error's parameter sensitivities a linear forcing term.
"""
import dataclasses

import numpy as np

#: name -> (what it is, unit) for the parameters identify can fit
SECTION_PARAMETERS = {
    "bending_stiffness": ("K, the bending stiffness", "N m^3"),
    "damping": ("c, the bending damping", "N m^3 s"),
    "youngs_modulus": ("E, Young's modulus (the axial stiffness E A / L0)", "Pa"),
    "mass": ("M, the section's mass", "kg"),
    "axial_damping": ("c_a, the axial damping", "N s"),
}
ROBOT_PARAMETERS = {"tip_mass": ("m_p, the tip payload's mass", "kg")}
PARAMETERS = {**SECTION_PARAMETERS, **ROBOT_PARAMETERS}
#: the step of a regressor column where a parameter is 0 (damping may be): any step gives
#: the same column (the forces are affine in the parameter), this one keeps it well scaled
ZERO_STEP = {"damping": 0.05, "axial_damping": 1.0, "tip_mass": 0.1}
#: parameters that must stay > 0 (the others may be 0)
POSITIVE = ("bending_stiffness", "youngs_modulus", "mass")


@dataclasses.dataclass(frozen=True)
class Parameter:
    """One fitted quantity: `name` of section `section` (None: the robot's tip mass, or a
    value shared by all sections)."""
    name: str
    section: object = None      # int, None (robot-level), or "shared"

    @property
    def label(self):
        if self.section is None or self.section == "shared":
            return self.name
        return f"{self.name}[{self.section}]"

    def describe(self):
        what, unit = PARAMETERS[self.name]
        where = ("shared by every section" if self.section == "shared"
                 else "" if self.section is None else f"of section {self.section}")
        return f"{what} {where}".strip(), unit

    def value(self, robot):
        if self.name in ROBOT_PARAMETERS:
            return float(getattr(robot, self.name))
        if self.section == "shared":
            return float(np.mean([getattr(s, self.name) for s in robot.sections]))
        return float(getattr(robot.sections[self.section], self.name))


def parameter_list(robot, parameters, shared=()):
    """The Parameters of `parameters` (names) for this robot: one per section, or one in all
    for the names in `shared` (a name, a sequence of names, or True for all)."""
    if isinstance(parameters, str):
        parameters = (parameters,)
    try:
        names = list(parameters)
    except TypeError:
        raise TypeError(f"parameters must be a sequence of names from {sorted(PARAMETERS)}, "
                        f"got {parameters!r}") from None
    if not names:
        raise ValueError("parameters must name at least one parameter")
    if shared is True:
        shared = tuple(names)
    elif isinstance(shared, str):
        shared = (shared,)
    elif shared is None or shared is False:
        shared = ()
    shared = tuple(shared)
    for name in list(names) + list(shared):
        if name not in PARAMETERS:
            raise ValueError(f"parameters: unknown parameter {name!r} (identify fits "
                             f"{', '.join(PARAMETERS)})")
    for name in shared:
        if name not in names:
            raise ValueError(f"shared: {name!r} is not among the fitted parameters {names}")
    if len(set(names)) != len(names):
        raise ValueError(f"parameters: each name once, got {names}")
    out = []
    for name in names:
        if name in ROBOT_PARAMETERS:
            out.append(Parameter(name))
        elif name in shared or len(robot.sections) == 1:
            out.append(Parameter(name, "shared" if len(robot.sections) > 1 else 0))
        else:
            out.extend(Parameter(name, s) for s in range(len(robot.sections)))
    return out


def with_values(robot, params, values, **options):
    """A copy of `robot` with params set to values (sections' parameters, the tip mass), and
    other constructor options (backend, ...) changed."""
    sections = list(robot.sections)
    robot_options = dict(options)
    for p, v in zip(params, values):
        v = float(v)
        if p.name in ROBOT_PARAMETERS:
            robot_options[p.name] = v
            continue
        targets = range(len(sections)) if p.section == "shared" else (p.section,)
        for s in targets:
            sections[s] = dataclasses.replace(sections[s], **{p.name: v})
    return robot.with_options(segments=sections, **robot_options)


def check_values(params, values, where="the fit"):
    """Refuse unphysical fitted values with an error naming the parameter."""
    for p, v in zip(params, values):
        if not np.isfinite(v):
            raise ValueError(f"identify: {where} gave a non-finite {p.label} ({v!r})")
        if v < 0 or (v == 0 and p.name in POSITIVE):
            rule = "> 0" if p.name in POSITIVE else ">= 0"
            raise ValueError(f"identify: {where} gave {p.label} = {v:.6g}, but it must be "
                             f"{rule}: the data cannot support a physical value (too short, "
                             f"too noisy, or a model that does not fit)")
