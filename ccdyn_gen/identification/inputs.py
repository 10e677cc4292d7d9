"""The recorded inputs of a motion (actuation, tip wrench) in the forms identify takes, seen
at arrays of samples and by simulate (time shifted to start at 0)."""
import numpy as np

from ..core import validation

#: relative step of the finite differences of a callable actuation in the state
FEEDBACK_STEP = 1e-6


class Signal:
    """None, a constant (size,), samples (K, size) at the data's times (linear in between),
    or a callable f(t, q, qd) -> (size,)."""

    def __init__(self, name, value, size, t, rule, zero=False):
        self.name, self.size, self.t, self.zero = name, size, t, zero
        self.callable = callable(value)
        self.value = value
        self.constant = self.samples = None
        if value is None or self.callable:
            return
        arr = validation.as_float_array(name, value)
        validation.check_finite(name, arr)
        if arr.shape == (size,):
            self.constant = arr
        elif arr.shape == (len(t), size):
            self.samples = arr
        else:
            raise ValueError(f"{name} must be None, a callable f(t, q, qd) -> ({size},), a "
                             f"constant ({size},) or one row per sample ({len(t)}, {size}) "
                             f"({rule}); got shape {arr.shape}")

    @property
    def none(self):
        return self.value is None

    def __call__(self, t, q, qd):
        """(len(t), size), or None for no signal (zeros if made with zero=True)."""
        if self.value is None:
            return np.zeros((len(t), self.size)) if self.zero else None
        if self.constant is not None:
            return np.tile(self.constant, (len(t), 1))
        if self.samples is not None:
            return np.stack([np.interp(t, self.t, col) for col in self.samples.T], axis=-1)
        out = np.array([np.asarray(self.value(tk, qk, qdk), float)
                        for tk, qk, qdk in zip(t, q, qd)])
        if out.shape != (len(t), self.size):
            raise ValueError(f"{self.name}(t, q, qd) must return shape ({self.size},); got "
                             f"{out.shape[1:]}")
        validation.check_finite(self.name, out)
        return out

    def for_simulate(self, t0):
        """What simulate takes, on a clock starting at t0."""
        if self.value is None or self.constant is not None:
            return self.constant
        if self.samples is not None:
            t, rows = self.t - t0, self.samples

            def sampled(s, q, qd):
                k = min(max(int(np.searchsorted(t, s, side="right")) - 1, 0), len(t) - 2)
                a = (s - t[k]) / (t[k + 1] - t[k])
                return (1.0 - a) * rows[k] + a * rows[k + 1]
            return sampled
        f = self.value
        return lambda s, q, qd: f(s + t0, q, qd)

    def depends_on_state(self, t, q, qd):
        """Whether a callable changes with the state (tried at three samples)."""
        if not self.callable:
            return False
        for k in (0, len(t) // 2, len(t) - 1):
            base = self.__call__(t[k:k + 1], q[k:k + 1], qd[k:k + 1])
            for x in (q, qd):
                moved = x[k:k + 1] * (1 + 1e-3) + 1e-4
                args = (moved, qd[k:k + 1]) if x is q else (q[k:k + 1], moved)
                if not np.array_equal(self.__call__(t[k:k + 1], *args), base):
                    return True
        return False

    def state_derivative(self, t, q, qd):
        """d signal / d[q, qd] by central differences, (len(t), size, 2 n)."""
        n = q.shape[-1]
        out = np.empty((len(t), self.size, 2 * n))
        for j in range(2 * n):
            x, col = (q, j) if j < n else (qd, j - n)
            h = FEEDBACK_STEP * (1.0 + np.abs(x[:, col]))
            plus, minus = x.copy(), x.copy()
            plus[:, col] += h
            minus[:, col] -= h
            if j < n:
                fp, fm = self(t, plus, qd), self(t, minus, qd)
            else:
                fp, fm = self(t, q, plus), self(t, q, minus)
            out[:, :, j] = (fp - fm) / (2 * h[:, None])
        return out
