"""In-plane kernels of the bending chart: the hot kernels at states where a segment and its
base frame move in one coordinate plane of that frame (docs/model.md, "Motion in a plane").

In the bending chart a segment whose bending vector has no x component (tx = tx' = tx'' = 0)
bends in its base frame's y-z plane; if its base frame also moves in that plane (angular
velocity and acceleration along x, the base point's acceleration, gravity included, in y-z),
every kernel of the forward pass is the same function with those inputs set to zero, and its
out-of-plane outputs are zero. Likewise with ty and the x-z plane. The kernels here are the
bending chart's kernels with that substitution made before the common-subexpression pass: a
third to a fifth of the operations (the forward pass, the disks' inertia) and exact zeros
where the motion cannot leave the plane. They take the general kernel's inputs in the same
slots (the ones set to zero are not read), so the C recursion calls one or the other by a
test of those slots (ccdyn_internal.h, plane_of); the general kernel is what they are
checked against (tests/test_planes.py).
"""
from .spec_types import ArrayArg, KernelSpec
from .symbols import accel, alpha, dtx, dty, ddtx, ddty, omega, tx, ty

#: plane -> the symbols that are zero there: the bending vector's and the base motion's
#: components out of the plane (omega and alpha normal to it, the acceleration along it)
PLANES = {
    "yz": (tx, dtx, ddtx, omega[1], omega[2], alpha[1], alpha[2], accel[0]),
    "xz": (ty, dty, ddty, omega[0], omega[2], alpha[0], alpha[2], accel[1]),
}
#: the bending chart's kernels that get an in-plane twin: the forward pass (with and without
#: the extended mass matrix), the rotating slices' inertia load and the elastic load
KERNELS = ("bending_segment_forward", "bending_segment_forward_mass",
           "bending_segment_disk_inertia", "bending_segment_elastic")


def plane_spec(spec, plane):
    """The kernel ``spec`` at the states of ``plane``: its outputs with PLANES[plane] set to
    zero, the same inputs, named ``<spec.name>_in_<plane>``."""
    zero = {s: 0 for s in PLANES[plane]}
    outputs = [ArrayArg(out.name, [e.xreplace(zero) for e in out.entries], out.meanings)
               for out in spec.outputs]
    unread = ", ".join(str(s) for s in PLANES[plane])
    return KernelSpec(f"{spec.name}_in_{plane}",
                      f"{spec.doc} In the {plane[0]}-{plane[1]} plane: {spec.name} where "
                      f"{unread} are zero (not read); the entries out of the plane are zero.",
                      spec.inputs, outputs, spec.equations + "; motion in a plane",
                      list(spec.tags) + ["planar"])


def plane_specs(value_specs):
    """The in-plane twins of KERNELS, for both planes, from the value kernels' specs."""
    by_name = {s.name: s for s in value_specs}
    return [plane_spec(by_name[name], plane) for name in KERNELS for plane in PLANES]
