"""The paper's robot as a MuJoCo hinge chain, as a competent MuJoCo user would build it, for
the comparison of ``ccdyn bench`` (bench/comparison.py). Needs the ``mujoco`` extra; mujoco is
imported inside the functions that run it, never by the runtime.

The rod (two sections of L0 = 0.24 m, clamped at the base with its tangent along +z, gravity
along -y: the release of docs/cosserat.md) is cut into N elements of length l = 2 L0 / N.
Each element's bending is lumped into joints at its midpoint (s = (j - 1/2) l, j = 1..N): a
pair of hinges about the element's x and y axes (hinges="xy": bending in any plane, as
ccdyn's arcs bend) or one hinge about x (hinges="x": the plane of the release only, half the
joints), with stiffness EI / l and damping c' / l each, where EI = K / L0 and c' = c / L0
are the section's bending stiffness and Kelvin-Voigt damping per unit length
(docs/cosserat.md, "Setting K"): a moment EI kappa + c' kappa_dot with kappa = angle / l.
No twist and no extension (ccdyn's arcs have no twist either; their extension is stiff,
f_axial 113 Hz). The rigid pieces between the joints are the bodies: body j spans
[s_j, s_j+1] (the last one [s_N, 2 L0], half an element; the first half element is clamped),
with the rod's mass per length times its length and the inertia of a solid cylinder of the
rod's radius R and that length (m (R^2/4 + h^2/12) about the diameters, m R^2/2 about the
axis: the rod's rotary inertia and the distribution of its mass along the piece).

Integrator implicitfast (the joint damping implicit, the springs explicit), time step dt; no
geoms, so no collisions. The tip is a site at the end of the last body. The chain's statics
and frequencies converge to the rod's at second order in l (statics_and_modes: at N = 20 the
sag is 0.13% short, f1 and f2 0.06% and 0.20% high); in time the error is first order in dt
(at N = 40 with Table 1's damping, 0.27, 0.15, 0.09, 0.06 mm from the converged rod at dt =
1, 0.5, 0.25, 0.1 ms; at N = 20, dt = 1 ms, the integrator "implicit" gives the same error at
a quarter of the speed, "Euler" the same, RK4 diverges).
"""
import math

import numpy as np

from ..model.segment import Segment

_SECTION = Segment.paper()
N_SECTIONS = 2
RADIUS = _SECTION.radius                                   # m
SECTION_LENGTH = _SECTION.rest_length                      # m
ROD_LENGTH = N_SECTIONS * SECTION_LENGTH                   # m
MASS_PER_LENGTH = _SECTION.mass / SECTION_LENGTH           # kg/m
EI = _SECTION.bending_stiffness / SECTION_LENGTH           # N m^2 (K / L0)
GRAVITY = (0.0, -9.8067, 0.0)                              # m/s^2, the paper's


def joint_positions(n):
    """Arc length (m) of the N joints: the elements' midpoints."""
    ell = ROD_LENGTH / n
    return (np.arange(n) + 0.5) * ell


def joint_angles(n, curvature=None, phi=0.0):
    """The chain's joint angles (N, 2) (the hinges about x and y of each joint, in that
    order) for a planar backbone of curvature kappa(s) (1/m; a number, or a function of the
    arc length; None: straight) bending towards the direction (cos phi, sin phi, 0): each
    element turns by its kappa(midpoint) l in that plane, so that the piece after joint j
    has the backbone's tangent at the turn theta_j = sum of the angles up to j. The hinges
    of each joint are solved for that tangent in the frame the joints before it leave (a
    turn about x by a, then about y by b, takes z to (sin b, -sin a cos b, cos a cos b)), so
    that the pair's twist about the tangent between the hinges' planes does not bend the
    shape."""
    ell = ROD_LENGTH / n
    s = joint_positions(n)
    if curvature is None:
        kappa = np.zeros(n)
    elif callable(curvature):
        kappa = np.array([float(curvature(x)) for x in s])
    else:
        kappa = np.full(n, float(curvature))
    theta = np.cumsum(kappa * ell)
    out = np.empty((n, 2))
    frame = np.eye(3)
    for j in range(n):
        tangent = np.array([math.sin(theta[j]) * math.cos(phi),
                            math.sin(theta[j]) * math.sin(phi), math.cos(theta[j])])
        v = frame.T @ tangent
        b = math.asin(max(-1.0, min(1.0, v[0])))
        a = math.atan2(-v[1], v[2])
        out[j] = a, b
        ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
        frame = frame @ np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]]) @ np.array(
            [[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    return out


HINGES = ("xy", "x")


def chain_xml(n, dt, damping, gravity=GRAVITY, hinges="xy"):
    """The MJCF model of the chain: n elements (integer >= 1), time step dt (s), Kelvin-Voigt
    damping c (N m^3 s per section, as Segment.damping); hinges "xy" (a pair per joint,
    about x then y: bending in any plane) or "x" (one per joint, about x: bending in the
    plane of the release, y-z, only; half the joints, the cheaper chain)."""
    if hinges not in HINGES:
        raise ValueError(f"hinges must be one of {HINGES}, got {hinges!r}")
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
        raise ValueError(f"n (the chain's elements) must be an integer >= 1, got {n!r}")
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite number > 0 (s), got {dt!r}")
    if not (isinstance(damping, (int, float)) and math.isfinite(damping) and damping >= 0):
        raise ValueError(f"damping must be a finite number >= 0 (N m^3 s), got {damping!r}")
    ell = ROD_LENGTH / n
    stiffness = EI / ell
    joint_damping = damping / SECTION_LENGTH / ell

    def body(j):
        length = ell if j < n - 1 else 0.5 * ell
        mass = MASS_PER_LENGTH * length
        across = mass * (RADIUS ** 2 / 4 + length ** 2 / 12)
        along = mass * RADIUS ** 2 / 2
        pos = 0.5 * ell if j == 0 else ell
        inner = (body(j + 1) if j < n - 1
                 else f'<site name="tip" pos="0 0 {length!r}"/>')
        return (f'<body name="b{j}" pos="0 0 {pos!r}">'
                f'<joint name="x{j}" type="hinge" axis="1 0 0"/>'
                + (f'<joint name="y{j}" type="hinge" axis="0 1 0"/>' if hinges == "xy"
                   else "") +
                f'<inertial pos="0 0 {length / 2!r}" mass="{mass!r}" '
                f'diaginertia="{across!r} {across!r} {along!r}"/>'
                f'{inner}</body>')

    g = " ".join(repr(float(x)) for x in gravity)
    return (f'<mujoco model="ccdyn paper robot, {n}-element hinge chain">'
            f'<option timestep="{dt!r}" integrator="implicitfast" gravity="{g}"/>'
            f'<default><joint stiffness="{stiffness!r}" damping="{joint_damping!r}" '
            f'springref="0"/></default>'
            f'<worldbody>{body(0)}</worldbody></mujoco>')


def _mujoco():
    import mujoco
    return mujoco


def build(n, dt, damping, gravity=GRAVITY, hinges="xy"):
    """(model, data) of the chain (chain_xml)."""
    mujoco = _mujoco()
    model = mujoco.MjModel.from_xml_string(chain_xml(n, dt, damping, gravity, hinges))
    return model, mujoco.MjData(model)


def release(n, dt, damping, duration=1.0, sample=5e-3, q0=None, hinges="xy"):
    """The release from rest at joint angles q0 (as joint_angles gives them, (N, 2), for
    hinges "xy"; (N,), the first column, for "x"; None: straight, as in docs/cosserat.md):
    the times, the tip (x, y, z) every `sample` s (a multiple of dt), and the wall time (s)
    of the stepping (mj_step, sample / dt steps per call)."""
    import time
    mujoco = _mujoco()
    model, data = build(n, dt, damping, hinges=hinges)
    per_sample = int(round(sample / dt))
    if per_sample < 1 or abs(per_sample * dt - sample) > 1e-9 * sample:
        raise ValueError(f"sample ({sample!r} s) must be a whole multiple of dt ({dt!r} s)")
    count = int(round(duration / sample))
    if q0 is not None:
        data.qpos[:] = np.asarray(q0, dtype=float).ravel()
    mujoco.mj_forward(model, data)
    tip = np.empty((count + 1, 3))
    site = model.site("tip").id
    tip[0] = data.site_xpos[site]
    start = time.perf_counter()
    for k in range(1, count + 1):
        mujoco.mj_step(model, data, nstep=per_sample)
        tip[k] = data.site_xpos[site]
    wall = time.perf_counter() - start
    if not np.all(np.isfinite(tip)):
        raise FloatingPointError(f"MuJoCo chain of {n} elements diverged at dt = {dt} s")
    return np.arange(count + 1) * sample, tip, wall


def _static_residual(model, data, q):
    mujoco = _mujoco()
    data.qpos[:] = q
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    return data.qfrc_passive - data.qfrc_bias   # the spring against gravity at rest


def statics_and_modes(n, hinges="xy"):
    """The chain's static sag under gravity (tip y, m; Newton on the joint torques with a
    central-difference Jacobian) and its first two in-plane bending frequencies there (Hz;
    the eigenvalues of M^-1 K, K the Jacobian of the static torques, M mj_fullM), to check
    the chain against the converged rod's (docs/cosserat_results.json)."""
    from scipy.linalg import eigh
    mujoco = _mujoco()
    model, data = build(n, 1e-3, 0.0, hinges=hinges)
    nv = model.nv
    q = np.zeros(nv)
    h = 1e-7

    def jacobian(q):
        J = np.empty((nv, nv))
        for i in range(nv):
            e = np.zeros(nv)
            e[i] = h
            J[:, i] = (_static_residual(model, data, q + e)
                       - _static_residual(model, data, q - e)) / (2 * h)
        return J

    for _ in range(50):
        r = _static_residual(model, data, q)
        dq = np.linalg.solve(jacobian(q), -r)
        q += dq
        if np.max(np.abs(dq)) < 1e-13:
            break
    else:
        raise RuntimeError(f"MuJoCo chain of {n} elements: no static equilibrium found")
    _static_residual(model, data, q)
    tip = data.site_xpos[model.site("tip").id].copy()
    K = -jacobian(q)
    M = np.zeros((nv, nv))
    try:   # MuJoCo 4: mj_fullM(m, d, dst); 3: mj_fullM(m, dst, d.qM)
        mujoco.mj_fullM(model, data, M)
    except TypeError:
        mujoco.mj_fullM(model, M, data.qM)
    # the hinges about x: bending in the plane of the sag
    inplane = np.arange(0, nv, 2 if hinges == "xy" else 1)
    w2 = eigh(0.5 * (K + K.T)[np.ix_(inplane, inplane)], M[np.ix_(inplane, inplane)],
              eigvals_only=True)
    freq = np.sqrt(np.abs(w2)) / (2 * math.pi)
    return dict(n=n, hinges=hinges, tip_y=float(tip[1]), tip_z=float(tip[2]),
                f_bend=[float(f) for f in freq[:2]])
