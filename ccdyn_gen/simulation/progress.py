"""A cheap one-line progress display on stderr for long simulations (and animations)."""
import math
import sys
import time


class Progress:
    """A one-line progress display on stderr.

    update(t, n_rhs) after each chunk of a run; close(t, n_rhs) at the end (newline).
    update_batch(done, total, n_rhs) shows the states of a batch done instead;
    update_count(done, total, what) any count (e.g. animation frames).
    Nothing is shown before `delay` s have passed, so that short runs stay quiet. On a
    terminal the line is redrawn in place at most every 0.2 s; on a file or pipe a new line
    is written at most every 5 s."""

    def __init__(self, enabled, duration, stream=None, delay=0.0):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.duration = duration
        self.delay = delay
        self.start = time.perf_counter()
        self.last = -math.inf
        self.shown = False
        self.terminal = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = 0.2 if self.terminal else 5.0

    def _draw(self, frac, text, force):
        now = time.perf_counter()
        if now - self.start < self.delay or (not force and now - self.last < self.interval):
            return
        self.last = now
        bar = "#" * int(20 * frac)
        line = f"[ccdyn] [{bar:<20}] {text}, {now - self.start:.1f} s"
        self.stream.write(f"\r{line}" if self.terminal else f"{line}\n")
        self.stream.flush()
        self.shown = True

    def update(self, t, n_rhs, force=False):
        if not self.enabled:
            return
        frac = min(max(t / self.duration, 0.0), 1.0) if self.duration > 0 else 1.0
        self._draw(frac, f"t = {t:.3f}/{self.duration:g} s ({100 * frac:5.1f}%), "
                         f"{n_rhs} rhs calls", force)

    def update_count(self, done, total, what, extra="", force=False):
        if not self.enabled:
            return
        frac = done / total if total else 1.0
        self._draw(frac, f"{done}/{total} {what} ({100 * frac:5.1f}%){extra}",
                   force or done == total)

    def update_batch(self, done, total, n_rhs, force=False):
        self.update_count(done, total, "states", f", {n_rhs} rhs calls", force)

    def close(self, t=None, n_rhs=0):
        if self.enabled:
            if t is not None:
                self.update(t, n_rhs, force=True)
            if self.shown and self.terminal:
                self.stream.write("\n")
                self.stream.flush()
