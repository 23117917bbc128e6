"""Exact return distributions: the :class:`ReturnDistribution` type and the enumeration of a policy's outcome tree."""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy

from sb3_cvar.common.risk import distribution_cvar, distribution_var
from sb3_cvar.exact.model import FiniteModel, Node, round_key

__all__ = ["ProbsFn", "ReturnDistribution", "enumerate_returns", "policy_probs_fn"]


@dataclass(frozen=True)
class ReturnDistribution:
    """
    The exact distribution of an episode return: sorted distinct ``values`` with their ``probs``.

    :param values: Distinct returns, ascending.
    :param probs: Their probabilities (summing to 1).
    """

    values: np.ndarray
    probs: np.ndarray

    @classmethod
    def from_atoms(cls, atoms: dict[float, list[float]]) -> ReturnDistribution:
        """
        Build from ``{rounded return: [probability, return]}``, dropping zero-probability atoms.

        :param atoms: Probability mass and a representative value per merged return.
        :return: The distribution.
        """
        items = sorted((value, mass) for mass, value in atoms.values() if mass > 0.0)
        return cls(np.array([v for v, _ in items]), np.array([p for _, p in items]))

    @property
    def mean(self) -> float:
        """Expected return."""
        return float(np.dot(self.values, self.probs))

    def capped_mean(self, cap: float) -> float:
        """
        :param cap: The cap ``C``.
        :return: ``E[min(R, C)]``, Return Capping's objective at ``C``.
        """
        return float(np.dot(np.minimum(self.values, cap), self.probs))

    def var(self, alpha: float) -> float:
        """
        :param alpha: Level in ``(0, 1]``.
        :return: The lower ``alpha``-quantile (see :func:`distribution_var`).
        """
        return distribution_var(self.values, self.probs, alpha)

    def cvar(self, alpha: float) -> float:
        """
        :param alpha: Level in ``(0, 1]``.
        :return: The CVaR (see :func:`distribution_cvar`).
        """
        return distribution_cvar(self.values, self.probs, alpha)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """
        :param n: Number of draws.
        :param rng: Random generator.
        :return: ``n`` i.i.d. returns.
        """
        return rng.choice(self.values, size=n, p=self.probs / self.probs.sum())


ProbsFn = Callable[[list[Node]], np.ndarray]


def enumerate_returns(model: FiniteModel, probs_fn: ProbsFn, max_layers: int = 10_000) -> ReturnDistribution:
    """
    Push probability mass layer by layer (every step advances the time in the state), merging equal nodes.

    :param model: The env's finite model.
    :param probs_fn: The policy: nodes -> one row of action probabilities per node.
    :param max_layers: Steps after which the tree counts as not terminating.
    :return: The exact distribution of the episode return.
    """
    frontier: dict[Hashable, list] = {(model.state_key(model.initial), 0.0): [1.0, model.initial, 0.0]}
    atoms: dict[float, list[float]] = {}
    for _ in range(max_layers):
        if not frontier:
            return ReturnDistribution.from_atoms(atoms)
        entries = list(frontier.values())
        action_probs = probs_fn([(state, ret) for _, state, ret in entries])
        frontier = {}
        for (mass, state, ret), row in zip(entries, action_probs, strict=False):
            for action in np.flatnonzero(row > 0.0):
                for prob, reward, nxt, done in model.outcomes(state, int(action)):
                    p = mass * float(row[action]) * prob
                    if p == 0.0:
                        continue
                    new_ret = ret + reward
                    if done:
                        atom = atoms.setdefault(round_key(new_ret), [0.0, new_ret])
                    else:
                        atom = frontier.setdefault((model.state_key(nxt), round_key(new_ret)), [0.0, nxt, new_ret])
                    atom[0] += p
    raise RuntimeError("the outcome tree did not terminate")


def check_action(action: Any, n_actions: int, obs: np.ndarray) -> int:
    """
    Validate an action returned by a policy function.

    :param action: The action.
    :param n_actions: Number of actions.
    :param obs: The observation it answered (for the message).
    :return: The action as an index.
    :raises ValueError: Unless it is an integer in ``0..n_actions - 1``.
    """
    try:
        number = float(action)
    except (TypeError, ValueError):
        number = float("nan")
    if not (np.isfinite(number) and number == int(number) and 0 <= number < n_actions) or isinstance(action, (bool, np.bool_)):
        raise ValueError(
            f"policy returned action {action!r} at observation {obs.tolist()}; an action must be an integer in "
            f"0..{n_actions - 1} (or return a vector of {n_actions} action probabilities)"
        )
    return int(number)


def check_action_probs(probs: np.ndarray, n_actions: int, obs: np.ndarray) -> np.ndarray:
    """
    Validate a vector of action probabilities returned by a policy function.

    :param probs: The vector (normalised here if its sum is positive but not 1).
    :param n_actions: Number of actions.
    :param obs: The observation it answered (for the message).
    :return: The probabilities, summing to 1.
    :raises ValueError: Unless it has ``n_actions`` finite, non-negative entries with a positive sum.
    """
    try:
        values = np.asarray(probs, dtype=np.float64)
    except (TypeError, ValueError):
        values = np.full(n_actions + 1, np.nan)
    if values.ndim > 1 and all(size == 1 for size in values.shape[:-1]):
        values = values.reshape(-1)  # a batch of one observation's probabilities
    problem = None
    if values.ndim != 1 or values.size != n_actions:
        problem = f"has shape {values.shape}, not ({n_actions},)"
    elif not np.isfinite(values).all():
        problem = "has non-finite entries"
    elif (values < 0).any():
        problem = "has negative entries"
    elif values.sum() <= 0:
        problem = "sums to 0"
    if problem is not None:
        raise ValueError(
            f"policy returned action probabilities {np.asarray(probs).tolist()} at observation {obs.tolist()}, which "
            f"{problem}; a probability vector must have {n_actions} finite entries >= 0 with a positive sum"
        )
    return values / values.sum()


def policy_probs_fn(model: FiniteModel, policy: Any, n_actions: int, deterministic: bool) -> ProbsFn:
    """
    Turn a callable policy or an SB3 model into ``nodes -> action probabilities``.

    :param model: The env's finite model (gives each node's observation and action mask).
    :param policy: A function of the observation (an action or action probabilities), or an SB3 model.
    :param n_actions: Number of actions.
    :param deterministic: Put all mass on the most likely action.
    :return: The function of nodes.
    """
    if hasattr(policy, "policy") and hasattr(policy.policy, "get_distribution"):
        sb3_policy = policy.policy

        masked = isinstance(sb3_policy, MaskableActorCriticPolicy)

        def sb3_probs(nodes: list[Node]) -> np.ndarray:
            obs = np.stack([model.obs(state, ret) for state, ret in nodes])
            # A masked policy (MaskableCappedPPO, ...) acts on the env's action masks, as in training.
            masks = {"action_masks": np.stack([model.action_mask(state) for state, _ in nodes])} if masked else {}
            with th.no_grad():
                tensor = sb3_policy.obs_to_tensor(obs)[0]
                distribution = sb3_policy.get_distribution(tensor, **masks).distribution
                probs = distribution.probs.cpu().numpy().astype(np.float64)
            if probs.ndim != 2 or probs.shape[1] != n_actions:
                raise ValueError(
                    f"policy: the SB3 model's action distribution has shape {probs.shape[1:]}, but the env has "
                    f"{n_actions} actions (a Discrete({n_actions}) model is needed)"
                )
            if deterministic:  # SB3's deterministic action for a Categorical is its mode
                return np.eye(n_actions)[probs.argmax(axis=1)]
            return probs / probs.sum(axis=1, keepdims=True)

        return sb3_probs

    def callable_probs(nodes: list[Node]) -> np.ndarray:
        rows = np.zeros((len(nodes), n_actions))
        for i, (state, ret) in enumerate(nodes):
            obs = model.obs(state, ret)
            out = np.asarray(policy(obs))
            if out.ndim == 0 or out.size == 1:  # an action
                rows[i, check_action(out.ravel()[0], n_actions, obs)] = 1.0
            else:  # a probability vector over the actions
                rows[i] = check_action_probs(out, n_actions, obs)
        if deterministic:
            rows = np.eye(n_actions)[rows.argmax(axis=1)]
        return rows

    return callable_probs
