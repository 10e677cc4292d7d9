"""Segment: one arc of constant curvature and its physical parameters (docs/model.md)."""
import math
from dataclasses import dataclass

from ccdyn_kernels.kernels import SEGMENT_PARAMETER_NAMES

from ..core import validation

#: Table 1 of the paper (docs/model.md, The paper's cases)
PAPER_SEGMENT = dict(radius=0.0325, rest_length=0.24, youngs_modulus=15e6,
                     bending_stiffness=0.25, mass=0.255, damping=0.05)

@dataclass(frozen=True)
class Segment:
    """One constant-curvature segment (Table 1 of the paper gives the defaults' magnitudes).

    radius: R, actuator circle and cross-section radius (m); rest_length: L_0 (m);
    youngs_modulus: E (Pa); bending_stiffness: K (N m^3), the paper's bending stiffness, whose
    energy 1/2 K kappa^2 has no length factor: K = EI L_0 for a rod of flexural rigidity EI
    (Segment.from_rod takes EI); mass: M (kg); damping: c (N m^3 s, >= 0), the bending
    damping, likewise c = c' L_0 for a Kelvin-Voigt coefficient c' per unit length (Table 1
    prints other units for K and c: docs/model.md, Energies and Damping models;
    docs/errata.md); axial_damping: c_a (N s, >= 0), Kelvin-Voigt damping of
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

    @classmethod
    def from_rod(cls, radius, rest_length, youngs_modulus, mass, flexural_rigidity=None,
                 damping=0.0, axial_damping=0.0):
        """A segment from a rod's flexural rigidity EI (N m^2; default that of a solid
        circular cross-section of the radius, E pi R^4 / 4): bending_stiffness K = EI L_0
        (N m^3; docs/model.md, Energies). The other parameters as Segment's: R (m), L_0 (m),
        E (Pa), M (kg), damping c (N m^3 s), axial_damping c_a (N s). For the paper's robot
        K = 0.25 N m^3 is EI = 0.25 / 0.24 = 1.042 N m^2; the material's EI = E pi R^4 / 4
        is 13.14 N m^2 (K = 3.15 N m^3)."""
        radius = validation.positive_parameter("Segment.from_rod", "radius", radius)
        rest_length = validation.positive_parameter("Segment.from_rod", "rest_length",
                                                    rest_length)
        youngs_modulus = validation.positive_parameter("Segment.from_rod", "youngs_modulus",
                                                       youngs_modulus)
        if flexural_rigidity is None:
            flexural_rigidity = youngs_modulus * math.pi * radius ** 4 / 4
        flexural_rigidity = validation.positive_parameter("Segment.from_rod",
                                                          "flexural_rigidity",
                                                          flexural_rigidity)
        return cls(radius=radius, rest_length=rest_length, youngs_modulus=youngs_modulus,
                   bending_stiffness=flexural_rigidity * rest_length, mass=mass,
                   damping=damping, axial_damping=axial_damping)

    @property
    def flexural_rigidity(self):
        """EI = K / L_0 (N m^2): the flexural rigidity of a rod that stores this segment's
        bending energy 1/2 K kappa^2 over its rest length."""
        return self.bending_stiffness / self.rest_length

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
        """The segment's parameters in the order of the kernels' p (derive/symbols.py,
        SEGMENT_PARAMETER_NAMES): a parameter the derivation adds is a field of this name."""
        return [getattr(self, name) for name in SEGMENT_PARAMETER_NAMES]
