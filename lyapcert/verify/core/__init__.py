"""What every verifier shares: the problem (energy + field as CasADi graphs with their torch twins), the
domain (:class:`Box`, :class:`SublevelSet`), the binding of a report to the model, norms, the batch of boxes,
the interval bounders, the excluded ball (``r_min``), the equilibrium check, the preconditions of Eq. 9, the
re-check of converted models, the local (IPOPT) search, the report base and its figures.

Imports nothing of its sibling rooms (only :mod:`lyapcert.verify.interval`).
"""
