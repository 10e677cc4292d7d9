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
    damping: c (N m s/rad^2, >= 0).
    """
    radius: float
    rest_length: float
    youngs_modulus: float
    bending_stiffness: float
    mass: float
    damping: float = 0.0

    def __post_init__(self):
        for name in ("radius", "rest_length", "youngs_modulus", "bending_stiffness", "mass"):
            object.__setattr__(self, name,
                               validation.positive_parameter("Segment", name, getattr(self, name)))
        object.__setattr__(self, "damping", validation.positive_parameter(
            "Segment", "damping", self.damping, allow_zero=True))

    @classmethod
    def paper(cls, **overrides):
        """A segment with Table 1's parameters."""
        return cls(**{**PAPER_SEGMENT, **overrides})

    def split(self, k):
        """k arcs of equal rest length making up this section: L0/k, M/k, K/k and c/k (MODEL.md's
        energies carry no length factor), the same R and E. k = 1: this segment itself."""
        if k == 1:
            return [self]
        return [Segment(radius=self.radius, rest_length=self.rest_length / k,
                        youngs_modulus=self.youngs_modulus,
                        bending_stiffness=self.bending_stiffness / k, mass=self.mass / k,
                        damping=self.damping / k)] * k

    def as_vector(self):
        return [self.radius, self.rest_length, self.youngs_modulus, self.bending_stiffness,
                self.mass, self.damping]
