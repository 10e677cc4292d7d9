"""The import statements of a module, read from its source with relative imports resolved:
shared by test_imports (every import names something that exists) and test_import_layers
(the import graph runs one way)."""
import ast
import importlib.util
from pathlib import Path
from typing import NamedTuple


class Imported(NamedTuple):
    line: int
    module: str        # absolute: `from ..x import y` in a.b.c gives "a.x"
    names: list        # the names of `from module import names`; [] for `import module`
    at_top: bool       # at module level (not inside a function or lambda)


def import_statements(module_name):
    """Every import statement of the module, at any depth (imports inside functions run
    only when the function does: at_top is False for those), as Imported."""
    spec = importlib.util.find_spec(module_name)
    tree = ast.parse(Path(spec.origin).read_text(encoding="utf-8"))
    package = module_name if spec.submodule_search_locations else module_name.rpartition(".")[0]

    def visit(node, at_top):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ImportFrom):
                yield Imported(child.lineno, _absolute(child, package),
                               [alias.name for alias in child.names], at_top)
            elif isinstance(child, ast.Import):
                for alias in child.names:
                    yield Imported(child.lineno, alias.name, [], at_top)
            yield from visit(child, at_top and not isinstance(
                child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))
    yield from visit(tree, True)


def _absolute(node, package):
    """The module a `from ... import` names, its dots resolved against package."""
    base = node.module or ""
    if not node.level:
        return base
    parent = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
    return f"{parent}.{base}" if base else parent
