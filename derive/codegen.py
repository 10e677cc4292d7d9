"""Render the kernel specs through the Jinja templates into generated/.

Derivation (:mod:`.specs`, :mod:`.derivatives`), printing (:mod:`.printing`) and rendering (here) stay separate.
Output is deterministic: CSE with ``order='canonical'``, numbered temporaries, no dates or
versions in the files. ``write_generated`` writes to a temporary directory and then moves the
files into place, so an interrupted run never leaves a half-written generated/.
"""
import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import List, Tuple

import jinja2
import sympy as sp

from . import charts, printing
from .spec_types import KernelSpec
from .symbols import ADDED_PARAMETERS, SEGMENT_PARAMETER_NAMES

C_EXCLUDED_TAGS = {"shape", "paper-form"}   # NumPy-only kernels (drawing, the paper's own form)

ROOT = Path(__file__).resolve().parent.parent
TEMPLATES = ROOT / "templates"
GENERATED = ROOT / "generated"

#: the kernels that also get a copy on vectors of instances (ccdyn_kernels_lanes.h): the
#: derivative recursion evaluates them for several segments at once
LANES_KERNELS = ("segment_forward_derivatives", "bending_segment_forward_derivatives")

OUTPUT_FILES = {  # generated file -> template
    "ccdyn_kernels.h": "c/kernels.h.jinja",
    "ccdyn_kernels.c": "c/kernels.c.jinja",
    "ccdyn_kernels_lanes.h": "c/kernels_lanes.h.jinja",
    "kernels.py": "numpy/kernels.py.jinja",
    "__init__.py": "python/init.py.jinja",
}


@dataclass
class PrintedKernel:
    """A spec plus its printed body for one target: what the templates read."""
    spec: KernelSpec
    temporaries: List[Tuple[str, str]]
    assignments: List[Tuple[str, int, str, str]]   # (array, index, code, meaning)


def split_added_terms(exprs):
    """(the expressions without the terms of ADDED_PARAMETERS, those terms): every entry is
    linear in each added parameter, e = e|_{c=0} + sum_c c de/dc."""
    zero = {c: 0 for c in ADDED_PARAMETERS}
    base = [e.xreplace(zero) for e in exprs]
    added = [sum((c * sp.diff(e, c) for c in ADDED_PARAMETERS if e.has(c)), sp.S.Zero)
             for e in exprs]
    for e, b, a in zip(exprs, base, added):
        if a != 0 and any(sp.diff(a, c, 2) != 0 for c in ADDED_PARAMETERS):
            raise ValueError(f"{e} is not linear in {ADDED_PARAMETERS}")
    return base, added


#: {(id(spec), printed form): (spec, CommonSubexpressions)}; the spec is kept so its id
#: stays its own
_CSE_CACHE = {}


@dataclass
class CommonSubexpressions:
    """One kernel's expressions after the common-subexpression pass, as a target prints
    them: the entries without the added parameters' terms (``reduced``, temporaries
    ``temporaries`` named t0, t1, ...) and those terms (``reduced_added`` with temporaries
    ``temporaries_added`` named u0, u1, ...; None where an entry has none)."""
    base: list
    temporaries: list
    reduced: list
    temporaries_added: list
    reduced_added: list

    def entries(self):
        """(temporaries, entries): every entry as one expression in both sets of temporaries,
        what the kernel computes (for evaluating it elsewhere, e.g. lambdify's ``cse=``)."""
        entries = [r if a is None else r + a for r, a in zip(self.reduced, self.reduced_added)]
        return self.temporaries + self.temporaries_added, entries


def common_subexpressions(spec, printer):
    """The common-subexpression pass over the spec's outputs in the form ``printer``
    prepares them (see :func:`print_kernel`). Computed once per spec and prepared form in a
    process: the C and NumPy kernels of the integrals print the same expressions, and the
    tests that evaluate a kernel's expressions reuse the pass of the rendering."""
    key = (id(spec), printer.prepared_form(spec.tags))
    if key in _CSE_CACHE:
        return _CSE_CACHE[key][1]
    exprs = [e for out in spec.outputs for e in out.entries]
    base, added = split_added_terms(exprs)
    temps, reduced = sp.cse(printer.prepare(base, spec.tags),
                            symbols=sp.numbered_symbols("t"), order="canonical")
    temps_a, extra = [], [None] * len(exprs)
    if any(a != 0 for a in added):
        temps_a, reduced_a = sp.cse(printer.prepare(added, spec.tags),
                                    symbols=sp.numbered_symbols("u"), order="canonical")
        extra = [None if a == 0 else r for a, r in zip(added, reduced_a)]
    result = CommonSubexpressions(base, list(temps), list(reduced), list(temps_a), extra)
    _CSE_CACHE[key] = (spec, result)
    return result


def print_kernel(spec, target):
    """Common subexpressions, then each output printed. The terms of the parameters that were
    added to the model later and default to 0 (symbols.ADDED_PARAMETERS) get their own
    common subexpressions (temporaries u0, u1, ...) and are printed as a second sum after the
    rest, ``old + (added)``: with the parameters 0 the added sum is an exact zero, so the
    kernel computes bit for bit what it computed before they existed."""
    printer = printing.printer_for(spec, target)
    cse = common_subexpressions(spec, printer)
    base, reduced, extra = cse.base, cse.reduced, cse.reduced_added
    def constant(expr, code):   # a vector target's constants are the value in every lane
        return f"CCDYN_LANES_SPLAT({code})" if target == "lanes" and expr.is_Number else code
    temporaries = [(str(sym), constant(expr, printer.doprint(expr)))
                   for sym, expr in cse.temporaries + cse.temporaries_added]
    assignments, k = [], 0
    for out in spec.outputs:
        for index, meaning in enumerate(out.meanings):
            code = printer.doprint(reduced[k])
            if extra[k] is not None:
                code = (f"({printer.doprint(extra[k])})" if base[k] == 0
                        else f"{code} + ({printer.doprint(extra[k])})")
            elif reduced[k].is_Number:
                code = constant(reduced[k], code)
            assignments.append((out.name, index, code, meaning))
            k += 1
    return PrintedKernel(spec, temporaries, assignments)


def environment():
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(TEMPLATES)), undefined=jinja2.StrictUndefined,
        trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True,
        autoescape=False)


def render_all(kernel_specs, latex_terms):
    env = environment()
    by_name = {s.name: s for s in kernel_specs}
    context = {
        "c_kernels": [print_kernel(s, "c") for s in kernel_specs
                      if not C_EXCLUDED_TAGS & set(s.tags)],
        "numpy_kernels": [print_kernel(s, "numpy") for s in kernel_specs],
        "lanes_kernels": [print_kernel(by_name[name], "lanes") for name in LANES_KERNELS],
        "charts": [   # every chart's switches are values of theta, whatever its series variable
            {"name": chart.name, "prefix": chart.prefix, "switch_variable": "theta",
             "series_switch": repr(float(chart.series.switch)),
             "series_levels": [repr(float(sw)) for sw, _ in charts.series_levels(chart.name)],
             "integrals": by_name[chart.prefix + "segment_integrals_series"].outputs[0].size}
            for chart in charts.CHARTS.values()],
        "segment_parameters": SEGMENT_PARAMETER_NAMES,
    }
    files = {}
    for out_name, template_name in OUTPUT_FILES.items():
        files[out_name] = env.get_template(template_name).render(template=template_name,
                                                                 **context)
    files["latex.json"] = json.dumps(latex_terms, indent=1, sort_keys=True) + "\n"
    files["manifest.json"] = json.dumps(manifest(files), indent=1, sort_keys=True) + "\n"
    return files


def input_hash():
    """Hash of everything generated/ is made from: derive/*.py and templates/**."""
    h = hashlib.sha256()
    paths = sorted(list((ROOT / "derive").glob("*.py")) + [
        p for p in TEMPLATES.rglob("*") if p.is_file()])
    for p in paths:
        h.update(str(p.relative_to(ROOT)).encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def manifest(files):
    return {
        "inputs_sha256": input_hash(),
        "files": {name: hashlib.sha256(text.encode()).hexdigest()
                  for name, text in sorted(files.items())},
        "note": "generated by `make derive` (python -m ccdyn_derive); do not edit",
    }


def write_generated(files, target=GENERATED):
    """Write every file into a fresh temporary directory, then swap it in for ``target``.

    The swap is two renames; if a previous run was interrupted between them, the old
    directory is restored first. ``target`` is never left half-written.
    """
    target = Path(target)
    old = target.with_name(target.name + ".old")
    if old.exists() and not target.exists():
        os.rename(old, target)
    tmp = Path(tempfile.mkdtemp(prefix="." + target.name + "-", dir=target.parent))
    os.chmod(tmp, 0o755)
    try:
        for name, text in files.items():
            (tmp / name).write_text(text)
        if target.exists():
            shutil.rmtree(old, ignore_errors=True)
            os.rename(target, old)
        os.rename(tmp, target)
        shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
