"""The paper's Appendix (Q_v entries) transcribed exactly as printed, and checked entry by entry.

Liu & Ben-Tzvi print the 5x9 matrix Q_{i,v}(theta) = int_0^1 f_v(x) f_a(x)^T dx (Eq. 18) in their
Appendix, partly as closed forms and partly as relations between entries ("Q(3,2) = Q(2,4) =
-Q(5,6) = -Q(4,8)", "Q(:,3) = 2 Q(:,4)", ...). This module

* keeps every printed line verbatim (:data:`PRINTED_LINES`) together with its meaning as a chain
  of equal affine terms ``coef * Q(r, c) + offset`` (and the closed form, if the line has one),
* propagates the closed forms through the relations to get a value for each of the 45 entries
  (:func:`printed_q_v`), flagging entries that nothing printed determines ("not printed") and
  entries that two printed statements give different values ("conflict"),
* compares each entry with the SymPy derivation :func:`ccdyn_derive.integrals.q_v` ("paper"
  basis), symbolically and numerically (:func:`compare`), and checks every printed statement on
  its own against the derived matrix (:func:`check_statements`),
* writes each derived entry in the paper's compact notation s_theta, c_theta, s_2theta, c_2theta
  (:func:`compact`, :func:`corrected_latex`).

Nothing is fixed in the transcription: misprints stay misprints, and show up as mismatches.
Indices are 1-based here (as in the paper); ``q_v`` is 0-based.

Command line: ``ccdyn check-appendix [--json] [--strict]`` -> :func:`main`.
"""
import argparse
import json
import sys
from dataclasses import dataclass
from functools import lru_cache

import sympy as sp

from . import integrals
from .symbols import theta

ROWS, COLS = 5, 9

# the paper's shorthands (Appendix: c_theta = cos theta_i, s_theta = sin theta_i, ...)
s1, c1, s2, c2 = sp.sin(theta), sp.cos(theta), sp.sin(2 * theta), sp.cos(2 * theta)
S_TH, C_TH, S_2TH, C_2TH = sp.symbols("s_theta c_theta s_2theta c_2theta", real=True)
TRIG_SYMBOLS = {s1: S_TH, c1: C_TH, s2: S_2TH, c2: C_2TH}
LATEX_NAMES = {S_TH: r"s_{\theta}", C_TH: r"c_{\theta}",
               S_2TH: r"s_{2\theta}", C_2TH: r"c_{2\theta}"}

# theta values of the numeric check, as exact rationals, and its precision
NUMERIC_THETAS = (sp.Rational(3, 10), sp.Rational(9, 10), sp.Rational(17, 10), sp.Rational(26, 10))
NUMERIC_DIGITS = 50
NUMERIC_TOL = sp.Float("1e-35", NUMERIC_DIGITS)

_h = sp.Rational(1, 2)
t = theta


@dataclass(frozen=True)
class Term:
    """coef * Q(row, col) + offset (1-based)."""
    row: int
    col: int
    coef: sp.Expr = sp.S.One
    offset: sp.Expr = sp.S.Zero

    def solve(self, value):
        """The Q(row, col) for which this term equals value."""
        return (value - self.offset) / self.coef

    def evaluate(self, q):
        return self.coef * q + self.offset

    def __str__(self):
        q = f"Q({self.row},{self.col})"
        if self.coef == 1:
            s = q
        elif self.coef == -1:
            s = "-" + q
        else:
            s = f"{self.coef}*{q}"
        if self.offset == 0:
            return s
        if self.coef == -1:
            return f"{self.offset} - {q}"
        return f"{s} {'-' if self.offset < 0 else '+'} {abs(self.offset)}"


@dataclass(frozen=True)
class Statement:
    """One printed line: all ``terms`` are equal, and equal ``value`` if the line gives one."""
    line: str                 # the Appendix line, verbatim (LaTeX as printed)
    terms: tuple
    value: sp.Expr = None     # the closed form printed on the line, as printed


def _T(row, col, coef=1, offset=0):
    return Term(row, col, sp.sympify(coef), sp.sympify(offset))


def _V(r, c):
    return r"\mathbf{Q}_{i,v}" + f"({r},{c})"


# ---------------------------------------------------------------------------------------------
# The Appendix, line by line, in the order printed. `line` quotes the paper; `terms` / `value`
# say what the line states. Column relations Q(:,3) = 2Q(:,4) and Q(:,7) = 2Q(:,8) are expanded
# into one statement per row (same `line`).
# ---------------------------------------------------------------------------------------------
PRINTED_LINES = [
    r"\mathbf{Q}_{i,v}(1,1) &= 1",
    r"\mathbf{Q}_{i,v}(2,1) &= \mathbf{Q}_{i,v}(1,2) = (1 - c_\theta)/\theta_i",
    r"\mathbf{Q}_{i,v}(3,1) &= \mathbf{Q}_{i,v}(1,4) = (-1 + c_\theta + \theta_i s_\theta)/\theta_i^2",
    r"\mathbf{Q}_{i,v}(4,1) &= \mathbf{Q}_{i,v}(1,6) = -s_\theta/\theta_i",
    r"\mathbf{Q}_{i,v}(5,1) &= \mathbf{Q}_{i,v}(1,8) = (-\theta_i c_\theta + s_\theta)/\theta_i^2",
    r"\mathbf{Q}_{i,v}(2,2) &= 1 - \mathbf{Q}_{i,v}(4,6) = 1/2 - s_{2\theta}/(4\theta_i)",
    r"\mathbf{Q}_{i,v}(3,2) &= (-2\theta_i c_{2\theta} + s_{2\theta})/(8\theta_i^2)",
    r"\mathbf{Q}_{i,v}(3,2) &= \mathbf{Q}_{i,v}(2,4) = -\mathbf{Q}_{i,v}(5,6) = -\mathbf{Q}_{i,v}(4,8)",
    r"\mathbf{Q}_{i,v}(4,2) &= \mathbf{Q}_{i,v}(2,6) = (s_{2\theta} - 1)/(4\theta_i)",
    r"\mathbf{Q}_{i,v}(5,2) &= \mathbf{Q}_{i,v}(2,8) = (1 - c_{2\theta} - 2\theta_i s_{2\theta} + 2\theta_i^2)/(8\theta_i^2)",
    r"\mathbf{Q}_{i,v}(3,4) &= (4\theta_i^3 + 6\theta_i c_{2\theta} + (6\theta_i^2 - 3)s_{2\theta})/(24\theta_i^3)",
    r"\mathbf{Q}_{i,v}(3,4) &= -\mathbf{Q}_{i,v}(4,9)",
    r"\mathbf{Q}_{i,v}(4,4) &= \mathbf{Q}_{i,v}(3,6) = \mathbf{Q}_{i,v}(5,2) - 1/2",
    r"\mathbf{Q}_{i,v}(5,4) &= (-1 + (1 - 2\theta_i^2)c_{2\theta} + 2\theta_i s_{2\theta})/(8\theta_i^3)",
    r"\mathbf{Q}_{i,v}(5,4) &= \mathbf{Q}_{i,v}(4,5) = \mathbf{Q}_{i,v}(3,8) = \mathbf{Q}_{i,v}(2,9)",
    r"\mathbf{Q}_{i,v}(:,3) &= 2\mathbf{Q}_{i,v}(:,4)",
    r"\mathbf{Q}_{i,v}(1,5) &= (2 + (\theta_i^2 - 2)c_\theta - 2\theta_i s_\theta)/\theta_i^3",
    r"\mathbf{Q}_{i,v}(2,5) &= -\mathbf{Q}_{i,v}(5,8) = \mathbf{Q}_{i,v}(3,4) - 1/3",
    r"\mathbf{Q}_{i,v}(3,5) &= (2\theta_i(2\theta_i^2 - 3)c_{2\theta} - (6\theta_i^2 - 3)s_{2\theta})/(16\theta_i^4)",
    r"\mathbf{Q}_{i,v}(3,5) &= -\mathbf{Q}_{i,v}(5,9)",
    r"\mathbf{Q}_{i,v}(5,5) &= (3 + 2\theta_i(2\theta_i^2 - 3)s_{2\theta} + (6\theta_i^2 - 3)c_{2\theta} - 2\theta_i^4)/(16\theta_i^4)",
    r"\mathbf{Q}_{i,v}(5,5) &= \mathbf{Q}_{i,v}(3,9) - 1/4",
    r"\mathbf{Q}_{i,v}(:,7) &= 2\mathbf{Q}_{i,v}(:,8)",
    r"\mathbf{Q}_{i,v}(1,9) &= ((\theta_i^2 - 2)s_\theta + 2\theta_i c_\theta)/\theta_i^3",
]
_L = PRINTED_LINES

STATEMENTS = (
    Statement(_L[0], (_T(1, 1),), sp.S.One),
    Statement(_L[1], (_T(2, 1), _T(1, 2)), (1 - c1) / t),
    Statement(_L[2], (_T(3, 1), _T(1, 4)), (-1 + c1 + t * s1) / t ** 2),
    Statement(_L[3], (_T(4, 1), _T(1, 6)), -s1 / t),
    Statement(_L[4], (_T(5, 1), _T(1, 8)), (-t * c1 + s1) / t ** 2),
    Statement(_L[5], (_T(2, 2), _T(4, 6, -1, 1)), _h - s2 / (4 * t)),
    Statement(_L[6], (_T(3, 2),), (-2 * t * c2 + s2) / (8 * t ** 2)),
    Statement(_L[7], (_T(3, 2), _T(2, 4), _T(5, 6, -1), _T(4, 8, -1))),
    Statement(_L[8], (_T(4, 2), _T(2, 6)), (s2 - 1) / (4 * t)),
    Statement(_L[9], (_T(5, 2), _T(2, 8)), (1 - c2 - 2 * t * s2 + 2 * t ** 2) / (8 * t ** 2)),
    Statement(_L[10], (_T(3, 4),), (4 * t ** 3 + 6 * t * c2 + (6 * t ** 2 - 3) * s2) / (24 * t ** 3)),
    Statement(_L[11], (_T(3, 4), _T(4, 9, -1))),
    Statement(_L[12], (_T(4, 4), _T(3, 6), _T(5, 2, 1, -_h))),
    Statement(_L[13], (_T(5, 4),), (-1 + (1 - 2 * t ** 2) * c2 + 2 * t * s2) / (8 * t ** 3)),
    Statement(_L[14], (_T(5, 4), _T(4, 5), _T(3, 8), _T(2, 9))),
    *(Statement(_L[15], (_T(r, 3), _T(r, 4, 2))) for r in range(1, ROWS + 1)),
    Statement(_L[16], (_T(1, 5),), (2 + (t ** 2 - 2) * c1 - 2 * t * s1) / t ** 3),
    Statement(_L[17], (_T(2, 5), _T(5, 8, -1), _T(3, 4, 1, -sp.Rational(1, 3)))),
    Statement(_L[18], (_T(3, 5),),
              (2 * t * (2 * t ** 2 - 3) * c2 - (6 * t ** 2 - 3) * s2) / (16 * t ** 4)),
    Statement(_L[19], (_T(3, 5), _T(5, 9, -1))),
    Statement(_L[20], (_T(5, 5),),
              (3 + 2 * t * (2 * t ** 2 - 3) * s2 + (6 * t ** 2 - 3) * c2 - 2 * t ** 4) / (16 * t ** 4)),
    Statement(_L[21], (_T(5, 5), _T(3, 9, 1, -sp.Rational(1, 4)))),
    *(Statement(_L[22], (_T(r, 7), _T(r, 8, 2))) for r in range(1, ROWS + 1)),
    Statement(_L[23], (_T(1, 9),), ((t ** 2 - 2) * s1 + 2 * t * c1) / t ** 3),
)


def is_zero(expr):
    """Exact zero test for the expressions here (polynomials in theta, 1/theta, sin, cos)."""
    return sp.expand(sp.powsimp(sp.expand(sp.sympify(expr).rewrite(sp.exp)))) == 0


def equal(a, b):
    return is_zero(sp.sympify(a) - sp.sympify(b))


def _line_label(stmt):
    """The printed line as a plain string, without the LaTeX alignment marker."""
    return stmt.line.replace("&", "").replace(r"\mathbf{Q}_{i,v}", "Q").replace("  ", " ")


@lru_cache(maxsize=None)
def _propagate(statements=STATEMENTS):
    """Values of the entries that the printed Appendix determines.

    Returns (values, provenance, conflicts): values {(r, c): expr}; provenance {(r, c): dict with
    "source" (the line that fixed the value), "via" (entry it was carried from, or None for a
    printed closed form), "derivation" (human-readable chain), "sources" (every line naming the
    entry)}; conflicts {(r, c): [dicts with the competing values and lines]}.
    """
    values, prov, conflicts = {}, {}, {}
    sources = {}
    for stmt in statements:
        for term in stmt.terms:
            sources.setdefault((term.row, term.col), [])
            if stmt.line not in sources[(term.row, term.col)]:
                sources[(term.row, term.col)].append(stmt.line)

    def assign(key, value, stmt, via, how):
        if key in values:
            if not equal(values[key], value):
                conflicts.setdefault(key, [{"value": values[key], "source": prov[key]["source"],
                                            "derivation": prov[key]["derivation"]}])
                if not any(alt["source"] == stmt.line and equal(alt["value"], value)
                           for alt in conflicts[key]):
                    conflicts[key].append({"value": value, "source": stmt.line,
                                           "derivation": how})
            return False
        values[key] = value
        prov[key] = {"source": stmt.line, "via": via, "derivation": how}
        return True

    # closed forms first (in printed order), then carry them through the relations to a fixpoint
    for stmt in statements:
        if stmt.value is not None:
            for term in stmt.terms:
                how = f"{term} = printed closed form" if term.coef == 1 and term.offset == 0 \
                    else f"{term} = printed closed form, solved for Q({term.row},{term.col})"
                assign((term.row, term.col), term.solve(stmt.value), stmt, None, how)
    changed = True
    while changed:
        changed = False
        for stmt in statements:
            known = [tm for tm in stmt.terms if (tm.row, tm.col) in values]
            if not known:
                continue
            ref = known[0]
            chain_value = ref.evaluate(values[(ref.row, ref.col)])
            for term in stmt.terms:
                key = (term.row, term.col)
                if term is ref:
                    continue
                how = f"{term} = {ref}"
                if key in values:
                    # a second route to an entry that already has a value: check agreement
                    if not equal(term.evaluate(values[key]), chain_value):
                        assign(key, term.solve(chain_value), stmt, (ref.row, ref.col), how)
                    continue
                assign(key, term.solve(chain_value), stmt, (ref.row, ref.col), how)
                changed = True
    for key in prov:
        prov[key]["sources"] = sources.get(key, [])
    return values, prov, conflicts


def printed_q_v(statements=STATEMENTS):
    """The Appendix as printed: ({(row, col): expr} 1-based, provenance, conflicts).

    Only entries determined by something printed are in the value dict; see :func:`not_printed`.
    Expressions use sin(theta), cos(theta), sin(2 theta), cos(2 theta) of ``symbols.theta``.
    provenance[(r, c)] has "source" (the printed line that fixed the value), "via", "derivation"
    and "sources" (every printed line naming the entry, e.g. two for Q(3,2)).
    ``statements`` can be replaced (tests use it to exercise the conflict detection).
    """
    values, prov, conflicts = _propagate(tuple(statements))
    return dict(values), {k: dict(v) for k, v in prov.items()}, dict(conflicts)


def not_printed(statements=STATEMENTS):
    """1-based entries that nothing printed in the Appendix determines."""
    values = _propagate(tuple(statements))[0]
    return [(r, c) for r in range(1, ROWS + 1) for c in range(1, COLS + 1) if (r, c) not in values]


def derived_q_v():
    """Q_v derived with SymPy from f_v (Eq. 14) and f_a (Eq. 17), paper basis, 5x9 (0-based)."""
    return integrals.q_v("paper")


# ---------------------------------------------------------------------------------------------
# compact notation: numerator polynomial in theta, s_theta, c_theta, s_2theta, c_2theta over
# an integer times a power of theta
# ---------------------------------------------------------------------------------------------
def compact(expr):
    """expr as N(theta, s_theta, c_theta, s_2theta, c_2theta) / (k theta^n), with symbols.

    Products of sines and cosines are turned into multiple angles (via exponentials), so the
    result is unique; it is checked to equal expr.
    """
    z = sp.Symbol("z_", nonzero=True)
    e = sp.expand(sp.sympify(expr).rewrite(sp.exp).subs(sp.exp(sp.I * theta), z))
    e = sp.expand(sp.powsimp(e).subs(sp.exp(sp.I * theta), z).subs(sp.exp(-sp.I * theta), 1 / z))
    e = sp.expand(e.subs(sp.exp(2 * sp.I * theta), z ** 2).subs(sp.exp(-2 * sp.I * theta), z ** -2))
    if e.has(sp.exp):
        raise ValueError(f"compact: cannot reduce {expr}")
    coeffs = sp.collect(e, z, evaluate=False)
    by_power = {}
    for k, v in coeffs.items():
        n = int(sp.Poly(k * z ** 4, z).degree()) - 4   # k is 1, z, z**2, z**-1, z**-2 ...
        by_power[n] = by_power.get(n, 0) + v
    if max(abs(n) for n in by_power) > 2:
        raise ValueError(f"compact: angle multiple > 2 in {expr}")
    cos_sym = {1: C_TH, 2: C_2TH}
    sin_sym = {1: S_TH, 2: S_2TH}
    out = sp.expand(by_power.get(0, 0))
    for n in (1, 2):
        a, b = by_power.get(n, 0), by_power.get(-n, 0)
        out += sp.expand(a + b) * cos_sym[n] + sp.expand(sp.I * (a - b)) * sin_sym[n]
    out = sp.expand(out)
    if out.has(sp.I):
        raise ValueError(f"compact: non-real result for {expr}")
    num, den = sp.fraction(sp.together(out))
    num = sp.expand(num)
    gens = (theta, S_TH, C_TH, S_2TH, C_2TH)
    if num == 0:
        return sp.S.Zero
    content, prim = sp.Poly(num, *gens).primitive()
    # keep a positive leading constant; the sign stays in the numerator
    result = prim.as_expr() * content / den
    back = result.subs({S_TH: s1, C_TH: c1, S_2TH: s2, C_2TH: c2})
    if not is_zero(back - expr):
        raise AssertionError(f"compact form of {expr} is wrong: {result}")
    return result


def to_symbols(expr):
    """Replace sin/cos of theta and 2 theta by the paper's s_theta, ... symbols (no simplifying)."""
    return sp.sympify(expr).xreplace(TRIG_SYMBOLS)


def latex(expr):
    return sp.latex(expr, symbol_names=LATEX_NAMES)


def text(expr):
    return sp.sstr(expr)


def corrected(row, col):
    """The correct (derived) entry Q_v(row, col), 1-based, in compact notation."""
    return compact(derived_q_v()[row - 1, col - 1])


def corrected_latex(row, col):
    """LaTeX of the correct entry Q_v(row, col), 1-based, in the paper's notation."""
    return latex(corrected(row, col))


# ---------------------------------------------------------------------------------------------
# comparison
# ---------------------------------------------------------------------------------------------
def numeric_diff(a, b, thetas=NUMERIC_THETAS, digits=NUMERIC_DIGITS):
    """max |a - b| over thetas, each evaluated with `digits` significant digits (mpmath)."""
    worst = sp.Float(0, digits)
    for th in thetas:
        va = sp.sympify(a).evalf(digits, subs={theta: th})
        vb = sp.sympify(b).evalf(digits, subs={theta: th})
        worst = max(worst, abs(va - vb))
    return worst


def _compare_entry(printed, derived):
    """(symbolic_equal, numeric_equal, max_abs_diff)."""
    sym = is_zero(printed - derived)
    diff = numeric_diff(printed, derived)
    return sym, bool(diff <= NUMERIC_TOL), diff


def _compare(derived):
    values, prov, conflicts = _propagate()
    rows = []
    for r in range(1, ROWS + 1):
        for c in range(1, COLS + 1):
            d = sp.sympify(derived[r - 1, c - 1])
            dc = compact(d)
            item = {"entry": [r, c]}
            if (r, c) not in values:
                item.update({"status": "not printed", "printed": "", "derived": latex(dc),
                             "derived_text": text(dc), "source": None, "sources": [],
                             "derivation": None, "symbolic_match": None,
                             "numeric_match": None, "max_abs_diff": None, "conflict": False})
                rows.append(item)
                continue
            p = values[(r, c)]
            sym, num, diff = _compare_entry(p, d)
            ok = sym and num
            # a conflicting entry matches only if every printed value matches
            alternatives = []
            for alt in conflicts.get((r, c), []):
                asym, anum, adiff = _compare_entry(alt["value"], d)
                alternatives.append({"printed": latex(to_symbols(alt["value"])),
                                     "source": alt["source"], "derivation": alt["derivation"],
                                     "match": bool(asym and anum)})
                ok = ok and asym and anum
            item.update({
                "status": "match" if ok else "mismatch",
                "printed": latex(to_symbols(p)),
                "derived": latex(dc),
                "printed_text": text(to_symbols(p)),
                "derived_text": text(dc),
                "source": prov[(r, c)]["source"],
                "sources": list(prov[(r, c)]["sources"]),
                "derivation": prov[(r, c)]["derivation"],
                "via": list(prov[(r, c)]["via"]) if prov[(r, c)]["via"] else None,
                "symbolic_match": bool(sym),
                "numeric_match": bool(num),
                "max_abs_diff": float(diff),
                "conflict": (r, c) in conflicts,
            })
            if alternatives:
                item["printed_alternatives"] = alternatives
            rows.append(item)
    return rows


@lru_cache(maxsize=1)
def _compare_default():
    return json.dumps(_compare(derived_q_v()))


def compare(derived=None):
    """One dict per entry of Q_v (45, row-major, 1-based "entry": [row, col]).

    Keys: "entry", "status" ("match" | "mismatch" | "not printed"), "printed" (LaTeX of the
    printed value, after carrying relations), "derived" (LaTeX of the derived value in compact
    notation; for a mismatch this is the corrected entry), and extras: "printed_text",
    "derived_text", "source" (the printed line that fixes the value), "sources" (all lines naming
    the entry), "derivation", "via", "symbolic_match", "numeric_match", "max_abs_diff" (at
    theta in NUMERIC_THETAS, 50 digits), "conflict" (+ "printed_alternatives" if True).
    An entry matches only if the symbolic and the numeric test both say so.
    """
    if derived is None:
        return json.loads(_compare_default())
    return _compare(sp.Matrix(derived))


def mismatches(derived=None):
    """[(row, col)] of entries whose printed value differs from the derived one."""
    return [tuple(e["entry"]) for e in compare(derived) if e["status"] == "mismatch"]


def check_statements(derived=None):
    """Check every printed statement on its own against the derived matrix.

    For each statement, each term is evaluated on the derived Q_v; the statement holds if all of
    them are equal, and equal the printed closed form if there is one. Tells a wrong printed
    closed form (propagated through correct relations) from a wrong relation.
    Returns a list of dicts {"line", "terms", "closed_form_ok" (None if none printed),
    "relation_ok" (None if a single term), "holds"}.
    """
    Q = derived_q_v() if derived is None else sp.Matrix(derived)
    out = []
    for stmt in STATEMENTS:
        vals = [tm.evaluate(Q[tm.row - 1, tm.col - 1]) for tm in stmt.terms]
        rel = None if len(vals) < 2 else all(equal(vals[0], v) for v in vals[1:])
        cf = None if stmt.value is None else equal(vals[0], stmt.value)
        out.append({"line": stmt.line, "terms": [str(tm) for tm in stmt.terms],
                    "closed_form_ok": cf, "relation_ok": rel,
                    "holds": (cf is not False) and (rel is not False)})
    return out


# ---------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------
def _table(rows):
    lines = []
    w = max(len(r.get("printed_text", "")) for r in rows)
    w = min(max(w, 7), 70)
    lines.append(f"{'entry':<8} {'status':<11} {'printed':<{w}}  derived")
    lines.append("-" * (8 + 1 + 11 + 1 + w + 2 + 40))
    for r in rows:
        entry = f"({r['entry'][0]},{r['entry'][1]})"
        printed = r.get("printed_text", "") or "-"
        flag = r["status"] + ("*" if r.get("conflict") else "")
        lines.append(f"{entry:<8} {flag:<11} {printed:<{w}}  {r['derived_text']}")
    n_mis = sum(r["status"] == "mismatch" for r in rows)
    n_np = sum(r["status"] == "not printed" for r in rows)
    n_ok = sum(r["status"] == "match" for r in rows)
    lines.append("")
    lines.append(f"{len(rows)} entries: {n_ok} match, {n_mis} mismatch, {n_np} not printed"
                 + ("  (* = printed statements conflict)" if any(r.get("conflict") for r in rows)
                    else ""))
    lines.append("s_theta = sin(theta), c_theta = cos(theta), s_2theta = sin(2 theta), "
                 "c_2theta = cos(2 theta); derived = int_0^1 f_v f_a^T dx (SymPy), "
                 "checked symbolically and at theta = "
                 + ", ".join(str(float(v)) for v in NUMERIC_THETAS) + ".")
    return "\n".join(lines)


def main(argv=None):
    """``ccdyn check-appendix [--json] [--strict]``; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="ccdyn check-appendix",
        description="Compare the paper's Appendix (Q_v entries, transcribed as printed) with "
                    "Q_v = int_0^1 f_v f_a^T dx derived with SymPy.")
    parser.add_argument("--json", action="store_true",
                        help="print a JSON list, one object per entry (entry [row, col] 1-based, "
                             "status, printed, derived as LaTeX, plus details)")
    parser.add_argument("--strict", action="store_true",
                        help="exit with status 1 if any entry mismatches")
    args = parser.parse_args(argv)
    rows = compare()
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print(_table(rows))
    if args.strict and any(r["status"] == "mismatch" for r in rows):
        return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
