"""Numerics of the generated code: SymPy evaluation, NumPy kernels and C kernels agree."""
import os
import subprocess
import sys

import mpmath
import numpy as np
import pytest
import sympy as sp

from ccdyn_derive import codegen, integrals, loads, printing
from ccdyn_derive.symbols import accel, omega, alpha
from ccdyn_gen import Robot, Segment

from .derivation import derived_specs
from ccdyn_kernels import kernels as nk

RNG = np.random.default_rng(12345)
#: The kernels to check, by name: the generated module's list, so that collecting this file
#: does not run the derivation (test_every_generated_kernel_has_a_spec holds the two lists
#: together).
KERNEL_NAMES = sorted(nk.__all__)


@pytest.mark.slow  # the bench's own compiles / the SymPy derivation
@pytest.mark.xdist_group("derivation")
def test_every_generated_kernel_has_a_spec():
    assert sorted(derived_specs()) == KERNEL_NAMES


def _random_inputs(spec, rng):
    values = {}
    for arg in spec.inputs:
        if arg.name == "q":
            v = [rng.uniform(0.3, 2.5), rng.uniform(0.1, 0.6), rng.uniform(-3, 3)][:arg.size]
            if spec.name.startswith("bending_"):
                v = [rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(0.1, 0.6)]
            if spec.name.startswith("segment_integrals_series"):   # and its _derivative
                v = [rng.uniform(0.01, 0.99)]
            if spec.name.startswith("segment_integrals_closed"):
                v = [rng.uniform(1.0, 6.0)]
            if spec.name.startswith("bending_segment_integrals_series"):
                v = [rng.uniform(0.0, 3.99)]      # sigma = theta^2 below the switch
            if spec.name.startswith("bending_segment_integrals_closed"):
                v = [rng.uniform(2.0, 6.0)]       # theta above the switch
        elif arg.name == "p":
            # R, L0, E, K, M, c, c_a (axial damping)
            v = [0.0325, 0.24, 15e6, 0.25, 0.255, 0.05, 3.0] * rng.uniform(0.5, 1.5, 7)
        elif arg.name in ("m",):
            v = [rng.uniform(0.1, 1.0)]
        elif arg.name == "x":
            v = [rng.uniform(0, 1)]
        else:
            v = rng.normal(size=arg.size)
        values[arg.name] = np.asarray(v, dtype=float)
    return values


@pytest.mark.slow  # the bench's own compiles / the SymPy derivation
@pytest.mark.xdist_group("derivation")
@pytest.mark.parametrize("name", KERNEL_NAMES)
def test_numpy_kernel_matches_sympy_evaluation(name):
    """The generated NumPy kernel against the derived expressions evaluated in mpmath at 30
    digits. The evaluation goes through the rendering's own common-subexpression pass (an
    exact rewrite; codegen.common_subexpressions, computed once per run for both), so what
    is checked is the printing: the slots, the operators, the functions and the order."""
    spec = derived_specs()[name]
    symbols = [s for arg in spec.inputs for s in arg.entries]
    exprs = [e for out in spec.outputs for e in out.entries]
    unit = {"UnitDirection": lambda t, s: t / mpmath.sqrt(s) if s > 0 else mpmath.mpf(0)}
    shared = codegen.common_subexpressions(spec, printing.printer_for(spec, "numpy"))
    f = sp.lambdify(symbols, exprs, modules=[unit, "mpmath"], cse=lambda _: shared.entries())
    kernel = getattr(nk, name)
    mpmath.mp.dps = 30
    for trial in range(3):
        values = _random_inputs(spec, RNG)
        outputs = kernel(*[values[arg.name] for arg in spec.inputs])
        got = np.concatenate(outputs)
        flat = [mpmath.mpf(float(v)) for arg in spec.inputs for v in values[arg.name]]
        want = np.array([float(v) for v in f(*flat)])
        scale = np.abs(want).max() + 1e-300
        assert np.abs(got - want).max() <= 1e-12 * scale, (name, trial)


def _robot_pair(N, mass_model, rng, rotated=False):
    segs = [Segment(radius=0.0325 * rng.uniform(0.7, 1.3), rest_length=0.24 * rng.uniform(0.7, 1.3),
                    youngs_modulus=15e6, bending_stiffness=0.25 * rng.uniform(0.5, 2),
                    mass=0.255 * rng.uniform(0.5, 2), damping=0.05 * rng.uniform(0, 2))
            for _ in range(N)]
    rot = None
    if rotated:
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        rot = Q * np.sign(np.linalg.det(Q))
    opts = dict(mass_model=mass_model, base_rotation=rot, base_position=rng.normal(size=3))
    return Robot(segs, backend="c", **opts), Robot(segs, backend="numpy", **opts)


def _random_state(N, rng, batch=()):
    n = 3 * N
    q = np.empty(batch + (n,))
    q[..., 0::3] = rng.uniform(0.2, 2.5, batch + (N,))
    q[..., 1::3] = 0.24 * rng.uniform(0.6, 1.6, batch + (N,)) / q[..., 0::3]
    q[..., 2::3] = rng.uniform(-np.pi, np.pi, batch + (N,))
    return q, rng.normal(size=batch + (n,)), rng.normal(size=batch + (n,))


def _rel(a, b):
    return np.abs(np.asarray(a) - np.asarray(b)).max() / (np.abs(b).max() + 1e-300)


@pytest.mark.parametrize("N", [1, 2, 3, 4])
@pytest.mark.parametrize("mass_model", ["consistent", "paper"])
def test_c_and_numpy_backends_agree(N, mass_model):
    rng = np.random.default_rng(N * 7 + len(mass_model))
    rc, rn = _robot_pair(N, mass_model, rng, rotated=True)
    assert rc.backend == "c" and rn.backend == "numpy"
    q, qd, qdd = _random_state(N, rng, batch=(3,))
    tau = rng.normal(size=q.shape) * 10
    assert _rel(rc.generalized_forces(q, qd, qdd), rn.generalized_forces(q, qd, qdd)) < 1e-12
    lc, ln = rc.load_terms(q, qd, qdd), rn.load_terms(q, qd, qdd)
    for k in ln:
        assert _rel(lc[k], ln[k]) < 1e-12, k
    assert _rel(rc.mass_matrix(q), rn.mass_matrix(q)) < 1e-12
    assert _rel(rc.actuator_jacobian(q), rn.actuator_jacobian(q)) < 1e-14
    assert _rel(rc.inverse_dynamics(q, qd, qdd), rn.inverse_dynamics(q, qd, qdd)) < 1e-10
    for method in ("direct", "paper"):
        assert _rel(rc.forward_dynamics(q, qd, tau, method),
                    rn.forward_dynamics(q, qd, tau, method)) < 1e-8
    assert _rel(np.stack(rc.energy(q, qd)), np.stack(rn.energy(q, qd))) < 1e-12


@pytest.mark.parametrize("backend", ["c", "numpy"])
def test_batched_call_equals_single_calls(backend):
    rng = np.random.default_rng(3)
    robot = Robot.paper(3, backend=backend)
    q, qd, qdd = _random_state(3, rng, batch=(2, 4))
    batched = robot.generalized_forces(q, qd, qdd)
    H = robot.mass_matrix(q)
    assert batched.shape == (2, 4, 9) and H.shape == (2, 4, 9, 9)
    for idx in np.ndindex(2, 4):
        assert np.array_equal(batched[idx], robot.generalized_forces(q[idx], qd[idx], qdd[idx]))
        assert np.array_equal(H[idx], robot.mass_matrix(q[idx]))
    # broadcasting: one q against many qdd
    many = robot.generalized_forces(q[0, 0], qd[0, 0], qdd[0])
    assert many.shape == (4, 9)
    assert np.allclose(many[2], robot.generalized_forces(q[0, 0], qd[0, 0], qdd[0, 2]),
                       rtol=1e-14, atol=0)


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_single_segment_against_direct_sympy_evaluation():
    """N = 1: the whole tau_load from the SymPy expressions, evaluated at 30 digits."""
    rng = np.random.default_rng(5)
    rc, rn = _robot_pair(1, "consistent", rng, rotated=True)
    q, qd, qdd = _random_state(1, rng)
    seg = rc.segments[0]
    Q = integrals.q_v("regularized")
    F = loads.inertia_extended_force(Q, "regularized")[6:, 0]
    elastic = (loads.extension_load() + loads.bending_load() + loads.damping_load()
               + loads.axial_damping_load())
    g_local = rc.base_rotation.T @ (-rc.gravity)
    from ccdyn_derive import symbols as S
    subs = {S.theta: q[0], S.r: q[1], S.phi: q[2], S.dtheta: qd[0], S.dr: qd[1], S.dphi: qd[2],
            S.ddtheta: qdd[0], S.ddr: qdd[1], S.ddphi: qdd[2], S.m: seg.mass,
            S.radius: seg.radius, S.rest_length: seg.rest_length,
            S.youngs_modulus: seg.youngs_modulus, S.bending_stiffness: seg.bending_stiffness,
            S.damping: seg.damping, S.axial_damping: seg.axial_damping}
    subs.update({omega[k]: 0 for k in range(3)})
    subs.update({alpha[k]: 0 for k in range(3)})
    subs.update({accel[k]: g_local[k] for k in range(3)})
    want = np.array([float(v) for v in (F + elastic).evalf(30, subs=subs)])
    for robot in (rc, rn):
        assert _rel(robot.generalized_forces(q, qd, qdd), want) < 1e-12


def test_importing_runtime_does_not_import_sympy_or_compile():
    code = ("import sys, ccdyn_gen; r = ccdyn_gen.Robot.paper(backend='numpy'); "
            "r.generalized_forces([0.5, 0.5, 0.1] * 2, [0] * 6, [0] * 6); "
            "print('sympy' in sys.modules, 'cffi' in sys.modules, 'scipy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False", "False"]


def test_c_library_is_cached_by_source_hash(monkeypatch):
    from ccdyn_gen.backends.c import build as backends
    name, path = backends.build_c_extension()
    assert backends.source_hash() in name and path.exists()

    def no_compile(*a, **k):
        raise AssertionError("compiled although a cached build exists")
    import cffi
    monkeypatch.setattr(cffi.FFI, "compile", no_compile)
    assert backends.build_c_extension() == (name, path)


def test_missing_compiler_warns_and_falls_back_to_numpy(tmp_path):
    code = ("import warnings, ccdyn_gen\n"
            "with warnings.catch_warnings(record=True) as w:\n"
            "    warnings.simplefilter('always')\n"
            "    r = ccdyn_gen.Robot.paper(backend='c')\n"
            "print(r.backend, any('C backend unavailable' in str(x.message) for x in w))\n"
            "print(r.generalized_forces([0.5, 0.5, 0.1] * 2, [0] * 6, [0] * 6).shape)\n")
    env = dict(os.environ, CCDYN_CACHE_DIR=str(tmp_path / "cache"), PATH=str(tmp_path),
               CC=str(tmp_path / "no-such-cc"))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["numpy", "True", "(6,)"]


def test_generated_numpy_module_is_standalone_and_documented():
    """The generated kernels need only NumPy, and so does the NumPy recursion (no SymPy, no
    cffi)."""
    code = ("import sys; sys.modules['sympy'] = None; sys.modules['cffi'] = None\n"
            "from ccdyn_kernels import kernels as k\n"
            "from ccdyn_gen.backends.numpy import recursion as rec\n"
            "import numpy as np\n"
            "p = np.zeros(rec.param_size(1)); p[3:12] = np.eye(3).ravel()\n"
            "p[rec.GLOBAL_PARAMS:rec.GLOBAL_PARAMS + 6] = [0.0325, 0.24, 15e6, 0.25, 0.255, 0.05]\n"
            "print(rec.mass_matrix(np.array([[0.5, 0.5, 0.1]] * 4), p).shape)\n"
            "p[rec.P_CHART] = 1\n"
            "print(rec.mass_matrix(np.array([[0.0, 0.0, 0.24]] * 4), p).shape)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines() == ["(4, 3, 3)", "(4, 3, 3)"]
    doc = nk.segment_inertia.__doc__
    assert "q[0]: theta" in doc and "force[8]" in doc


def test_concurrent_calls_from_threads_agree_with_serial_calls():
    """The C calls release the GIL; each thread has its own scratch space."""
    from concurrent.futures import ThreadPoolExecutor
    robot = Robot.paper(3, backend="c")
    rng = np.random.default_rng(11)
    states = [_random_state(3, rng) for _ in range(64)]
    serial = [robot.generalized_forces(*s) for s in states]
    with ThreadPoolExecutor(max_workers=4) as pool:
        for _ in range(5):
            threaded = list(pool.map(lambda s: robot.generalized_forces(*s), states))
            assert all(np.array_equal(a, b) for a, b in zip(serial, threaded))


@pytest.mark.slow  # the bench's own compiles / the SymPy derivation
def test_bench_smoke_prints_every_column():
    """`ccdyn bench --quick` runs end to end and its per-call table has every column (the
    other sections have their own smoke tests: test_cli.py, test_bench_comparison.py)."""
    out = subprocess.run([sys.executable, "-m", "ccdyn_gen", "bench", "--quick", "--segments",
                          "1", "2", "--skip", "simulation", "comparison"], capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    header = out.stdout.splitlines()[1]
    for column in ("c_from_c", "c_python", "numpy", "numpy_batch", "quadrature", "speedup"):
        assert column in header
    rows = [line for line in out.stdout.splitlines() if line.startswith("| 2 | forward")]
    assert rows and "-" not in rows[0].split("|")[3]  # the C-from-C figure was measured
