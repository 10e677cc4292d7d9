"""The integrators of ``simulate``, one module per family, behind one result type
(:class:`ccdyn_gen.simulation.results.IntegrationResult`):

- :mod:`.policy`: which integrator, method and tolerances a run takes (the defaults per
  backend, the stiff default, the stiffness test).
- :mod:`.compiled`: the compiled loop (``integrator="compiled"``; "cvode" is its old name),
  one C driver for every method it runs: :mod:`.cvode` (SUNDIALS CVODE's Adams and BDF) and
  :mod:`.esdirk` (the loop's own ESDIRK3(2)4L[2]SA) hold each family's methods, options and
  defaults; :mod:`.interrupts` its Ctrl-C and threads.
- :mod:`.ivp`: ``scipy.integrate.solve_ivp`` over the public Python API.
"""
