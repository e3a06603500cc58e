"""How the verifiers build CasADi graphs: with on-the-fly simplification off (:func:`faithful_sx`).

It lives with the interval arithmetic because a bound is only about the graph it was computed on:
a graph simplified as it was built (``log(x) - log(x)`` to 0) is another function.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import casadi as ca


@contextlib.contextmanager
def faithful_sx() -> Iterator[None]:
    """Build SX expressions with CasADi's on-the-fly simplification off.

    With it on, SX rewrites ``log(x) - log(x)`` to 0, ``sqrt(x) * sqrt(x)`` to ``x`` and
    ``(x y) / (x y)`` to 1 as the graph is built, which enlarges the function's domain of
    definition: a user function that is NaN on half the box would be proved through its
    simplified twin. The verifiers build every graph they bound inside this context.
    """
    previous = ca.GlobalOptions.getSimplificationOnTheFly()
    ca.GlobalOptions.setSimplificationOnTheFly(False)
    try:
        yield
    finally:
        ca.GlobalOptions.setSimplificationOnTheFly(previous)
