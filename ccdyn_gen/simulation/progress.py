"""A cheap one-line progress display on stderr for long simulations."""
import math
import sys
import time


class Progress:
    """A one-line progress display on stderr (redrawn at most every 0.2 s).

    update(t, n_rhs) after each chunk of a run; close(t, n_rhs) at the end (newline).
    With `total` states (a batch), update_batch(done) shows states done instead."""

    def __init__(self, enabled, duration, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.duration = duration
        self.start = time.perf_counter()
        self.last = -math.inf
        self.shown = False

    def _draw(self, frac, text, force):
        now = time.perf_counter()
        if not force and now - self.last < 0.2:
            return
        self.last = now
        bar = "#" * int(20 * frac)
        self.stream.write(f"\r[ccdyn] [{bar:<20}] {text}, {now - self.start:.1f} s")
        self.stream.flush()
        self.shown = True

    def update(self, t, n_rhs, force=False):
        if not self.enabled:
            return
        frac = min(max(t / self.duration, 0.0), 1.0) if self.duration > 0 else 1.0
        self._draw(frac, f"t = {t:.3f}/{self.duration:g} s ({100 * frac:5.1f}%), "
                         f"{n_rhs} rhs calls", force)

    def update_batch(self, done, total, n_rhs, force=False):
        if not self.enabled:
            return
        frac = done / total if total else 1.0
        self._draw(frac, f"{done}/{total} states ({100 * frac:5.1f}%), {n_rhs} rhs calls",
                   force)

    def close(self, t=None, n_rhs=0):
        if self.enabled:
            if t is not None:
                self.update(t, n_rhs, force=True)
            if self.shown:
                self.stream.write("\n")
                self.stream.flush()
