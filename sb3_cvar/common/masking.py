"""Invalid-action masking for an on-policy algorithm that is not a ``MaskablePPO``: sb3-contrib's rollout loop."""

from __future__ import annotations

from typing import Any, TypeVar

import numpy as np
from sb3_contrib import MaskablePPO
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.type_aliases import MaybeCallback
from stable_baselines3.common.vec_env import VecEnv

__all__ = ["ActionMaskedRollouts"]

SelfActionMaskedRollouts = TypeVar("SelfActionMaskedRollouts", bound="ActionMaskedRollouts")


class ActionMaskedRollouts(OnPolicyAlgorithm):
    """
    Base for an ``OnPolicyAlgorithm`` with a ``MaskableActorCriticPolicy`` and a ``Maskable...`` rollout buffer:
    rollouts, ``learn(use_masking=True)`` and ``predict(action_masks=...)`` are sb3-contrib's ``MaskablePPO`` ones
    (called, not copied: they use only ``OnPolicyAlgorithm`` state), so masking behaves exactly as in MaskablePPO.
    Put it after the algorithm's own class and mixins in the bases, e.g. ``class A(CVaRPG, ActionMaskedRollouts)``;
    the algorithm's ``_setup_model`` must set ``rollout_buffer_class`` (to a ``Maskable...`` buffer) before calling
    this one.
    """

    def _setup_model(self) -> None:
        # OnPolicyAlgorithm._setup_model, except that masked policies take no use_sde (as in MaskablePPO; SB3 refuses
        # gSDE for the discrete action spaces that masking is for).
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        assert self.rollout_buffer_class is not None, "set rollout_buffer_class before ActionMaskedRollouts._setup_model"
        self.rollout_buffer = self.rollout_buffer_class(
            self.n_steps,
            self.observation_space,  # type: ignore[arg-type]
            self.action_space,
            device=self.device,
            gamma=self.gamma,
            gae_lambda=self.gae_lambda,
            n_envs=self.n_envs,
            **self.rollout_buffer_kwargs,
        )
        policy = self.policy_class(self.observation_space, self.action_space, self.lr_schedule, **self.policy_kwargs)
        if not isinstance(policy, MaskableActorCriticPolicy):
            raise ValueError(f"policy must be a MaskableActorCriticPolicy (or subclass) for {type(self).__name__}")
        self.policy = policy.to(self.device)  # type: ignore[assignment]

    def collect_rollouts(  # type: ignore[override]
        self, env: VecEnv, callback: BaseCallback, rollout_buffer: Any, n_rollout_steps: int, use_masking: bool = True
    ) -> bool:
        """
        ``MaskablePPO.collect_rollouts``: fill the buffer, storing each step's action masks.

        :param env: The training environment.
        :param callback: Callback called at every step.
        :param rollout_buffer: A ``MaskableRolloutBuffer`` (or subclass) to fill.
        :param n_rollout_steps: Steps per env copy.
        :param use_masking: Whether to use the env's ``action_masks()``.
        :return: ``False`` if the callback stopped the rollout early.
        """
        return MaskablePPO.collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps, use_masking)  # type: ignore[arg-type]

    def learn(  # type: ignore[override]
        self: SelfActionMaskedRollouts,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "OnPolicyAlgorithm",
        reset_num_timesteps: bool = True,
        use_masking: bool = True,
        progress_bar: bool = False,
    ) -> SelfActionMaskedRollouts:
        """
        ``MaskablePPO.learn``: SB3's on-policy loop with masked rollouts.

        :param total_timesteps: Env steps to train for.
        :param callback: Callback(s) called at every step.
        :param log_interval: Iterations between log dumps.
        :param tb_log_name: TensorBoard run name.
        :param reset_num_timesteps: Whether to reset the step counter (``False`` resumes).
        :param use_masking: Whether to use the env's ``action_masks()``.
        :param progress_bar: Show a progress bar (tqdm and rich).
        :return: The trained model.
        """
        return MaskablePPO.learn(  # type: ignore[arg-type, return-value, type-var]
            self,  # type: ignore[arg-type]
            total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            use_masking=use_masking,
            progress_bar=progress_bar,
        )

    def predict(  # type: ignore[override]
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
        action_masks: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        The policy's action, never one that ``action_masks`` forbids.

        :param observation: The observation(s).
        :param state: Unused (no recurrent policy).
        :param episode_start: Unused (no recurrent policy).
        :param deterministic: Take the mode instead of sampling.
        :param action_masks: Allowed actions, shape ``(n_envs, n_actions)`` or ``(n_actions,)``; ``None``: all.
        :return: The actions and ``None``.
        """
        return self.policy.predict(observation, state, episode_start, deterministic, action_masks=action_masks)  # type: ignore[call-arg]
