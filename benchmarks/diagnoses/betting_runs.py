"""The finished Return Capping betting runs with their final models: what the betting diagnoses read; and
:func:`probability_below`, the Rockafellar-Uryasev slope's ``P(R < C)`` they share.

:mod:`benchmarks.diagnoses.betting_gap` compares each model's exact return distribution with the optimum,
:mod:`benchmarks.diagnoses.betting_signal` the learning signal its updates saw.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

from benchmarks.analysis.logs import RunLogs, discover
from sb3_cvar import CappedPPO
from sb3_cvar.exact.distribution import ReturnDistribution

__all__ = ["ENV", "finished_models", "probability_below"]

ENV = "CappedBetting-v0"


def finished_models(roots: Sequence[Path]) -> Iterator[tuple[Path, RunLogs, dict[str, float], CappedPPO]]:
    """
    Every finished Return Capping betting run under the run folders, with its final model.

    :param roots: Run folders (each holding ``CappedBetting-v0/capped_ppo/<variant>/seed_S`` runs).
    :return: ``(run folder, run, the run's env keywords as floats, final model)`` per run.
    """
    for root in roots:
        for run in discover(root):
            if run.env != ENV or run.algo != "capped_ppo" or run.done is None or run.zoo_dir is None:
                continue
            kwargs = {key: float(value) for key, value in run.env_kwargs().items()}
            yield root, run, kwargs, CappedPPO.load(run.zoo_dir / f"{ENV}.zip", device="cpu")


def probability_below(distribution: ReturnDistribution, cap: float) -> float:
    """
    :param distribution: An exact return distribution.
    :param cap: A cap ``C``.
    :return: ``P(R < C)`` (an atom at ``C`` is not below it); ``1 - P(R < C) / α`` is the Rockafellar-Uryasev
        objective's slope in ``C`` just below ``C``.
    """
    return float(distribution.probs[distribution.values < cap].sum())
