"""The types the kernel specifications are made of, and the small helpers that build them.

Both the value kernels (:mod:`.specs`) and their derivative kernels (:mod:`.derivatives`) are
lists of :class:`KernelSpec`; the templates read only these objects. Every input and output is
a flat array of doubles; the ``meanings`` say what each index holds and end up as comments in
the generated files.
"""
from dataclasses import dataclass, field
from typing import List

import sympy as sp


@dataclass(frozen=True)
class ArrayArg:
    """A flat double array: its C/NumPy name, one SymPy entry per slot, what each slot means."""
    name: str
    entries: List[sp.Expr]
    meanings: List[str]

    @property
    def size(self):
        return len(self.entries)


@dataclass(frozen=True)
class KernelSpec:
    name: str
    doc: str
    inputs: List[ArrayArg]
    outputs: List[ArrayArg]
    equations: str = ""
    tags: List[str] = field(default_factory=list)


def flat(matrix):
    """The entries of a matrix, row-major."""
    return [matrix[i, j] for i in range(matrix.rows) for j in range(matrix.cols)]


def matrix_meanings(label, rows, cols):
    return [f"{label}[{i}][{j}]" for i in range(rows) for j in range(cols)]


def fused_spec(name, doc, parts, tags):
    """One kernel computing the outputs of several (same inputs where they share a name), so
    that one common-subexpression pass shares their trigonometry and products."""
    inputs, by_name = [], {}
    for part in parts:
        for arg in part.inputs:
            if arg.name in by_name:
                assert by_name[arg.name].entries == arg.entries, (name, arg.name)
                continue
            by_name[arg.name] = arg
            inputs.append(arg)
    outputs = [out for part in parts for out in part.outputs]
    assert len({out.name for out in outputs}) == len(outputs), name
    return KernelSpec(name, doc + " Fuses " + ", ".join(p.name for p in parts) + ".", inputs,
                      outputs, "; ".join(p.equations for p in parts), tags)
