"""Exact static-CVaR solutions of the paper's finite benchmarks, and exact return distributions of given policies.

The reference values that learned policies are judged against (Mead et al. 2025, Sections 5.3–5.6). Static CVaR
is solved on the augmented state (s, Σr) (paper Section 3.2) with the Rockafellar–Uryasev representation

    CVaR_α(R) = max_b { b − E[(b − R)^+] / α },

where, for a fixed ``b``, minimising ``E[(b − R)^+]`` is an ordinary expected-cost MDP on the augmented state, solved
exactly by dynamic programming; the maximising ``b`` is the VaR of the resulting policy. The return distribution
of that policy is then enumerated exactly and its CVaR, VaR and mean are reported (not the DP value).

The same DP at a fixed threshold solves Return Capping's objective at a fixed cap, ``max E[min(R, C)]``
(:func:`capped_optimum`), since ``min(R, C) = C − (C − R)^+``.

Run ``python -m sb3_cvar.exact`` for the table of optimal values on the paper's settings.

One role per module: :mod:`~sb3_cvar.exact.model` (finite models on the augmented state, shared DP pieces),
:mod:`~sb3_cvar.exact.distribution` (exact return distributions by enumeration), :mod:`~sb3_cvar.exact.solution`
(the solvers' result and policy types), one module per env's solver (:mod:`~sb3_cvar.exact.betting`,
:mod:`~sb3_cvar.exact.autonomous_vehicle`, :mod:`~sb3_cvar.exact.guarded_maze`), :mod:`~sb3_cvar.exact.solve` (the
entry points by env id) and :mod:`~sb3_cvar.exact.table` (the printed table). This package re-exports the public API.
"""

from sb3_cvar.common.risk import distribution_cvar, distribution_var
from sb3_cvar.exact.distribution import ReturnDistribution
from sb3_cvar.exact.solution import CappedOptimum, ExactPolicy, OptimalCVaR
from sb3_cvar.exact.solve import capped_optimum, optimal_cvar, return_distribution
from sb3_cvar.exact.table import PAPER_SETTINGS, main

__all__ = [
    "PAPER_SETTINGS",
    "CappedOptimum",
    "ExactPolicy",
    "OptimalCVaR",
    "ReturnDistribution",
    "capped_optimum",
    "distribution_cvar",
    "distribution_var",
    "main",
    "optimal_cvar",
    "return_distribution",
]
