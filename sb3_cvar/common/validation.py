"""Construction-time checks shared by the algorithms."""

from __future__ import annotations

import warnings

import gymnasium as gym
from gymnasium.wrappers import ClipReward, NormalizeReward, TransformReward
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, unwrap_vec_normalize

__all__ = ["REWARD_WRAPPERS", "check_no_reward_normalization", "check_raw_rewards"]


def check_no_reward_normalization(vec_normalize_env: VecNormalize | None, algo: str) -> None:
    """
    Refuse a ``VecNormalize`` that normalises rewards: static CVaR, VaR and caps are in raw return units.

    :param vec_normalize_env: The algorithm's ``VecNormalize`` wrapper, if any.
    :param algo: Algorithm name for the message.
    :raises ValueError: If rewards are normalised.
    """
    if vec_normalize_env is not None and vec_normalize_env.norm_reward:
        raise ValueError(
            f"{algo} needs raw rewards (returns, VaR and caps are in raw return units), but the env's VecNormalize "
            "has norm_reward=True; use VecNormalize(..., norm_reward=False) (RL Zoo: "
            "normalize: \"{'norm_obs': True, 'norm_reward': False}\")"
        )


#: Gymnasium wrappers that change the rewards the algorithm sees (checked in this order; ClipReward is a TransformReward).
REWARD_WRAPPERS: tuple[type[gym.Wrapper], ...] = (NormalizeReward, ClipReward, TransformReward)


def _wrapped_env_indices(env: GymEnv, wrapper_class: type[gym.Wrapper]) -> list[int]:
    if isinstance(env, VecEnv):
        try:
            return [index for index, wrapped in enumerate(env.env_is_wrapped(wrapper_class)) if wrapped]
        except Exception:  # a VecEnv that cannot answer (a custom one): nothing to report
            return []
    return [0] if isinstance(env, gym.Env) and is_wrapped(env, wrapper_class) else []


def check_raw_rewards(env: GymEnv | None, algo: str) -> None:
    """
    Check an env the algorithm is about to train on (constructor, ``load(env=...)``, ``set_env``): refuse a
    ``VecNormalize`` that normalises rewards (see :func:`check_no_reward_normalization`) and warn about Gymnasium
    reward wrappers (``NormalizeReward``, ``TransformReward``, ``ClipReward``) found on the env stack.

    :param env: The env (a ``VecEnv`` or a ``gym.Env``), or ``None`` (nothing to check).
    :param algo: Algorithm name for the messages.
    :raises ValueError: If a ``VecNormalize`` normalises rewards.
    """
    if env is None or isinstance(env, str):
        return
    if isinstance(env, VecEnv):
        check_no_reward_normalization(unwrap_vec_normalize(env), algo)
    for wrapper_class in REWARD_WRAPPERS:
        indices = _wrapped_env_indices(env, wrapper_class)
        if indices:
            warnings.warn(
                f"{algo}: the env is wrapped in gymnasium's {wrapper_class.__name__} (env copies {indices}); returns, "
                "caps, VaR and CVaR are computed from the rewards the algorithm sees, so they are in that wrapper's "
                "units, not the env's own, and a clipped or running-normalised return no longer ranks episodes as the "
                "raw return does. Remove the wrapper (CappedPPO and CVaRPPO take reward_scale to rescale what the "
                "optimiser sees while keeping raw units), or set min_cap and initial_cap in the wrapped units.",
                UserWarning,
                stacklevel=3,
            )
            return
