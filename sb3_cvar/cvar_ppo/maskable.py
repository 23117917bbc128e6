"""CVaR-PPO with invalid-action masking: CVaR-PPO on top of sb3-contrib's ``MaskablePPO``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch as th
from sb3_contrib import MaskablePPO
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_cvar.common.buffers import MaskableSelectedDictRolloutBuffer, MaskableSelectedRolloutBuffer
from sb3_cvar.common.training import ConfigurableUpdateMixin, TrainingOptions, constructor_arguments
from sb3_cvar.cvar_ppo.cvar_ppo import CVaRPPOMixin

__all__ = ["MaskableCVaRPPO"]


class MaskableCVaRPPO(CVaRPPOMixin, ConfigurableUpdateMixin, MaskablePPO):  # type: ignore[misc]  # learn() takes use_masking via **kwargs
    """
    :class:`~sb3_cvar.CVaRPPO` whose policy never takes an action the env's ``action_masks()`` forbids: the
    like-for-like CVaR-PPO baseline for :class:`~sb3_cvar.MaskableCappedPPO` on the grid envs (the paper's reference
    code masks invalid moves). Minibatches come from the worst-α episodes' transitions of a
    :class:`~sb3_cvar.common.buffers.MaskableSelectedRolloutBuffer`, which also keeps the action masks that
    ``MaskablePPO.train()`` needs. Everything else is :class:`~sb3_cvar.CVaRPPO`'s (arguments, logged keys), with
    MaskablePPO's policies and ``learn(use_masking=True)``; evaluate with ``model.predict(obs, action_masks=...)``.

    :param policy: The policy model (``MlpPolicy``, ``CnnPolicy``, ``MultiInputPolicy``).
    :param env: The environment; it must expose ``action_masks()``. Rewards must be raw.
    :param cvar_alpha: CVaR level ``α``, ``0 < α <= 1``.
    :param selection: See :class:`~sb3_cvar.CVaRPPO`.
    :param training_options: See :class:`~sb3_cvar.CVaRPPO`.
    :param learning_rate: As MaskablePPO's.
    :param n_steps: As MaskablePPO's.
    :param batch_size: As MaskablePPO's.
    :param n_epochs: As MaskablePPO's.
    :param gamma: As MaskablePPO's.
    :param gae_lambda: As MaskablePPO's.
    :param clip_range: As MaskablePPO's.
    :param clip_range_vf: As MaskablePPO's.
    :param normalize_advantage: As MaskablePPO's.
    :param ent_coef: As MaskablePPO's.
    :param vf_coef: As MaskablePPO's.
    :param max_grad_norm: As MaskablePPO's.
    :param rollout_buffer_class: As MaskablePPO's, and it must be a selection buffer if given (defaults to the right one).
    :param rollout_buffer_kwargs: As MaskablePPO's.
    :param target_kl: As MaskablePPO's.
    :param stats_window_size: As MaskablePPO's.
    :param tensorboard_log: As MaskablePPO's.
    :param policy_kwargs: As MaskablePPO's.
    :param verbose: As MaskablePPO's.
    :param seed: As MaskablePPO's.
    :param device: As MaskablePPO's.
    :param _init_setup_model: As MaskablePPO's.
    """

    selection_buffer_classes = (MaskableSelectedRolloutBuffer, MaskableSelectedDictRolloutBuffer)

    def __init__(
        self,
        policy: str | type[MaskableActorCriticPolicy],
        env: GymEnv | str,
        cvar_alpha: float = 0.2,
        selection: str = "episodes",
        training_options: TrainingOptions | Mapping[str, Any] | None = None,
        learning_rate: float | Schedule = 3e-4,
        n_steps: int = 2048,
        batch_size: int | None = 64,
        n_epochs: int = 10,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        clip_range: float | Schedule = 0.2,
        clip_range_vf: float | Schedule | None = None,
        normalize_advantage: bool = True,
        ent_coef: float = 0.0,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        rollout_buffer_class: type[RolloutBuffer] | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        target_kl: float | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        super().__init__(**constructor_arguments(locals()))
