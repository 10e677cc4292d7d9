"""The runtime's import graph runs one way: each package of ccdyn_gen imports only its own
floor and the floors below it (docs/architecture.md, "The runtime package"), and the imports
form no circle. Imports inside functions may reach up only where listed in LAZY (the
conveniences, such as Robot.simulate, which import the simulation when called)."""
import importlib.util
import pkgutil

import ccdyn_gen

from .import_statements import import_statements

#: The floors, from the ground up: a module may import its own floor and the floors below.
FLOORS = [
    ("core",),
    ("backends",),
    ("model", "files"),
    ("simulation",),
    ("identification", "plots", "envs"),
    ("bench", "cli"),
    ("__init__", "__main__"),
]
#: Imports inside functions that run up a floor, on purpose: (importer, imported package).
LAZY = {
    ("model.robot", "simulation"),      # Robot.simulate, Robot.stepper
}


def _part(module):
    rest = module.removeprefix("ccdyn_gen").lstrip(".")
    return rest.split(".")[0] if rest else "__init__"


def _floor(module):
    part = _part(module)
    for level, parts in enumerate(FLOORS):
        if part in parts:
            return level
    raise AssertionError(f"{module}: package {part!r} has no floor in FLOORS")


def _modules():
    yield "ccdyn_gen"
    for info in pkgutil.walk_packages(ccdyn_gen.__path__, "ccdyn_gen."):
        yield info.name


def _edges(module):
    """(imported module, at module level?) of every import of ccdyn_gen in module."""
    for imported in import_statements(module):
        targets = [f"{imported.module}.{name}" for name in imported.names] or [imported.module]
        for name in targets:
            target = name if not imported.names or _is_module(name) else imported.module
            if target.startswith("ccdyn_gen"):
                yield target, imported.at_top


def _is_module(name):
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


def _graph():
    return {m: list(_edges(m)) for m in _modules()}


def test_no_import_runs_up_a_floor():
    upward = []
    for module, edges in _graph().items():
        for target, at_top in edges:
            if _floor(target) > _floor(module):
                key = (module.removeprefix("ccdyn_gen."), _part(target))
                if at_top or key not in LAZY:
                    upward.append(f"{module} -> {target}" + ("" if at_top else " (in a function)"))
    assert not upward, "imports running up:\n" + "\n".join(sorted(set(upward)))


def test_imports_form_no_circle_but_the_lazy_conveniences():
    """No circle among the modules, counting the imports inside functions too, except the
    edges listed in LAZY."""
    graph = {m: {t for t, top in edges if t != m and (
        top or (m.removeprefix("ccdyn_gen."), _part(t)) not in LAZY)}
        for m, edges in _graph().items()}
    state, stack, circles = {}, [], []

    def dfs(m):
        state[m] = 1
        stack.append(m)
        for t in graph.get(m, ()):
            if t not in graph:
                continue
            if state.get(t) == 1 and not _is_package_of(t, m):
                circles.append(stack[stack.index(t):] + [t])
            elif t not in state:
                dfs(t)
        stack.pop()
        state[m] = 2
    for m in graph:
        if m not in state:
            dfs(m)
    assert not circles, "circles:\n" + "\n".join(" -> ".join(c) for c in circles)


def _is_package_of(package, module):
    """A package's __init__ importing its own submodules is not a circle of the design."""
    return module.startswith(package + ".")
