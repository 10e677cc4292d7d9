"""The in-plane twins of the bending chart's hot kernels (derive/planes.py; docs/model.md,
"Motion in a plane"): each twin is its general kernel where the motion is in the plane, it
reads none of the inputs that are zero there, and the C recursion takes it exactly where a
segment and its base frame move in the plane (ccdyn_internal.h, plane_of)."""
import numpy as np
import pytest

from ccdyn_gen import Robot, Segment
from ccdyn_gen.backends.c import load_c_library

RNG = np.random.default_rng(20261224)
KERNELS = ("bending_segment_forward", "bending_segment_forward_mass",
           "bending_segment_disk_inertia", "bending_segment_elastic")
PLANES = {"yz": 0, "xz": 1}   # the plane -> the bending vector's component out of it


def out_of_plane(k):
    """The slots that are zero in plane k (0: y-z, 1: x-z), the rule stated once more,
    independently of ccdyn_internal.h: the coordinate k of q, qd and qdd; omega and alpha
    along every axis but k; the base acceleration along k."""
    other = 1 - k
    return {"q": [k], "qd": [k], "qdd": [k], "base": [other, 2, 3 + other, 5, 6 + k]}


def _inputs(name, rng):
    """Random inputs of a kernel, in the order of its C signature, and the output sizes."""
    ffi, lib = load_c_library()
    args = {"q": np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(0.1, 0.6)]),
            "qd": rng.normal(size=3), "qdd": rng.normal(size=3), "base": rng.normal(size=9),
            # any integrals array: it is an input, the twin equals its kernel at every one
            "Qv": rng.normal(size=41), "m": np.array([rng.uniform(0.1, 1.0)]),
            "p": np.array([0.0325, 0.24, 15e6, 0.25, 0.255, 0.05, 3.0])
            * rng.uniform(0.5, 1.5, 7)}
    return ffi, lib, args


def _call(ffi, lib, name, inputs, sizes):
    out = [np.zeros(s) for s in sizes]
    ptr = ffi.from_buffer
    getattr(lib, "ccdyn_" + name)(*[ptr("double[]", a) for a in inputs],
                                  *[ptr("double[]", o) for o in out])
    return out


SIZES = {"bending_segment_forward": (9, 9, 3, 18, 9),
         "bending_segment_forward_mass": (9, 9, 3, 18, 9, 81),
         "bending_segment_disk_inertia": (9,), "bending_segment_elastic": (12,)}
SIGNATURES = {"bending_segment_forward": ("q", "qd", "qdd", "base", "Qv", "m"),
              "bending_segment_forward_mass": ("q", "qd", "qdd", "base", "Qv", "m"),
              "bending_segment_disk_inertia": ("q", "qd", "qdd", "base", "Qv", "m", "p"),
              "bending_segment_elastic": ("q", "qd", "p")}


@pytest.mark.parametrize("plane", sorted(PLANES))
@pytest.mark.parametrize("name", KERNELS)
def test_twin_is_the_general_kernel_in_the_plane_and_reads_no_zero_slot(name, plane):
    k = PLANES[plane]
    zero = out_of_plane(k)
    for trial in range(20):
        ffi, lib, args = _inputs(name, RNG)
        for arg, slots in zero.items():
            args[arg][slots] = 0.0
        inputs = [args[a] for a in SIGNATURES[name]]
        general = _call(ffi, lib, name, inputs, SIZES[name])
        # the twin does not read the slots that are zero in its plane: poison them
        poisoned = {a: v.copy() for a, v in args.items()}
        for arg, slots in zero.items():
            if arg in SIGNATURES[name]:
                poisoned[arg][slots] = np.nan
        twin = _call(ffi, lib, f"{name}_in_{plane}", [poisoned[a] for a in SIGNATURES[name]],
                     SIZES[name])
        for g, t in zip(general, twin):
            assert np.all(np.isfinite(t)), (name, plane, trial)
            scale = np.abs(g).max() + 1e-300
            assert np.abs(t - g).max() <= 1e-13 * scale, (name, plane, trial)
            # where the twin has an exact zero the general kernel has (nearly) one too
            assert np.abs(g[t == 0.0]).max(initial=0.0) <= 1e-14 * scale


def _robot(n, plane, slice_inertia, damping_model, mass_model, backend):
    """A robot of n random segments whose gravity lies in the plane (the paper's -y for y-z,
    -x for x-z)."""
    rng = np.random.default_rng(n * 7 + len(plane))
    segs = [Segment(radius=0.0325 * rng.uniform(0.7, 1.3),
                    rest_length=0.24 * rng.uniform(0.7, 1.3), youngs_modulus=15e6,
                    bending_stiffness=0.25 * rng.uniform(0.5, 2),
                    mass=0.255 * rng.uniform(0.5, 2), damping=0.05 * rng.uniform(0.2, 2))
            for _ in range(n)]
    gravity = (0.0, -9.8067, 0.0) if plane == "yz" else (-9.8067, 0.0, 0.0)
    return Robot(segs, coordinates="bending", gravity=gravity, backend=backend,
                 slice_inertia=slice_inertia, damping_model=damping_model,
                 mass_model=mass_model)


def _in_plane_state(n, plane, rng):
    k = PLANES[plane]
    q = np.empty(3 * n)
    q[0::3], q[1::3] = rng.uniform(-2, 2, n), rng.uniform(-2, 2, n)
    q[2::3] = rng.uniform(0.15, 0.35, n)
    qd, qdd = rng.normal(size=3 * n), rng.normal(size=3 * n)
    for v in (q, qd, qdd):
        v[k::3] = 0.0
    q[1 - k::3][::2] = 0.0   # straight segments too
    return q, qd, qdd


@pytest.mark.parametrize("plane", sorted(PLANES))
@pytest.mark.parametrize("slice_inertia", ["none", "disk"])
@pytest.mark.parametrize("damping_model,mass_model",
                         [("isotropic", "consistent"), ("paper", "paper")])
def test_in_plane_dynamics_agree_with_the_general_kernels(plane, slice_inertia, damping_model,
                                                          mass_model):
    """At states in the plane the C recursion takes the twins (its result differs from the
    general kernels' in the last bits: a state a denormal off the plane, which takes the
    general kernels, gives other bits) and agrees with the NumPy backend (general kernels)
    and with the C library off the plane to rounding."""
    rng = np.random.default_rng(3)
    n = 4
    c = _robot(n, plane, slice_inertia, damping_model, mass_model, "c")
    py = _robot(n, plane, slice_inertia, damping_model, mass_model, "numpy")
    k = PLANES[plane]
    differs = 0
    for trial in range(5):
        q, qd, qdd = _in_plane_state(n, plane, rng)
        tau = rng.normal(size=c.n_actuators)
        off = q.copy()
        off[k] = 5e-324   # the first segment a denormal off the plane: general kernels
        for name, args in (("generalized_forces", (qd, qdd)), ("forward_dynamics", (qd, tau))):
            twin = getattr(c, name)(q, *args)
            general = getattr(c, name)(off, *args)
            reference = getattr(py, name)(q, *args)
            scale = np.abs(reference).max()
            assert np.abs(twin - reference).max() <= 1e-11 * scale, name
            assert np.abs(general - reference).max() <= 1e-11 * scale, name
            inside = np.ones(3 * n, bool)
            inside[k::3] = False   # (off the plane the general kernels give denormals there)
            differs += int(np.any(twin[inside] != general[inside]))
        # nothing pushes out of the plane: those generalized forces are exact zeros
        assert np.all(c.generalized_forces(q, qd, qdd)[k::3] == 0.0)
    assert differs > 0, "the in-plane states took the general kernels (same bits as off it)"


def test_release_in_the_plane_stays_in_it_and_matches_the_numpy_backend():
    """The paper's robot with 3 arcs per section released straight under gravity (-y): the
    compiled run on the twins keeps tx and its rate exactly zero and agrees with the NumPy
    backend's run (general kernels, SciPy's integrator) to the tolerances."""
    robot = Robot([Segment.paper(damping=0.01)] * 2, arcs=3, coordinates="bending",
                  damping_model="isotropic", slice_inertia="disk", backend="c")
    u0 = robot.state_from_curvature(0.0, 0.0)
    t = np.linspace(0.0, 0.3, 31)
    fast = robot.simulate(u0, None, 0.3, t_eval=t, progress=False, rtol=1e-9)
    assert fast.status == 0
    assert np.all(fast.q[:, 0::3] == 0.0) and np.all(fast.qd[:, 0::3] == 0.0)
    slow = robot.with_options(backend="numpy").simulate(u0, None, 0.3, t_eval=t,
                                                         progress=False, rtol=1e-9)
    tip_fast, tip_slow = robot.tip_position(fast.q), robot.tip_position(slow.q)
    assert np.abs(tip_fast - tip_slow).max() < 1e-6


@pytest.mark.parametrize("method", ["esdirk3", "esdirk4"])
def test_esdirk_solves_newton_on_the_coordinates_in_the_plane(method):
    """A release in the y-z plane: the ESDIRK's Newton systems leave out the 4 arcs' tx (8 of
    24 coordinates, ccdyn_newton_subspace.h) and the run matches the same release a denormal
    off the plane, whose Newton systems keep all 24 (to the tolerances: the steps are chosen
    from the same estimates, the solves' rounding differs)."""
    from ccdyn_gen.simulation.solvers.policy import stiff_tolerances
    robot = Robot([Segment.paper(damping=0.01)] * 2, arcs=4, coordinates="bending",
                  damping_model="isotropic", slice_inertia="disk", backend="c")
    u0 = robot.state_from_curvature(0.0, 0.0)
    off = u0.copy()
    off[0] = 5e-324
    t = np.linspace(0.0, 0.5, 51)
    options = dict(method=method, **stiff_tolerances(robot))
    planar = robot.simulate(u0, None, 0.5, t_eval=t, progress=False, **options)
    general = robot.simulate(off, None, 0.5, t_eval=t, progress=False, **options)
    assert planar.status == general.status == 0
    assert planar.stats["newton_coordinates"] == 16
    assert general.stats["newton_coordinates"] == 24
    assert np.all(planar.q[:, 0::3] == 0.0)
    tips = robot.tip_position(planar.q), robot.tip_position(general.q)
    assert np.abs(tips[0] - tips[1]).max() < 1e-7


def test_esdirk_goes_back_to_all_coordinates_when_the_motion_leaves_the_plane():
    """A stepper in the y-z plane whose input jumps out of it after 50 steps: the right-hand
    sides are no longer zero outside the kept coordinates, and the ESDIRK solves on all of
    them from then on (refactored at once, ccdyn_esdirk.c's newton_solve); the run matches
    the same steps from a state a denormal off the plane (all coordinates throughout)."""
    robot = Robot([Segment.paper(damping=0.05)] * 2, arcs=2, coordinates="bending",
                  damping_model="isotropic", backend="c")
    u0 = robot.state_from_curvature(0.0, 0.0)
    off = u0.copy()
    off[0] = 5e-324
    tau = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])   # the second chamber: out of the plane
    tips, sizes = [], []
    for start in (u0, off):
        stepper = robot.stepper(0.002, method="esdirk4", rtol=1e-7)
        stepper.reset(start)
        track = []
        for k in range(100):
            q, _ = stepper.step(np.zeros(6) if k < 50 else tau)
            track.append(q)
            if k == 49:
                sizes.append(stepper.stats["newton_coordinates"])
        assert stepper.status == 0
        sizes.append(stepper.stats["newton_coordinates"])
        tips.append(robot.tip_position(np.array(track)))
        stepper.close()
    assert sizes == [8, 12, 12, 12]   # in the plane: the 4 arcs' ty and L; then all 12
    assert np.abs(tips[0] - tips[1]).max() < 1e-8
    assert np.abs(np.array(track)[:, 0::3]).max() > 1e-4   # it did leave the plane
