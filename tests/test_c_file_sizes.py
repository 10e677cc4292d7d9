"""The hand-written C of the library stays in files of one algorithm family each
(docs/architecture.md, "The C library"): no file in csrc/ over LIMIT lines."""
from ccdyn_gen.backends.c.build import CSRC

LIMIT = 700

#: Files over the limit for now.
EXPECTED_OVER = set()


def _line_counts():
    return {path.name: len(path.read_text().splitlines())
            for path in sorted(CSRC.glob("*.[ch]"))}


def test_no_hand_written_c_file_is_over_the_limit():
    counts = _line_counts()
    assert counts, f"no C files found in {CSRC}"
    over = {name: lines for name, lines in counts.items()
            if lines > LIMIT and name not in EXPECTED_OVER}
    assert over == {}, f"C files over {LIMIT} lines (split them by algorithm): {over}"


def test_every_expected_exception_still_applies():
    """An exception that no longer holds (the file was split or removed) goes from the list,
    so that the limit then covers that file too."""
    counts = _line_counts()
    stale = [name for name in EXPECTED_OVER if counts.get(name, 0) <= LIMIT]
    assert stale == [], f"remove from EXPECTED_OVER, now within {LIMIT} lines: {stale}"
