"""LaTeX of the derived terms, read from generated/latex.json (no SymPy needed)."""
import json
import re
from functools import lru_cache

import ccdyn_kernels


class LatexTerm(str):
    """A LaTeX string that renders in Jupyter (``_repr_latex_``)."""

    def __new__(cls, text, name="", equation="", description=""):
        obj = super().__new__(cls, text)
        obj.name, obj.equation, obj.description = name, equation, description
        return obj

    def _repr_latex_(self):
        return f"$\\displaystyle {self}$"


@lru_cache(maxsize=1)
def _terms():
    return json.loads(ccdyn_kernels.LATEX.read_text())


def latex_names():
    """Names accepted by :func:`latex` (entries Q_v[row,col] are 1-based, as in the paper)."""
    return sorted(_terms())


def latex(name):
    """LaTeX of a derived term, e.g. latex("Q_v"), latex("Q_v[4,2]"), latex("tau_ext")."""
    if not isinstance(name, str):
        raise TypeError(f"name must be a string, got {type(name).__name__}")
    key = re.sub(r"\s+", "", name)
    match = re.fullmatch(r"Q_v\((\d+),(\d+)\)", key)
    if match:
        key = f"Q_v[{match.group(1)},{match.group(2)}]"
    terms = _terms()
    if key not in terms:
        raise KeyError(f"unknown term {name!r}; `ccdyn latex --list` (or latex_names()) lists "
                       "the names")
    entry = terms[key]
    return LatexTerm(entry["latex"], key, entry["equation"], entry["description"])
