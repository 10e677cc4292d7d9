"""LaTeX of the derived terms, read from generated/latex.json (no SymPy needed)."""
import difflib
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


class UnknownTermError(ValueError, KeyError):
    """latex() of a name it does not know (a ValueError; also a KeyError, as it used to be)."""

    def __str__(self):
        return str(self.args[0]) if self.args else ""


@lru_cache(maxsize=1)
def _terms():
    return json.loads(ccdyn_kernels.LATEX.read_text())


@lru_cache(maxsize=1)
def _unspaced():
    """The listed names by their spelling without whitespace (latex() ignores whitespace)."""
    return {re.sub(r"\s+", "", k): k for k in _terms()}


def latex_names():
    """Names accepted by :func:`latex` (entries Q_v[row,col] are 1-based, as in the paper)."""
    return sorted(_terms())


def latex(name):
    """LaTeX of a derived term, e.g. latex("Q_v"), latex("Q_v[4,2]"), latex("tau_ext")."""
    if not isinstance(name, str):
        raise TypeError(f"name must be a string, got {type(name).__name__}")
    terms = _terms()
    key = re.sub(r"\s+", "", name)
    key = _unspaced().get(key, key)   # listed names that hold a space ("J_v:a J_theta")
    match = re.fullmatch(r"Q_v\((\d+),(\d+)\)", key)
    if match:
        key = f"Q_v[{match.group(1)},{match.group(2)}]"
    if key not in terms:
        raise UnknownTermError(f"latex(name): unknown term {name!r}; {_valid_names(key, terms)}")
    entry = terms[key]
    return LatexTerm(entry["latex"], key, entry["equation"], entry["description"])


def _valid_names(key, terms):
    """What latex() takes instead of `key`: the index range of an indexed name, or the names
    close to it, and where the full list is."""
    listing = "`ccdyn latex --list` (or latex_names()) lists the names"
    indexed = re.fullmatch(r"(.+)\[[\d,]*\]", key)
    if indexed:
        pattern = re.escape(indexed.group(1)) + r"\[([\d,]+)\]"
        indices = [tuple(int(i) for i in match.group(1).split(","))
                   for match in map(lambda k: re.fullmatch(pattern, k), terms) if match]
        if indices:
            names = "row,col" if len(indices[0]) == 2 else "i"
            ranges = " and ".join(f"{min(i[d] for i in indices)}..{max(i[d] for i in indices)}"
                                  for d in range(len(indices[0])))
            return (f"{indexed.group(1)}[{names}] takes {names} in {ranges} (1-based, as in "
                    f"the paper); {listing}")
    close = difflib.get_close_matches(key, list(terms), n=4)
    return (f"close names: {', '.join(close)}; " if close else "") + listing
