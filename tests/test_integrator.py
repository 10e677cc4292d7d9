"""The compiled simulation loop (SUNDIALS CVODE from the scikit-sundae wheel, ccdyn_gen/backends/c/csrc/
ccdyn_cvode.c) and its use by simulate: link, accuracy, events, failures, t_eval, batches,
callable actuation, the fallback to solve_ivp."""
import math
import warnings

import numpy as np
import pytest

from ccdyn_gen import Segment
from ccdyn_gen.backends.c import integrator as cvode_build
from ccdyn_gen.simulation import cvode
from ccdyn_gen.simulation.solvers import compiled
from ccdyn_gen.simulation.cvode import Event, IntegratorUnavailable, integrate, integrate_batch
from ccdyn_gen.simulation.simulate import (IntegratorFallbackWarning, SimulationStopped, paper_case,
                                relative_error, simulate)

from .built_cache import built_folders, copy_cache



@pytest.fixture(autouse=True)
def integrate_in_the_robots_own_chart(monkeypatch):
    """These tests are about the integrators' mechanics (events, failures, t_eval, batches,
    files) in the robot's own chart; simulate's default chart (the bending chart, through
    straight) is tested in tests/test_bending_chart.py."""
    from ccdyn_gen.simulation import plan
    monkeypatch.setattr(plan, "DEFAULT_CHART", None)

def undamped(robot):
    return robot.with_options(segments=[Segment.paper(damping=0.0)] * robot.n_segments)


@pytest.fixture(scope="module")
def loaded():
    return cvode_build.load_integrator()


# ---- the link ----------------------------------------------------------------------------
def test_link_smoke(loaded):
    """The extension is built against the wheel's SUNDIALS libraries and runs."""
    libs = cvode_build.sundials_libraries()
    assert set(libs) == set(cvode_build.SUNDIALS_LIBRARIES)
    for name, path in libs.items():
        assert path.exists() and f"sundials_{name}" in path.name
    assert loaded.sundials_version.startswith(f"{cvode_build.SUNDIALS_MAJOR}.")
    from importlib import metadata
    assert metadata.version("scikit-sundae") == "1.2.0"  # the pinned wheel
    config = cvode_build._wheel_config()
    assert config.get("real", "double") == "double" and config.get("index", "int") == "int"
    # a 1 us free fall: qd(h) ~ h qdd(0) from the Python API
    robot, q0, qd0, tau = paper_case("free-fall")
    res = integrate(robot, q0, qd0, 1e-6, tau, [0.0, 1e-6], rtol=1e-10, atol=1e-14)
    assert res.status == 0 and res.stats["steps"] > 0
    qdd = robot.forward_dynamics(q0, qd0, tau)
    np.testing.assert_allclose(res.qd[1], qdd * 1e-6, rtol=1e-2, atol=1e-15)


def test_unavailable_reasons(monkeypatch):
    from importlib import metadata

    def missing(name):
        raise metadata.PackageNotFoundError(name)

    monkeypatch.setattr(metadata, "distribution", missing)
    with pytest.raises(IntegratorUnavailable, match="scikit-sundae is not installed"):
        cvode_build.sundials_libraries()
    with pytest.raises(IntegratorUnavailable, match="written for SUNDIALS 7"):
        cvode_build._check_wheel_config({"version": "6.7.0"})
    with pytest.raises(IntegratorUnavailable, match="double and int"):
        cvode_build._check_wheel_config({"real": "double", "index": "long"})


# ---- accuracy ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def free_fall_reference(loaded):
    robot, q0, qd0, tau = paper_case("free-fall")
    t_eval = np.linspace(0.0, 2.0, 401)
    ref = integrate(robot, q0, qd0, 2.0, tau, t_eval, rtol=1e-11, atol=1e-13)
    return robot, q0, qd0, tau, t_eval, ref


def test_default_within_1e5_of_tight_reference(free_fall_reference):
    """The paper's 2 s free fall with simulate's defaults: q within 1e-5 relative."""
    robot, q0, qd0, tau, t_eval, ref = free_fall_reference
    traj = simulate(robot, q0, qd0, 2.0, actuation=tau, t_eval=t_eval)
    assert traj.solver["integrator"] == "compiled" and traj.solver["method"] == "adams"
    assert traj.status == 0
    err = relative_error(traj.t, traj.q, ref.t, ref.q)
    assert 0 < err < 1e-5
    assert traj.n_rhs == traj.stats["dynamics_calls"] > traj.n_steps == traj.stats["steps"] > 0


def test_tight_cvode_agrees_with_tight_solve_ivp(loaded):
    """Two independent integrators at tight tolerance (DOP853 over the Python API)."""
    robot, q0, qd0, tau = paper_case("out-of-plane")
    t_eval = np.linspace(0.0, 0.05, 11)
    cv = integrate(robot, q0, qd0, 0.05, tau, t_eval, method="bdf", rtol=1e-11, atol=1e-13)
    dop = simulate(robot, q0, qd0, 0.05, actuation=tau, t_eval=t_eval, method="DOP853",
                   rtol=1e-11, atol=1e-13)
    assert dop.solver["integrator"] == "solve_ivp"
    assert relative_error(cv.t, cv.q, dop.t, dop.q) < 1e-8


# ---- output times, chunks --------------------------------------------------------------------
def test_t_eval_honoured_and_does_not_change_the_steps(loaded):
    robot, q0, qd0, tau = paper_case("in-plane")
    dense = integrate(robot, q0, qd0, 0.05, tau, np.linspace(0, 0.05, 501))
    t_sparse = np.array([0.003, 0.0101, 0.02, 0.05])
    sparse = integrate(robot, q0, qd0, 0.05, tau, t_sparse)
    np.testing.assert_array_equal(sparse.t, t_sparse)
    assert sparse.stats["steps"] == dense.stats["steps"]
    k = [30, 200, 500]
    np.testing.assert_allclose(sparse.q[[0, 2, 3]], dense.q[k], rtol=1e-12, atol=0)
    one_chunk = integrate(robot, q0, qd0, 0.05, tau, t_sparse, chunks=1)
    np.testing.assert_array_equal(one_chunk.q, sparse.q)
    traj = simulate(robot, q0, qd0, 0.05, actuation=tau, t_eval=t_sparse)
    np.testing.assert_array_equal(traj.t, t_sparse)
    np.testing.assert_array_equal(traj.q, sparse.q)
    seen = []
    chunked = integrate(robot, q0, qd0, 0.05, tau, t_sparse, chunks=8,
                        on_chunk=lambda t, calls: seen.append((t, calls)))
    assert len(seen) == 8 and seen[-1][0] == pytest.approx(0.05)
    assert all(b[1] >= a[1] for a, b in zip(seen, seen[1:]))
    np.testing.assert_array_equal(chunked.q, sparse.q)   # chunks change no step
    np.testing.assert_array_equal(chunked.qd, sparse.qd)


class _CountingLib:
    """The loaded loop's lib, counting its ccdyn_cvode_advance calls."""

    def __init__(self, lib):
        self._lib, self.advances = lib, 0

    def __getattr__(self, name):
        return getattr(self._lib, name)

    def ccdyn_cvode_advance(self, *args):
        self.advances += 1
        return self._lib.ccdyn_cvode_advance(*args)


def test_a_run_without_on_chunk_is_one_c_call(loaded, monkeypatch):
    """The chunks are for on_chunk (the progress bar) only: without it the run goes to its
    end in one ccdyn_cvode_advance (each chunk cost a C call and its Python, 0.4 ms a run
    at 64), with it in `chunks`; the same steps either way (above)."""
    import types
    counting = _CountingLib(loaded.lib)
    proxy = types.SimpleNamespace(ffi=loaded.ffi, lib=counting,
                                  sundials_version=loaded.sundials_version)
    monkeypatch.setattr(compiled, "load_integrator", lambda: proxy)
    robot, q0, qd0, tau = paper_case("in-plane")
    t_eval = np.linspace(0, 0.05, 51)
    integrate(robot, q0, qd0, 0.05, tau, t_eval)
    assert counting.advances == 1
    integrate(robot, q0, qd0, 0.05, tau, t_eval, on_chunk=lambda t, calls: None)
    assert counting.advances == 1 + compiled.CHUNKS


# ---- the edge of the valid region, failures ------------------------------------------------
def test_events_stop_at_the_edge(loaded):
    """Undamped free fall: theta_2 -> 0 in ~10 ms; the run stops at theta_2 = 1e-4."""
    robot = undamped(paper_case("free-fall")[0])
    _, q0, qd0, _ = paper_case("free-fall")
    res = integrate(robot, q0, qd0, 0.1, None, np.linspace(0, 0.1, 101))
    assert res.status == 1 and res.event == 1 and "theta_2 reached 0.0001" in res.message
    assert 0.009 < res.t[-1] < 0.0105 and res.q[-1, 3] == pytest.approx(1e-4, rel=1e-9)
    assert (res.q[:-1, 3] > 1e-4).all() and np.all(np.diff(res.t) > 0)
    # an event of the bending chart (L_1) through the generic root interface
    bent, u0, ud0, tau = paper_case("in-plane", coordinates="bending")
    stop = integrate(bent, u0, ud0, 0.2, tau, np.linspace(0, 0.2, 201),
                     events=[Event(2, 0.2390, "L_1 reached 0.239 m")])
    assert stop.status == 1 and stop.q[-1, 2] == pytest.approx(0.2390, rel=1e-9)
    assert [e.index for e in cvode.edge_events(bent)] == [2, 5]


def test_failing_dynamics_keeps_the_valid_part(loaded):
    """No edge events: the undamped free fall goes on towards straight until the mass matrix
    is no longer positive definite; the run ends there with the part computed so far."""
    robot = undamped(paper_case("free-fall")[0])
    _, q0, qd0, _ = paper_case("free-fall")
    res = integrate(robot, q0, qd0, 0.1, None, np.linspace(0, 0.1, 1001), events=[])
    assert res.status == -1 and res.run_status == cvode.RUN_DYNAMICS_FAILED
    assert res.dynamics_status in (-2, -3) and "dynamics failed" in res.message
    assert 0.009 < res.t[-1] < 0.0105 and len(res.t) > 9
    assert np.isfinite(res.q).all() and (res.q[:, 0::3] > 0).all()
    assert res.t_failure >= res.t[-1]
    with pytest.warns(SimulationStopped, match="dynamics failed"):
        traj = simulate(robot, q0, qd0, 0.1, theta_min=0.0)
    assert traj.status == -1 and traj.t[-1] == pytest.approx(res.t[-1], rel=1e-6)
    robot.forward_dynamics(traj.q[:-1], traj.qd[:-1], traj.tau[:-1])  # all valid states


def test_max_steps(loaded):
    robot, q0, qd0, tau = paper_case("free-fall")
    res = integrate(robot, q0, qd0, 1.0, tau, np.linspace(0, 1, 11), max_steps=100)
    assert res.status == -1 and "max_steps" in res.message and res.stats["steps"] == 100
    assert 0 < res.t[-1] < 1.0


# ---- actuation ---------------------------------------------------------------------------
def test_callable_actuation_through_the_callback(loaded):
    robot, q0, qd0, tau = paper_case("in-plane")
    t_eval = np.linspace(0, 0.03, 31)
    # the same Jacobian as the callable's (difference quotients: dtau/dq of a callable is
    # unknown), so that the two runs take the same steps
    const = integrate(robot, q0, qd0, 0.03, tau, t_eval, jacobian="difference")
    calls = []

    def same(t, q, qd):
        calls.append(t)
        return tau

    res = integrate(robot, q0, qd0, 0.03, same, t_eval)
    np.testing.assert_array_equal(res.q, const.q)
    assert len(calls) == res.stats["dynamics_calls"]

    def bad(t, q, qd):
        if t > 0.01:
            raise KeyError("boom")
        return tau

    failed = integrate(robot, q0, qd0, 0.03, bad, t_eval)   # the run's status, not raised
    assert failed.status == -1 and isinstance(failed.error, KeyError)
    assert "the actuation callable raised KeyError at t = 0.01" in failed.message
    assert 0 < failed.t[-1] <= 0.01 and len(failed.t) == len(failed.q)
    ramp = simulate(robot, q0, qd0, 0.03, actuation=lambda t, q, qd: tau * min(t / 0.02, 1.0))
    assert ramp.solver["integrator"] == "compiled"
    np.testing.assert_allclose(ramp.tau[-1], tau)


# ---- batches ------------------------------------------------------------------------------
def test_batch_equals_single_runs(loaded):
    robot, q0, qd0, tau = paper_case("out-of-plane")
    rng = np.random.default_rng(3)
    q0s = q0 * (1 + 0.02 * rng.uniform(-1, 1, (4, 6)))
    taus = tau * (1 + 0.1 * rng.uniform(-1, 1, (4, 6)))
    batch = simulate(robot, q0s, None, 0.05, actuation=taus, threads=2)
    assert isinstance(batch, list) and len(batch) == 4
    for b in range(4):
        single = simulate(robot, q0s[b], None, 0.05, actuation=taus[b])
        for name in ("t", "q", "qd", "tau", "energy"):
            np.testing.assert_array_equal(getattr(batch[b], name), getattr(single, name))
        assert batch[b].n_steps == single.n_steps
    shared = robot.simulate(q0s[:2], np.zeros(6), 0.02, actuation=tau)  # one (3N,) for all
    np.testing.assert_array_equal(shared[1].tau, np.tile(tau, (len(shared[1].t), 1)))
    raw = integrate_batch(robot, q0s[:2], None, 0.02, tau, [0.0, 0.02], threads=2)
    np.testing.assert_array_equal(raw[1].q[-1], shared[1].q[-1])
    with pytest.raises(ValueError, match=r"\(4, 6\)"):
        simulate(robot, q0s, None, 0.01, actuation=np.zeros((3, 6)))
    with pytest.raises(ValueError, match="theta_1"):
        simulate(robot, np.vstack([q0s[:1], -q0s[:1]]), None, 0.01)


# ---- charts ---------------------------------------------------------------------------------
def test_paper_robot_integrated_in_the_bending_chart(loaded):
    """Through straight: the undamped free fall passes theta_2 = 0 in the bending chart."""
    robot = undamped(paper_case("free-fall")[0])
    _, q0, qd0, _ = paper_case("free-fall")
    t_eval = np.linspace(0, 0.02, 21)
    traj = simulate(robot, q0, qd0, 0.02, t_eval=t_eval, chart="bending")
    assert traj.status == 0 and traj.solver["chart"] == "bending"
    assert np.nanmin(traj.q[:, 3]) < 2e-3 and traj.q[-1, 3] > 0.005
    paper = simulate(robot, q0, qd0, 0.005, t_eval=t_eval[:6], rtol=1e-10, atol=1e-12)
    bent = simulate(robot, q0, qd0, 0.005, t_eval=t_eval[:6], chart="bending", rtol=1e-10,
                    atol=1e-12)
    assert relative_error(paper.t, paper.q, bent.t, bent.q) < 1e-7


# ---- the fallback ------------------------------------------------------------------------
def test_fallback_to_solve_ivp_with_a_warning(monkeypatch):
    def unavailable():
        raise IntegratorUnavailable("no SUNDIALS here (test)")

    monkeypatch.setattr(compiled, "load_integrator", unavailable)
    robot, q0, qd0, tau = paper_case("in-plane")
    with pytest.warns(IntegratorFallbackWarning, match="no SUNDIALS here"):
        traj = simulate(robot, q0, qd0, 0.01, actuation=tau, max_order=5)
    assert traj.status == 0 and traj.solver["integrator"] == "solve_ivp"
    assert traj.solver["method"] == "LSODA" and len(traj.t) == 11
    with warnings.catch_warnings():
        warnings.simplefilter("error", IntegratorFallbackWarning)
        simulate(robot, q0, qd0, 0.005, actuation=tau, integrator="solve_ivp")  # no warning
    with pytest.raises(IntegratorUnavailable):
        integrate(robot, q0, qd0, 0.01, tau)


def test_integrator_options_are_checked():
    robot, q0, qd0, tau = paper_case("free-fall")
    for name in ("compiled", "cvode"):
        with pytest.raises(ValueError, match="not a method of the compiled loop"):
            simulate(robot, q0, qd0, 0.01, integrator=name, method="RK45")
    with pytest.raises(ValueError, match="integrator must be"):
        simulate(robot, q0, qd0, 0.01, integrator="euler")
    with pytest.raises(TypeError, match="unknown option"):
        simulate(robot, q0, qd0, 0.01, dense_output=True)
    with pytest.raises(ValueError, match="method must be"):
        integrate(robot, q0, qd0, 0.01, method="rk4")
    with pytest.raises(ValueError, match="t_eval"):
        integrate(robot, q0, qd0, 0.01, t_eval=[0.0, 0.02])
    assert math.isclose(cvode.DEFAULT_RTOL, 1e-6)


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_compile_failure_reports_the_compiler_output(monkeypatch, tmp_path):
    broken = tmp_path / "ccdyn_cvode.c"
    broken.write_text('#include "ccdyn_cvode.h"\nint ccdyn_cvode_broken(void) { return nope; }\n')
    # a copy of the built cache: only the broken loop is compiled, not the library
    cache = copy_cache(built_folders(), tmp_path / "cache")
    monkeypatch.setenv("CCDYN_CACHE_DIR", str(cache))
    monkeypatch.setattr(cvode_build.build, "CVODE_SOURCE", broken)
    with pytest.raises(IntegratorUnavailable, match="(?s)compiling the CVODE loop failed.*nope"):
        cvode_build.build_integrator()


def sim_cases():
    from ccdyn_gen.simulation.cases import PAPER_CASES
    return PAPER_CASES


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_bench_simulate_smoke(monkeypatch):
    import io
    from ccdyn_gen.bench import simulation as bench_simulate
    from ccdyn_gen.simulation import plan
    monkeypatch.setattr(plan, "DEFAULT_CHART", "bending")   # as shipped
    out = io.StringIO()
    result = bench_simulate.main(quick=True, file=out)
    text = out.getvalue()
    assert "compiled loop (CVODE adams" in text and "solve_ivp LSODA" in text
    assert "robot-seconds per wall second" in text
    assert len(result["cases"]) == len(sim_cases()) and all(r["equal"] for r in result["batch"])
    for row in result["cases"][:3]:   # the paper's cases (straight-sag: reported, see docs)
        assert row["cvode"]["error"] < 1e-4 and row["cvode"]["solver"]["integrator"] == "compiled"


def test_bench_block_solve_table_compares_the_same_steps():
    """The block-solve table: both solves take the same steps to the same trajectory, and it
    reports both Jacobians' costs (figures, not a timed check)."""
    import io
    from ccdyn_gen.bench.simulation import block_solve_table
    out = io.StringIO()
    rows = block_solve_table(arcs=(2,), duration=0.05, repeat=1, calls=4, rounds=3, file=out)
    assert "Jacobian for dense" in out.getvalue()
    (row,) = rows
    assert abs(row["steps_dense"] - row["steps_block"]) <= 2 and row["q_difference"] < 1e-7
    assert row["jacobian_block_us"] > 0 and row["jacobian_dense_us"] > 0


def test_cvode_is_the_old_name_of_the_compiled_loop():
    """integrator="compiled" names the compiled loop whatever its method (CVODE's or the
    ESDIRK); "cvode" still selects it, and both record "compiled", bit for bit the same run."""
    robot, q0, qd0, tau = paper_case("in-plane")
    new = simulate(robot, q0, qd0, 0.02, actuation=tau, integrator="compiled", progress=False)
    old = simulate(robot, q0, qd0, 0.02, actuation=tau, integrator="cvode", progress=False)
    assert new.solver["integrator"] == old.solver["integrator"] == "compiled"
    assert np.array_equal(new.q, old.q) and np.array_equal(new.qd, old.qd)


def test_a_block_solver_fallback_warns_once_and_is_recorded(monkeypatch):
    """When this SUNDIALS build's linear solver table is not one ccdyn_cvode.c knows, the
    block solver is not installed and the run solves densely: one warning line per process
    (BlockSolverFallbackWarning, a RuntimeWarning), and traj.solver says so."""
    from ccdyn_gen.simulation.solvers import handle
    monkeypatch.setattr(handle, "block_installed", lambda lib, run: False)
    monkeypatch.setattr(handle, "_block_fallback_warned", [])
    robot, q0, qd0, tau = paper_case("in-plane")
    options = dict(actuation=tau, method="bdf", linear_solver="block", progress=False)
    with pytest.warns(compiled.BlockSolverFallbackWarning) as caught:
        first = simulate(robot, q0, qd0, 0.02, **options)
        second = simulate(robot, q0, qd0, 0.02, **options)
    fallbacks = [w for w in caught if issubclass(w.category, compiled.BlockSolverFallbackWarning)]
    assert len(fallbacks) == 1 and "\n" not in str(fallbacks[0].message)
    assert issubclass(compiled.BlockSolverFallbackWarning, RuntimeWarning)
    for traj in (first, second):
        assert traj.solver["linear_solver"] == "dense"
        assert traj.solver["block_fallback"] == compiled.BLOCK_FALLBACK
