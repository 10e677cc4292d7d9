"""The compiled loop's integrator options on their one path: each family's OPTIONS
(simulation/solvers/cvode.py, esdirk.py) names the entries of ccdyn_cvode_create's flat array
of options that its C integrator (csrc/ccdyn_cvode.c, ccdyn_loop_esdirk.c) names and reads;
the names agree, every option reaches C and changes the run, bad values are refused by name
in Python and again in C."""
import math

import numpy as np
import pytest

from ccdyn_gen.backends.c import integrator as cvode_build
from ccdyn_gen.simulation.loads import Loads
from ccdyn_gen.simulation.simulate import paper_case
from ccdyn_gen.simulation.solvers import compiled, cvode, esdirk, handle


@pytest.fixture(scope="module")
def loaded():
    return cvode_build.load_integrator()


@pytest.fixture(scope="module")
def free_fall():
    return paper_case("free-fall")


@pytest.mark.parametrize("method", sorted(compiled.METHODS))
def test_the_c_integrator_names_the_options_of_its_family(loaded, method):
    family = compiled.FAMILIES[method]
    in_c = handle.c_option_names(loaded, method)
    assert len(set(in_c)) == len(in_c), f"{method}: a name twice in C: {in_c}"
    assert set(in_c) == set(family.OPTIONS), (
        f"method {method!r}: the C integrator's option_names {in_c} and "
        f"{family.__name__}.OPTIONS {tuple(family.OPTIONS)} differ")


def test_every_family_is_a_family_of_a_method():
    assert {compiled.FAMILIES[m] for m in compiled.METHODS} == {cvode, esdirk}
    assert set(compiled.COMPILED_OPTIONS) == set(cvode.OPTIONS) | set(esdirk.OPTIONS)


def test_names_that_differ_from_c_fail_clearly(loaded, free_fall, monkeypatch):
    robot, q0, qd0, tau = free_fall
    monkeypatch.setitem(cvode.OPTIONS, "max_order_of_a_new_kind", cvode.OPTIONS["max_order"])
    monkeypatch.setattr(compiled, "COMPILED_OPTIONS",
                        compiled.COMPILED_OPTIONS + ("max_order_of_a_new_kind",))
    with pytest.raises(RuntimeError, match="differ between its C integrator"):
        compiled.integrate(robot, q0, qd0, 0.01, tau, method="adams")


def _run(free_fall, duration=0.05, **options):
    robot, q0, qd0, tau = free_fall
    return compiled.integrate(robot, q0, qd0, duration, tau, **options)


# (method, option given, what the run shows of it, and that the defaults do not show it)
EFFECTS = [
    ("adams", dict(nonlinear="fixed-point"),
     lambda r: r.stats["jacobian_evaluations"] == 0 and r.stats["linear_solver"] == "none"),
    ("adams", dict(max_steps=7), lambda r: r.status == -1 and r.stats["steps"] == 7),
    ("esdirk3", dict(max_steps=7), lambda r: r.status == -1 and r.stats["steps"] == 7),
    ("adams", dict(first_step=1e-12, max_steps=1),    # the default's first step: 1.6e-14 s
     lambda r: r.stats["steps"] == 1 and r.stats["t_reached"] == pytest.approx(1e-12)),
    ("esdirk3", dict(first_step=1e-9, max_steps=1),   # the default's: 1.1e-7 s
     lambda r: r.stats["steps"] == 1 and r.stats["t_reached"] == pytest.approx(1e-9)),
    ("adams", dict(max_step=1e-5),                    # the default's last step: 1e-4 s
     lambda r: r.status == 0 and r.stats["steps"] >= 5000 and r.stats["last_step"] <= 1e-5),
    ("esdirk3", dict(max_step=1e-4),                  # the default's last step: 5e-4 s
     lambda r: r.status == 0 and r.stats["steps"] >= 500 and r.stats["last_step"] <= 1e-4),
    ("bdf", dict(max_order=1), lambda r: r.stats["last_order"] == 1),
    ("bdf", dict(linear_solver="block"), lambda r: r.stats["linear_solver"] == "block"),
]


@pytest.mark.parametrize("method, options, shows", EFFECTS,
                         ids=[f"{m}-{'-'.join(o)}" for m, o, _ in EFFECTS])
def test_an_option_reaches_c(loaded, free_fall, method, options, shows):
    default = _run(free_fall, method=method)
    assert not shows(default), f"the default run of {method} already shows {options}"
    assert shows(_run(free_fall, method=method, **options)), f"{options} had no effect"


def test_every_option_of_adams_and_bdf_has_an_effect_test():
    shown = {name for method, options, _ in EFFECTS if method in cvode.METHODS
             for name in options}
    assert shown == set(cvode.OPTIONS)


@pytest.mark.parametrize("options, error, match", [
    (dict(max_steps=-1), ValueError, "max_steps must be a whole number"),
    (dict(max_steps=2.5), ValueError, "max_steps must be a whole number"),
    (dict(first_step=math.nan), ValueError, "first_step must be a step size"),
    (dict(max_step=-1e-3), ValueError, "max_step must be a step size"),
    (dict(max_order=6, method="bdf"), ValueError, "max_order must be at most 5"),
    (dict(nonlinear="anderson"), ValueError, "nonlinear must be one of"),
    (dict(linear_solver="lapack"), ValueError, "linear_solver must be one of"),
    (dict(max_order=2, method="esdirk3"), ValueError, "no max_order"),
    (dict(rtol=math.nan), ValueError, "rtol must be positive"),
    (dict(atol=-1.0), ValueError, "atol must be positive"),
    (dict(max_oder=2), TypeError, "unknown option"),
])
def test_a_bad_option_is_refused_by_name_in_python(free_fall, options, error, match):
    with pytest.raises(error, match=match):
        _run(free_fall, **options)


def _raw(loaded, free_fall, method="adams", rtol=1e-6, atol=1e-8, **entries):
    """A handle made from C entries as given, past Python's checks."""
    robot, q0, qd0, tau = free_fall
    _, checked = compiled._options.resolve(compiled.FAMILIES[method].OPTIONS, {})
    checked.update(entries)
    y0 = np.concatenate([q0, qd0])
    run = handle.Run(loaded, robot, y0, 0.01, tau, Loads(robot, None, None), None,
                     method=method, rtol=rtol, atol=np.full(y0.size, atol), entries=checked,
                     events=[], dynamics_method="direct")
    run.close()


@pytest.mark.parametrize("method, entries, match", [
    ("adams", dict(max_step=math.nan), "max_step = nan must be a number"),
    ("adams", dict(first_step=-1.0), "first_step = -1 must be a number"),
    ("adams", dict(max_steps=0.5), "max_steps = 0.5 must be a whole number"),
    ("bdf", dict(max_order=6), "max_order = 6 must be a whole number in \\[0, 5\\]"),
    ("adams", dict(nonlinear=2), "nonlinear = 2"),
    ("adams", dict(linear_solver=math.inf), "linear_solver = inf"),
    ("esdirk3", dict(nonlinear=1), "needs the Newton solver by blocks: nonlinear = 1"),
    ("esdirk3", dict(linear_solver=0), "needs the Newton solver by blocks: linear_solver = 0"),
    ("esdirk3", dict(max_step=-math.inf), "max_step = -inf"),
    ("adams", dict(rtol=math.nan), "rtol must be positive and finite"),
    ("adams", dict(atol=-1.0), "atol must be >= 0 and finite"),
    ("esdirk3", dict(atol=math.nan), "atol must be >= 0 and finite"),
])
def test_c_checks_the_entries_again(loaded, free_fall, method, entries, match):
    with pytest.raises(ValueError, match="the CVODE loop rejected its arguments: .*" + match):
        _raw(loaded, free_fall, method, **entries)


def test_the_raw_entries_of_the_defaults_are_accepted(loaded, free_fall):
    for method in compiled.METHODS:
        _raw(loaded, free_fall, method)
