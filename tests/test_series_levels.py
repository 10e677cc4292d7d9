"""The shorter series kernels near straight (derive/series.py) lose nothing: on its range each
agrees with the full series to the last bits, entry by entry, and the C dispatch picks them."""
import functools
import re
from pathlib import Path

import numpy as np
import pytest

from ccdyn_derive import charts
from ccdyn_kernels import kernels as nk
from ccdyn_gen import Robot

HEADER = Path(__file__).resolve().parent.parent / "generated" / "ccdyn_kernels.h"


@functools.lru_cache(maxsize=None)
def derived_levels(name):
    """([(switch, order)], the full series kernel's name, whether it is in theta^2): the
    derivation's (about a minute of SymPy, shared with the derivation worker's specs)."""
    chart = charts.CHARTS[name]
    return (charts.series_levels(name), chart.prefix + "segment_integrals_series",
            chart.series.variable != chart.series.in_theta)


def header_switches(name):
    """The switches the generated header gives the C dispatch (CCDYN_<CHART>_SERIES_SWITCH_k)."""
    found = re.findall(rf"#define CCDYN_{name.upper()}_SERIES_SWITCH_(\d+) (\S+)",
                       HEADER.read_text())
    return [float(value) for _, value in sorted(found, key=lambda kv: int(kv[0]))]


def _integrals(name, theta, squared):
    arg = np.array([theta * theta if squared else theta])
    return np.concatenate(getattr(nk, name)(arg))


@pytest.mark.slow  # the SymPy series (in the derivation's worker)
@pytest.mark.xdist_group("derivation")
@pytest.mark.parametrize("chart", sorted(charts.CHARTS))
def test_each_shorter_series_matches_the_full_series_on_its_range(chart):
    levels, full, squared = derived_levels(chart)
    assert [switch for switch, _ in levels] == header_switches(chart)
    rng = np.random.default_rng(7)
    assert [s for s, _ in levels] == sorted(s for s, _ in levels)
    for k, (switch, order) in enumerate(levels):
        for theta in list(rng.uniform(0.0, switch, 40)) + [0.0, switch * (1 - 1e-12)]:
            short = _integrals(f"{full}_{k}", theta, squared)
            exact = _integrals(full, theta, squared)
            err = np.abs(short - exact)
            assert np.all(err <= 4e-16 * np.abs(exact) + 1e-300), (chart, k, theta, err.max())


@pytest.mark.slow  # the SymPy series (in the derivation's worker)
@pytest.mark.xdist_group("derivation")
def test_orders_decrease_towards_straight_and_the_last_range_ends_at_the_switch():
    for chart in charts.CHARTS:
        levels = derived_levels(chart)[0]
        orders = [order for _, order in levels]
        assert orders == sorted(orders) and orders[0] < orders[-1]
        settings = charts.CHARTS[chart].series
        assert levels[-1][0] == settings.switch
        assert orders[-1] <= settings.order


@pytest.mark.parametrize("coordinates", ["paper", "bending"])
def test_c_dynamics_across_the_switches_match_numpy(coordinates):
    """The C library switches kernels at every level; the NumPy backend uses the full series:
    both agree on both sides of each switch."""
    rc = Robot.paper(2, backend="c", coordinates=coordinates)
    rn = Robot.paper(2, backend="numpy", coordinates=coordinates)
    switches = header_switches(coordinates)
    assert len(switches) >= 3
    rng = np.random.default_rng(3)
    for switch in switches:
        for theta in (switch * (1 - 1e-9), switch * (1 + 1e-9)):
            q = (np.array([theta, 0.25 / theta, 0.4, 0.3, 0.8, -0.2]) if coordinates == "paper"
                 else np.array([theta * 0.6, theta * 0.8, 0.25, 0.1, -0.2, 0.26]))
            qd, qdd = rng.normal(size=6), rng.normal(size=6)
            for f in ("generalized_forces", "mass_matrix"):
                args = (q,) if f == "mass_matrix" else (q, qd, qdd)
                a, b = getattr(rc, f)(*args), getattr(rn, f)(*args)
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())
