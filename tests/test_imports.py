"""Every module of the runtime, the derivation and the studies imports (a moved module that
something still imports fails here, not in a user's hands)."""
import importlib
import pkgutil

import pytest

import ccdyn_derive
import ccdyn_gen
import ccdyn_studies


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


def _imports_in(module_name):
    """(line, module, names) of every `from ... import ...` in the module's source, at any
    depth (imports inside functions run only when the function does)."""
    import ast
    spec = importlib.util.find_spec(module_name)
    tree = ast.parse(open(spec.origin, encoding="utf-8").read())
    package = module_name if spec.submodule_search_locations else module_name.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{parent}.{base}" if base else parent
            yield node.lineno, base, [alias.name for alias in node.names]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, []


_OPTIONAL = ("elastica", "numba", "dask", "distributed", "sympy", "mpmath", "jinja2")  # extras


@pytest.mark.parametrize("name", [m for m in MODULES if m.startswith(("ccdyn_gen", "ccdyn_derive",
                                                                       "ccdyn_studies"))])
def test_imports_inside_functions_resolve(name):
    """Imports inside functions name modules and attributes that exist."""
    import importlib.util
    for line, module, names in _imports_in(name):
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
