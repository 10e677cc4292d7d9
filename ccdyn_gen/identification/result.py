"""Identification: what identify returns (docs/identification.md)."""
import numpy as np


class Identification:
    """The result of :func:`ccdyn_gen.identify`.

    robot: the robot with the fitted values; values, std, start: dicts label -> fitted value,
    its standard error, the start value (labels: "bending_stiffness[0]" for section 0,
    "damping" for a value shared by all sections, "tip_mass"); residual: rms of
    q_model - q_data per coordinate (3N,) (output error: the simulated q; equation error: the
    generalized-force residual, in N m or N); method: "output" or "equation";
    equation_error: the equation-error estimate (dict values, std); q0, qd0: the fitted
    initial state (output error); iterations; report(): a printable summary (also str())."""

    def __init__(self, robot, parameters, values, std, start, residual, method, units,
                 equation_error=None, q0=None, qd0=None, iterations=0, samples=0,
                 descriptions=None, notes=()):
        labels = [p.label for p in parameters]
        self.robot = robot
        self.parameters = list(parameters)
        self.values = dict(zip(labels, map(float, values)))
        self.std = dict(zip(labels, map(float, std)))
        self.start = dict(zip(labels, map(float, start)))
        self.residual = np.asarray(residual, float)
        self.method = method
        self.units = dict(zip(labels, units))
        self.descriptions = dict(zip(labels, descriptions or [""] * len(labels)))
        self.equation_error = equation_error
        self.q0, self.qd0 = q0, qd0
        self.iterations = int(iterations)
        self.samples = int(samples)
        self.notes = list(notes)

    def report(self):
        title = {"output": "output error (simulated q matched to the data)",
                 "equation": "equation error (regressor at smoothed states)"}[self.method]
        lines = [f"ccdyn identification: {title}",
                 f"{self.samples} samples of {self.robot.n_dof} coordinates; "
                 f"{len(self.values)} parameter(s)"
                 + (f"; {self.iterations} iteration(s)" if self.method == "output" else ""),
                 "",
                 "| parameter | unit | start | equation error | fitted | std | std / value |",
                 "|---|---|---|---|---|---|---|"]
        ee = self.equation_error["values"] if self.equation_error else {}
        for label, value in self.values.items():
            std = self.std[label]
            rel = f"{std / abs(value):.2%}" if value else "-"
            lines.append(f"| {label} | {self.units[label]} | {self.start[label]:.6g} | "
                         f"{ee.get(label, float('nan')):.6g} | {value:.6g} | {std:.3g} | "
                         f"{rel} |")
        what = ("rms of q_model - q_data per coordinate" if self.method == "output"
                else "rms of the equation residual per coordinate (N m or N)")
        lines += ["", f"{what}: " + ", ".join(f"{r:.3g}" for r in self.residual)]
        if self.qd0 is not None:
            lines.append("initial velocity (fitted): " + ", ".join(f"{v:.6g}" for v in self.qd0))
        lines += [f"note: {note}" for note in self.notes]
        return "\n".join(lines)

    def __str__(self):
        return self.report()

    def __repr__(self):
        body = ", ".join(f"{k}={v:.6g}±{self.std[k]:.2g}" for k, v in self.values.items())
        return f"Identification({self.method}: {body})"

    def to_dict(self):
        """JSON-able summary."""
        return dict(method=self.method, values=self.values, std=self.std, start=self.start,
                    units=self.units, residual=self.residual.tolist(),
                    equation_error=self.equation_error, iterations=self.iterations,
                    samples=self.samples,
                    qd0=None if self.qd0 is None else np.asarray(self.qd0).tolist(),
                    q0=None if self.q0 is None else np.asarray(self.q0).tolist(),
                    notes=self.notes)
