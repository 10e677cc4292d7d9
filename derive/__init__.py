"""ccdyn_derive: the symbolic half of ccdyn (needs SymPy).

The model of Liu & Ben-Tzvi, term by term, under the conventions of docs/model.md:

* :mod:`.symbols`     -- every SymPy symbol, with its meaning and array slot
* :mod:`.kinematics`  -- slice position (Eqs. 6-9), the time-derivative operator, h_v (Eq. 16),
                         the block Jacobians of Eq. 13 and the tip frame (Eqs. 36-37)
* :mod:`.integrals`   -- f_v, f_a (Eqs. 14, 17), Q_v, G, Q_vv, in the paper's basis and in the
                         regularized basis the kernels use, closed forms and Taylor series
* :mod:`.loads`       -- inertia (Eq. 18), extension (24), bending (28), damping (30), gravity (29),
                         actuation Jacobian (31-35), energies
* :mod:`.proofs`      -- SymPy-level checks of the separation of variables and of Lagrange
* :mod:`.appendix`    -- the paper's Appendix transcribed as printed, compared entry by entry
* :mod:`.charts`      -- the coordinate charts (paper, bending vector): what each chart says,
                         the same derivation for every chart, each chart's series settings
* :mod:`.spec_types`  -- :class:`~.spec_types.KernelSpec` and :class:`~.spec_types.ArrayArg`
* :mod:`.specs`       -- one KernelSpec per generated value kernel, for every chart
* :mod:`.derivatives` -- the derivative kernels of the value kernels
* :mod:`.printing`    -- one printer subclass per target (C99, NumPy)
* :mod:`.codegen`     -- renders the templates into ``generated/``
"""
