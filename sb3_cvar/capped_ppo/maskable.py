"""Return Capping with invalid-action masking: Return Capping on top of sb3-contrib's ``MaskablePPO``."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import torch as th
from sb3_contrib import MaskablePPO
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_cvar.capped_ppo.capped_ppo import ReturnCappingMixin
from sb3_cvar.common.buffers import MaskableSelectedDictRolloutBuffer, MaskableSelectedRolloutBuffer
from sb3_cvar.common.capping import CapStep
from sb3_cvar.common.training import ConfigurableUpdateMixin, TrainingOptions, constructor_arguments
from sb3_cvar.common.wrappers import DEFAULT_EPISODE_STEP_LIMIT

__all__ = ["MaskableCappedPPO"]


class MaskableCappedPPO(ReturnCappingMixin, ConfigurableUpdateMixin, MaskablePPO):  # type: ignore[misc]  # learn() takes use_masking via **kwargs
    """
    :class:`~sb3_cvar.CappedPPO` whose policy never takes an action the env's ``action_masks()`` forbids.

    The paper's reference code masks invalid moves on its grid environments; this package's envs let the agent
    stay in place instead and expose ``action_masks()`` (sb3-contrib's convention). Without masking, a move off the
    autonomous-vehicle grid is a free way to wait out the 32 steps, a local optimum that plain CappedPPO and CVaRPPO
    can settle in; with masking the agent must keep driving, as in the reference code. Everything else (arguments,
    logged keys, save/load, warm start) is :class:`~sb3_cvar.CappedPPO`'s, with MaskablePPO's policies (``MlpPolicy``
    is ``MaskableActorCriticPolicy``) and ``learn(use_masking=True)``. Evaluate with
    ``model.predict(obs, action_masks=...)`` (or sb3-contrib's ``evaluate_policy``).

    :param policy: The policy model (``MlpPolicy``, ``CnnPolicy``, ``MultiInputPolicy``).
    :param env: The environment; it must expose ``action_masks()``.
    :param cvar_alpha: See :class:`~sb3_cvar.CappedPPO`.
    :param cap_eta: See :class:`~sb3_cvar.CappedPPO`.
    :param min_cap: See :class:`~sb3_cvar.CappedPPO`.
    :param initial_cap: See :class:`~sb3_cvar.CappedPPO`.
    :param min_cap_policy: See :class:`~sb3_cvar.CappedPPO`.
    :param min_cap_episodes: See :class:`~sb3_cvar.CappedPPO`.
    :param min_cap_episode_step_limit: See :class:`~sb3_cvar.CappedPPO`.
    :param uncapped_weight: See :class:`~sb3_cvar.CappedPPO`.
    :param cap_eta_down: See :class:`~sb3_cvar.CappedPPO`.
    :param cvar_ppo_steps: See :class:`~sb3_cvar.CappedPPO` (the phase's buffer is a
        :class:`~sb3_cvar.common.buffers.MaskableSelectedRolloutBuffer`, which keeps the action masks).
    :param training_options: See :class:`~sb3_cvar.CappedPPO` (sb3-contrib's ``MaskablePPO.train()`` without them).
    :param learning_rate: As :class:`sb3_contrib.MaskablePPO`'s, and every argument below.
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
    :param rollout_buffer_class: As MaskablePPO's; with ``cvar_ppo_steps > 0`` it must be a
        :class:`~sb3_cvar.common.buffers.MaskableSelectedRolloutBuffer` (or its ``Dict`` version) if given.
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
        cap_eta: CapStep = 0.2,
        min_cap: float | str = 0.0,
        initial_cap: float | None = None,
        min_cap_policy: Callable | BaseAlgorithm | None = None,
        min_cap_episodes: int = 1000,
        min_cap_episode_step_limit: int | None = DEFAULT_EPISODE_STEP_LIMIT,
        uncapped_weight: float = 0.0,
        cap_eta_down: CapStep | None = None,
        cvar_ppo_steps: int = 0,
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
