"""The finite models the exact solvers work on: an env's transitions on its core state, the augmented state (s, Σr).

Also the pieces every solver shares: merge keys for float returns, and the tie-breaking rule between actions.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import Any

import numpy as np

__all__ = ["DIGITS", "TOL", "FiniteModel", "Node", "Outcome", "choose_actions", "round_key"]

#: Returns (and wealths) closer than this are the same value: float sums along different paths may differ in the
#: last bits, so merge keys are rounded.
DIGITS = 9
TOL = 1e-9

# (state, accumulated return G): a node of the augmented MDP.
Node = tuple[Hashable, float]
# (probability, reward, next state, done): one outcome of an action.
Outcome = tuple[float, float, Any, bool]


def round_key(x: float) -> float:
    """
    The merge key of a return or wealth: rounded to ``DIGITS`` decimals, so float sums along different paths agree.

    :param x: The value.
    :return: Its key (``-0.0`` turned into ``0.0``).
    """
    return round(float(x), DIGITS) + 0.0  # + 0.0 turns -0.0 into 0.0


class FiniteModel:
    """
    Exact transitions of a finite env on its core state; the augmented state is (state, G).

    :param return_scale: The ``CumulativeReturnObservation`` scale of the Σr feature, ``None`` if there is none.
    """

    n_actions: int
    initial: Hashable

    def __init__(self, return_scale: float | None) -> None:
        # ``None``: the observation has no Σr feature (the betting game, whose wealth already is the return).
        self.return_scale = return_scale

    def outcomes(self, state: Any, action: int) -> list[Outcome]:
        """
        Every outcome of ``action`` in core state ``state``.

        :param state: The core state.
        :param action: The action index.
        :return: ``(probability, reward, next state, done)`` per outcome.
        """
        raise NotImplementedError

    def core_obs(self, state: Any) -> np.ndarray:
        """
        The env's own observation in ``state`` (without the Σr feature).

        :param state: The core state.
        """
        raise NotImplementedError

    def decode(self, obs: np.ndarray) -> Node:
        """
        The augmented state nearest to an observation of the registered env.

        :param obs: The flat observation (Σr feature included if the env has one).
        :return: ``(state, G)``.
        """
        raise NotImplementedError

    def state_key(self, state: Any) -> Hashable:
        """
        The key under which equal core states are merged.

        :param state: The core state.
        """
        return state

    def action_mask(self, state: Any) -> np.ndarray:
        """The env's ``action_masks()`` in ``state`` (all actions allowed unless the env masks some)."""
        return np.ones(self.n_actions, dtype=bool)

    def obs(self, state: Any, ret: float) -> np.ndarray:
        """The observation the registered env emits in augmented state ``(state, ret)``."""
        obs = self.core_obs(state)
        if self.return_scale is None:
            return obs
        # The same arithmetic as CumulativeReturnObservation, so the float32 bytes match the env's exactly.
        return np.append(obs, ret * self.return_scale).astype(np.float32)


def choose_actions(q_short: np.ndarray, q_mean: np.ndarray, preferred: Sequence[int]) -> np.ndarray:
    """
    Per threshold (column), the action minimising the expected shortfall ``E[(b - R)^+]``; ties go to the higher
    expected return, then to the first action of ``preferred`` (so that free "stay" moves are not chosen for nothing).

    :param q_short: ``(n_actions, n_b)`` expected shortfalls.
    :param q_mean: ``(n_actions, n_b)`` expected returns under the continuation policy.
    :param preferred: Action indices in order of preference.
    :return: ``(n_b,)`` chosen actions.
    """
    best = q_short.min(axis=0)
    ok = q_short <= best + TOL * (1.0 + np.abs(best))
    mean = np.where(ok, q_mean, -np.inf)
    ok &= mean >= mean.max(axis=0) - TOL * (1.0 + np.abs(mean.max(axis=0)))
    order = np.asarray(preferred)
    return order[np.argmax(ok[order], axis=0)]
