"""Pinocchio's analytical derivatives on rigid chains of the robot's number of coordinates: the
baseline of the derivatives benchmark (bench/derivatives.py).

Pinocchio (the ``pin`` package, optional extra ``pinocchio``) implements the algorithm the
derivatives follow (Carpentier & Mansard, RSS 2018: d qdd = -H^-1 d ID, the derivatives of
the recursive Newton-Euler algorithm) for rigid bodies. Its chains here have the robot's 3 N
coordinates, one body per segment with the same mass:

  "RX-RY-PZ"   each segment three single-axis joints (two rotations about x and y, a slide
               along z, as the bending vector and the arc length), 3 N joints;
  "spherical"  each segment one spherical joint (3 rotations), N joints: Pinocchio's cheaper
               case at the same number of velocity coordinates.

A rigid body is a far smaller computation than a segment's integrals of slice inertia, so these
are a bound on the recursion and the linear algebra, not the same model. Timed through
Pinocchio's Python binding, as ccdyn's "through Python" columns are through ccdyn's; a call
costs about a microsecond of binding in each.
"""
import numpy as np

#: the chains, by name: each segment's joints
KINDS = ("RX-RY-PZ", "spherical")


def have_pinocchio():
    """None when pinocchio imports, else the reason it does not (one line)."""
    try:
        import pinocchio  # noqa: F401
    except Exception as exc:   # ImportError, or a broken install
        return f"pinocchio is not installed ({exc}): pip install 'ccdyn[pinocchio]'"
    return None


def chain(n_segments, kind, length=0.24, mass=0.5):
    """A Pinocchio model: n_segments bodies of `mass` (a rod of `length` along z), each on the
    joints of `kind` (KINDS), each body's joints at the tip of the one before."""
    import pinocchio as pin
    if kind not in KINDS:
        raise ValueError(f"kind: one of {KINDS}, not {kind!r}")
    model, parent = pin.Model(), 0
    rod = pin.Inertia.FromCylinder(mass, 0.01, length)
    rod = pin.Inertia(mass, np.array([0.0, 0.0, length / 2]), rod.inertia)
    tiny = pin.Inertia(1e-6, np.zeros(3), 1e-10 * np.eye(3))
    joints = {"RX-RY-PZ": ("RX", "RY", "PZ"), "spherical": ("S",)}[kind]
    make = {"RX": pin.JointModelRX, "RY": pin.JointModelRY, "PZ": pin.JointModelPZ,
            "S": pin.JointModelSpherical}
    for s in range(n_segments):
        for k, name in enumerate(joints):
            offset = np.array([0.0, 0.0, length if (k == 0 and s > 0) else 0.0])
            parent = model.addJoint(parent, make[name](), pin.SE3(np.eye(3), offset),
                                    f"segment{s}_{name}")
            last = k == len(joints) - 1
            model.appendBodyToJoint(parent, rod if last else tiny, pin.SE3.Identity())
    return model


def cases(n_segments, kind, seed=0):
    """({name: (dynamics, derivatives)}, nv): zero-argument callables of Pinocchio on the
    chain at a random state, "forward_dynamics": (aba, computeABADerivatives) and
    "inverse_dynamics": (rnea, computeRNEADerivatives) at qdd = aba's, and the chain's number
    of velocity coordinates."""
    import pinocchio as pin
    model = chain(n_segments, kind)
    data = model.createData()
    rng = np.random.default_rng(seed)
    q = pin.randomConfiguration(model, -0.3 * np.ones(model.nq), 0.3 * np.ones(model.nq))
    v = 0.1 * rng.standard_normal(model.nv)
    tau = 0.01 * rng.standard_normal(model.nv)
    a = pin.aba(model, data, q, v, tau).copy()
    return {
        "forward_dynamics": (lambda: pin.aba(model, data, q, v, tau),
                             lambda: pin.computeABADerivatives(model, data, q, v, tau)),
        "inverse_dynamics": (lambda: pin.rnea(model, data, q, v, a),
                             lambda: pin.computeRNEADerivatives(model, data, q, v, a)),
    }, model.nv
