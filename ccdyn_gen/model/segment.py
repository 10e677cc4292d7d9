"""Segment: one arc of constant curvature and its physical parameters (docs/model.md)."""
from dataclasses import dataclass

from . import validation

#: Table 1 of the paper (docs/model.md, The paper's cases)
PAPER_SEGMENT = dict(radius=0.0325, rest_length=0.24, youngs_modulus=15e6,
                     bending_stiffness=0.25, mass=0.255, damping=0.05)

@dataclass(frozen=True)
class Segment:
    """One constant-curvature segment (Table 1 of the paper gives the defaults' magnitudes).

    radius: R, actuator circle and cross-section radius (m); rest_length: L_0 (m);
    youngs_modulus: E (Pa); bending_stiffness: K (N m^2); mass: M (kg);
    damping: c (N m s/rad^2, >= 0); axial_damping: c_a (N s, >= 0), Kelvin-Voigt damping of
    the axial strain, the axial force per unit strain rate (c_a = eta A for a material of
    viscosity eta and cross-section A): D_ax = c_a Ldot^2 / (2 L0), added to either damping
    model (docs/model.md, Damping models). Not in the paper; 0 (the default) leaves it out.
    """
    radius: float
    rest_length: float
    youngs_modulus: float
    bending_stiffness: float
    mass: float
    damping: float = 0.0
    axial_damping: float = 0.0

    def __post_init__(self):
        for name in ("radius", "rest_length", "youngs_modulus", "bending_stiffness", "mass"):
            object.__setattr__(self, name,
                               validation.positive_parameter("Segment", name, getattr(self, name)))
        for name in ("damping", "axial_damping"):
            object.__setattr__(self, name, validation.positive_parameter(
                "Segment", name, getattr(self, name), allow_zero=True))

    @classmethod
    def paper(cls, **overrides):
        """A segment with Table 1's parameters."""
        return cls(**{**PAPER_SEGMENT, **overrides})

    def split(self, k):
        """k arcs of equal rest length making up this section: L0/k, M/k, K/k and c/k (the bending
        energy and dissipation carry no length factor), the same R, E and axial damping c_a.
        c_a, like E A, is per unit strain (rate): under uniform strain each arc's Ldot is the
        section's Ldot/k, so k arcs dissipate k c_a (Ldot/k)^2 / (2 L0/k) = c_a Ldot^2 / (2 L0),
        the section's D_ax, and each carries the section's axial force c_a Ldot / L0
        (docs/model.md, Sections of several arcs). k = 1: this segment itself."""
        if k == 1:
            return [self]
        return [Segment(radius=self.radius, rest_length=self.rest_length / k,
                        youngs_modulus=self.youngs_modulus,
                        bending_stiffness=self.bending_stiffness / k, mass=self.mass / k,
                        damping=self.damping / k, axial_damping=self.axial_damping)] * k

    def as_vector(self):
        return [self.radius, self.rest_length, self.youngs_modulus, self.bending_stiffness,
                self.mass, self.damping, self.axial_damping]
