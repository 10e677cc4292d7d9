"""docs/studies/in_plane.py (python -m ccdyn_studies.in_plane) on one short release: the
in-plane run and the run a denormal off the plane land on the same tip, on 8 of 12 and all
12 Newton coordinates, and the table prints every column."""
import io

from ccdyn_studies import in_plane


def test_in_plane_study_quick():
    rows = in_plane.measure(in_plane.QUICK, repeat=1, duration=0.1)
    assert len(rows) == 1
    row = rows[0]
    assert (row["newton_in"], row["newton_off"]) == (8, 12)
    assert row["tip_mm"] < 1e-6 and row["ms_in"] > 0 and row["ms_off"] > 0
    out = io.StringIO()
    in_plane.print_table(rows, file=out)
    text = out.getvalue()
    assert "| yz | light | 2 | disk | defaults |" in text and "in all:" in text
