"""Every module of the runtime, the derivation and the studies imports (a moved module that
something still imports fails here, not in a user's hands)."""
import importlib
import pkgutil

import pytest

import ccdyn_derive
import ccdyn_gen
import ccdyn_studies

from .import_statements import import_statements


def _modules(package):
    yield package.__name__
    for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
        yield info.name


MODULES = sorted(name for package in (ccdyn_gen, ccdyn_derive, ccdyn_studies)
                 for name in _modules(package))


def test_every_package_is_walked():
    assert "ccdyn_gen.backends.c.build" in MODULES
    assert "ccdyn_derive.accuracy" in MODULES
    assert "ccdyn_studies.cosserat" in MODULES


@pytest.mark.parametrize("name", MODULES)
def test_module_imports(name):
    importlib.import_module(name)


_OPTIONAL = ("elastica", "numba", "dask", "distributed", "sympy", "mpmath", "jinja2",
             "gymnasium", "mujoco", "pinocchio")  # extras


@pytest.mark.parametrize("name", [m for m in MODULES if m.startswith(("ccdyn_gen", "ccdyn_derive",
                                                                       "ccdyn_studies"))])
def test_imports_inside_functions_resolve(name):
    """Imports inside functions name modules and attributes that exist."""
    import importlib.util
    for line, module, names, _ in import_statements(name):
        if module.split(".")[0] in _OPTIONAL:
            continue
        assert importlib.util.find_spec(module) is not None, f"{name}:{line}: no module {module}"
        if not module.startswith(("ccdyn_gen", "ccdyn_derive", "ccdyn_studies", "ccdyn_kernels")):
            continue
        target = importlib.import_module(module)
        for item in names:
            ok = item == "*" or hasattr(target, item) or importlib.util.find_spec(
                f"{module}.{item}") is not None
            assert ok, f"{name}:{line}: {module} has no {item}"
