"""Simulation: ``simulate`` (simulate.py) over the compiled CVODE loop (cvode.py) or SciPy's
solve_ivp (ivp.py), with loads (loads.py), the paper's cases (cases.py), trajectories
(trajectory.py) and progress reports (progress.py). It imports the model, never the reverse
(but for the one lazy convenience ``Robot.simulate``)."""
