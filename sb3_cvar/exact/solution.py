"""What the exact solvers return: :class:`OptimalCVaR` and :class:`CappedOptimum`, with policies as :class:`ExactPolicy`."""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sb3_cvar.exact.distribution import ReturnDistribution

__all__ = ["CappedOptimum", "ExactPolicy", "OptimalCVaR"]


class ExactPolicy:
    """
    A deterministic policy of the augmented MDP, callable on the observations the registered env emits.

    The observation does not always carry the whole augmented state (the autonomous vehicle's does not include the
    step count), so calls are answered from a table of the observations this policy can actually meet, built by
    enumerating its outcome tree; an observation outside the table is decoded to the nearest augmented state.

    :param act: ``act(state, G)``: the action in augmented state ``(state, G)``.
    :param table: Observation bytes -> action, for every observation reachable under the policy.
    :param decode: Observation -> an augmented state ``(state, G)``, for observations outside the table.
    """

    def __init__(self, act: Callable[[Hashable, float], int], table: dict[bytes, int], decode: Callable) -> None:
        self.act = act
        self.table = table
        self.decode = decode

    def __call__(self, obs: Any) -> int:
        obs = np.asarray(obs, dtype=np.float32).ravel()
        action = self.table.get(obs.tobytes())
        if action is None:
            action = self.act(*self.decode(obs))
        return int(action)


@dataclass(frozen=True)
class OptimalCVaR:
    """
    An optimal static-CVaR policy and the statistics of its return.

    :param env_id: The environment.
    :param alpha: The CVaR level.
    :param cvar: ``CVaR_alpha`` of the optimal policy's return (the optimal value).
    :param var: ``VaR_alpha`` of that return (the paper's "optimal" minimum cap).
    :param mean: Its expected return.
    :param policy: The policy, callable on observations (ties between CVaR-optimal actions go to the higher mean).
    :param distribution: Its exact return distribution (``None`` where it is not finite).
    :param b: The maximising Rockafellar–Uryasev threshold.
    """

    env_id: str
    alpha: float
    cvar: float
    var: float
    mean: float
    policy: Callable[[Any], int] = field(repr=False)
    distribution: ReturnDistribution | None = field(default=None, repr=False)
    b: float = math.nan


@dataclass(frozen=True)
class CappedOptimum:
    """
    A policy maximising the capped return ``E[min(R, cap)]`` (Return Capping's objective at a fixed cap), and the
    exact distribution of its (uncapped) return.

    Ties between actions of equal capped value go to the higher expected uncapped return, then to the env's
    preferred action (as for :class:`OptimalCVaR`), state by state: of all capped-optimal policies, this one has the
    highest mean, the risk-seeking end of that set (others may have a lower mean and a different VaR and CVaR).

    :param env_id: The environment.
    :param cap: The cap ``C``.
    :param capped_value: The optimal ``E[min(R, C)]`` (the dynamic programme's value).
    :param policy: The policy, callable on observations (and by :func:`~sb3_cvar.exact.return_distribution`).
    :param distribution: Its exact return distribution: ``.var(alpha)``, ``.cvar(alpha)``, ``.mean``.
    """

    env_id: str
    cap: float
    capped_value: float
    policy: ExactPolicy = field(repr=False)
    distribution: ReturnDistribution = field(repr=False)
