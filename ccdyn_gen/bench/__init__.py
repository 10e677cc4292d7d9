"""Benchmarks (``ccdyn bench``): per-call timings side by side with the baselines (api.py,
baseline.py, the C harnesses), the simulation loop (simulation.py) and the derivatives
(derivatives.py). Not imported by the runtime."""
