"""How a family of the compiled loop's integrators describes its options (:mod:`.cvode`,
:mod:`.esdirk`: ``OPTIONS``): each option's name, default and check, and how its value
becomes its entry of ``ccdyn_cvode_create``'s flat array of options (one double; the C
integrator's file names the entries and checks them again, see csrc/ccdyn_cvode.h,
ccdyn_cvode_options). The handle (:mod:`.handle`) fills the array by name, so a new option is
its line in the family's ``OPTIONS`` and its name and use in the integrator's C file."""
import math
import numbers
from typing import Callable, NamedTuple


class Option(NamedTuple):
    """One integrator option: its default (what None and leaving it out mean), encode(name,
    value) -> the float of its C entry (ValueError naming the option and the rule it broke),
    and whether solve_ivp takes the same keyword (kept when simulate falls back to it)."""
    default: object
    encode: Callable
    solve_ivp: bool = False


def choice(codes, default):
    """One of the names of codes (a dict name -> its C value)."""
    def encode(name, value):
        if not isinstance(value, str) or value not in codes:
            raise ValueError(f"{name} must be one of {sorted(codes)}, got {value!r}")
        return float(codes[value])
    return Option(default, encode)


def whole(meaning_of_zero):
    """A whole number >= 1, or None / 0 for meaning_of_zero (e.g. "no limit")."""
    def encode(name, value):
        if value is None:
            return 0.0
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
            raise ValueError(f"{name} must be a whole number >= 1 (None or 0: "
                             f"{meaning_of_zero}), got {value!r}")
        return float(value)
    return Option(None, encode)


def step(meaning_of_zero, solve_ivp=True):
    """A step size in seconds, finite and > 0, or None / 0 (and inf) for meaning_of_zero."""
    def encode(name, value):
        if value is None:
            return 0.0
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or math.isnan(value) \
                or value < 0:
            raise ValueError(f"{name} must be a step size >= 0 in seconds (None or 0: "
                             f"{meaning_of_zero}), got {value!r}")
        return 0.0 if math.isinf(value) else float(value)
    return Option(None, encode, solve_ivp)


def resolve(table, given):
    """(values, entries) of a family's options: every option of the table at its given value
    or its default (None given means the default), and their C entries by name."""
    values = {name: option.default if given.get(name) is None else given[name]
              for name, option in table.items()}
    return values, {name: table[name].encode(name, value) for name, value in values.items()}
