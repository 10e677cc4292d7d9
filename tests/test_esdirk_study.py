"""docs/studies/esdirk_work.py (python -m ccdyn_studies.esdirk_work): its two parts on the
smallest cases, and what they print."""
import io

from ccdyn_studies import esdirk_work


def test_the_work_rows_count_the_integrators_evaluations():
    rows = esdirk_work.work(arcs=(2,), settings={"defaults": {}}, dampings=("table1",))
    assert len(rows) == 1 and rows[0]["status"] == 0
    row = rows[0]
    assert row["evaluations"] >= 3 * row["steps"] > 0 and 0 < row["error_mm"] < 2.0   # 1.37
    out = io.StringIO()
    esdirk_work.print_work(rows, file=out)
    assert "| table1 | 2 | defaults |" in out.getvalue()
    assert f"table1: {row['evaluations']} evaluations in all" in out.getvalue()


def test_a_bent_start_at_rest_runs_and_the_summary_counts_the_failures():
    rows = esdirk_work.starts(arcs=(16,), bends=(1.25e-3,), in_plane=(0.0,), duration=0.05,
                              dampings=("table1",), slice_inertias=("none",))
    assert [r["status"] for r in rows] == [0]
    out = io.StringIO()
    esdirk_work.print_starts(rows + [dict(rows[0], status=-1, message="stopped")], file=out)
    text = out.getvalue()
    assert "failed: table1, 16 arcs, slice_inertia=none, ty 0.00125, tx 0: stopped" in text
    assert text.rstrip().endswith("1 of 2 releases from a bent state stopped early")


def test_the_orders_part_times_both_esdirks_on_the_same_tolerances():
    rows = esdirk_work.orders(arcs=(2,), rtols={"defaults": None}, dampings=("table1",),
                              repeat=1)
    assert [r["method"] for r in rows] == ["esdirk3", "esdirk4"]
    assert all(r["status"] == 0 and r["wall_ms"] > 0 for r in rows)
    third, fourth = rows
    assert fourth["steps"] < third["steps"]                  # the fourth order's longer steps
    assert abs(fourth["error_mm"] - third["error_mm"]) < 0.05   # the arcs' error dominates
    out = io.StringIO()
    esdirk_work.print_orders(rows, file=out)
    text = out.getvalue()
    assert text.count("| table1 | 2 | defaults |") == 1
    assert "table1: esdirk3 " in text and " in all (" in text


def test_a_bent_start_runs_on_the_fourth_order_esdirk():
    rows = esdirk_work.starts(arcs=(16,), bends=(1.25e-3,), in_plane=(0.0,), duration=0.05,
                              dampings=("table1",), slice_inertias=("none",), method="esdirk4")
    assert [r["status"] for r in rows] == [0]


def test_the_planes_part_measures_both_esdirks_against_a_tight_run():
    rows = esdirk_work.planes(arcs=(2,), gravities={"-y": None}, rtols=(1.5e-5,),
                              slice_inertias=("none",))
    assert [r["method"] for r in rows] == ["esdirk3", "esdirk4"]
    assert all(0 < r["worst_mm"] < 0.1 and r["wall_s"] > 0 for r in rows)   # the criterion
    assert all(r["where"] == (2, "none", "-y") for r in rows)
    out = io.StringIO()
    esdirk_work.print_planes(rows, file=out)
    assert "| esdirk4 | 1.5e-05 |" in out.getvalue() and "| 2, none, -y |" in out.getvalue()
