"""Minimum caps estimated from a simple policy (paper Section 4.2).

The CVaR_α of *any* policy is at most the optimal CVaR_α, which is at most VaR_α(π*): so it is a valid minimum cap
``C^M <= VaR_α(π*)``. ``min_cap="random"`` estimates it for the uniformly random policy, ``"conservative"`` for a
policy the user supplies (e.g. never bet), from ``n`` episodes on the training env before learning starts.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

from sb3_cvar.common.evaluation import evaluate_returns
from sb3_cvar.common.risk import cvar
from sb3_cvar.common.wrappers import DEFAULT_EPISODE_STEP_LIMIT

__all__ = ["PolicyAdapter", "estimate_min_cap"]


class PolicyAdapter:
    """
    Give a plain policy SB3's ``predict`` interface, for :func:`~sb3_cvar.common.evaluation.evaluate_returns`.

    :param policy: ``None`` for uniformly random actions from ``action_space``; an object with SB3's ``predict``; or a
        function of the batched observation returning one action per env copy (a single action is broadcast).
    :param action_space: The env's action space.
    """

    def __init__(self, policy: Any, action_space: spaces.Space) -> None:
        self.policy = policy
        self.action_space = action_space

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False) -> tuple:
        n_envs = len(next(iter(observation.values())) if isinstance(observation, dict) else observation)
        if self.policy is None:
            return np.array([self.action_space.sample() for _ in range(n_envs)]), None
        if hasattr(self.policy, "predict"):
            return self.policy.predict(observation, state=state, episode_start=episode_start, deterministic=deterministic)
        actions = np.asarray(self.policy(observation))
        if actions.shape == () or len(actions) != n_envs:
            actions = np.stack([actions] * n_envs)
        return actions, None


def estimate_min_cap(
    env: VecEnv,
    policy: Callable | Any | None,
    alpha: float,
    n_episodes: int,
    episode_step_limit: int | None = DEFAULT_EPISODE_STEP_LIMIT,
    parameter: str = "episode_step_limit",
) -> tuple[float, int]:
    """
    Estimate ``CVaR_α`` of a policy from ``n_episodes`` episodes on ``env`` (which is reset first and left mid-episode).

    :param env: The vectorised env to run on.
    :param policy: See :class:`PolicyAdapter` (``None``: uniformly random).
    :param alpha: CVaR level.
    :param n_episodes: Number of episodes.
    :param episode_step_limit: An episode that runs this many steps without ending raises
        :class:`~sb3_cvar.common.wrappers.EpisodeStepLimitError` (instead of the estimate waiting forever on an env
        whose episodes never end); ``None``: no limit.
    :param parameter: The caller's name for ``episode_step_limit``, for the error message.
    :return: The estimate and the number of env steps it took (summed over env copies).
    :raises EpisodeStepLimitError: If an episode reaches ``episode_step_limit`` steps.
    """
    what = f"min_cap estimate ({n_episodes} episodes)"
    returns, lengths = evaluate_returns(PolicyAdapter(policy, env.action_space), env, n_episodes, False,
                                        episode_step_limit, what, parameter)  # fmt: skip
    return cvar(returns, alpha), int(lengths.sum())
