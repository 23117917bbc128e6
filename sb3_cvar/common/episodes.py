"""Episode-return bookkeeping for on-policy algorithms that act on whole-episode returns.

Static-CVaR methods need, for every transition, the *undiscounted, uncapped* return of the episode it belongs to
(CVaR-PPO, CVaR-PG) or the running return at that step (Return Capping). SB3's rollout loop does not keep these,
and episodes straddle rollout boundaries. Rather than copying ``OnPolicyAlgorithm.collect_rollouts`` (as
sb3-contrib's MaskablePPO does), :class:`EpisodeReturnMixin` passes a transient :class:`EpisodeRecorderVecEnv`
into the unmodified SB3 loop. The recorder sees every raw reward right after ``env.step`` and may replace it with
an adjusted reward, *before* SB3 adds its timeout bootstrap ``γ·V(terminal_obs)`` and before GAE.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
import torch as th
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from sb3_cvar.common.risk import check_alpha, cvar, var
from sb3_cvar.common.validation import check_model_kind, check_raw_rewards, read_model_data

__all__ = [
    "EpisodeRecorderVecEnv",
    "EpisodeReturnMixin",
    "EpisodeReturns",
    "FinishedEpisode",
    "RewardAdjustment",
    "worst_alpha_episodes",
]

SelfEpisodeReturnAlgorithm = TypeVar("SelfEpisodeReturnAlgorithm", bound="EpisodeReturnMixin")

#: ``f(previous_running_returns, new_running_returns, raw_rewards) -> rewards`` for every env copy at one step.
RewardAdjustment = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class FinishedEpisode:
    """
    An episode that ended during the current rollout.

    :param env_index: Index of the env copy in the vectorised env.
    :param start: Rollout step of its first transition in this rollout's buffer (0 if it began in an earlier
        rollout: only its tail is in this buffer).
    :param end: Rollout step of its last transition (inclusive).
    :param episode_return: Its undiscounted, uncapped total return (all of it, earlier rollouts included).
    :param complete: Whether all its transitions are in this rollout's buffer (it did not begin in an earlier one).
    """

    env_index: int
    start: int
    end: int
    episode_return: float
    complete: bool = True


def worst_alpha_episodes(finished: Sequence[FinishedEpisode], alpha: float) -> tuple[list[FinishedEpisode], float]:
    """
    The worst-α tail of a set of episodes: those whose uncapped return is ``<= VaR̂_α`` of the set (ties included).

    :param finished: The episodes to rank.
    :param alpha: CVaR level.
    :return: The selected episodes and ``VaR̂_α`` (no episodes and ``nan`` for an empty set).
    """
    if not finished:
        return [], float("nan")
    threshold = var([episode.episode_return for episode in finished], alpha)
    return [episode for episode in finished if episode.episode_return <= threshold], threshold


class EpisodeReturns:
    """
    Running undiscounted returns of the current episodes of ``n_envs`` env copies, and the episodes that finished
    during the current rollout.

    The running returns persist across rollouts (episodes straddle them) and are saved with the model.

    :param n_envs: Number of env copies.
    """

    def __init__(self, n_envs: int) -> None:
        self.n_envs = n_envs
        #: R_t of the episode currently running in each env copy (0 at an episode's start).
        self.running = np.zeros(n_envs, dtype=np.float64)
        #: Steps of the episode currently running in each env copy (0 at an episode's start).
        self.lengths = np.zeros(n_envs, dtype=np.int64)
        #: Env steps recorded since creation, per env copy (for error messages).
        self.total_steps = 0
        self.begin_rollout()

    def begin_rollout(self) -> None:
        """Forget the previous rollout's finished episodes; the running returns are kept."""
        self.step = 0
        self.segment_start = np.zeros(self.n_envs, dtype=np.int64)
        # Episodes already under way when the rollout begins have their first transitions in an older buffer.
        self.carried_over = self.lengths > 0
        self.finished: list[FinishedEpisode] = []

    @property
    def finished_returns(self) -> np.ndarray:
        """Uncapped returns of the episodes that finished during the current rollout."""
        return np.array([episode.episode_return for episode in self.finished], dtype=np.float64)

    def record(self, rewards: np.ndarray, dones: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        Account for one vectorised env step.

        :param rewards: Raw rewards, shape ``(n_envs,)``.
        :param dones: Episode ends, shape ``(n_envs,)``.
        :return: ``(R_{t-1}, R_t)``, the running returns before and after this step (before ended episodes reset).
        :raises ValueError: If a reward is not finite (naming the env copy and the step).
        """
        rewards = np.asarray(rewards, dtype=np.float64)
        if not np.isfinite(rewards).all():
            index = int(np.flatnonzero(~np.isfinite(rewards))[0])
            raise ValueError(
                f"env {index} returned a non-finite reward {float(rewards[index])} at its step {self.total_steps + 1} "
                f"(step {self.step + 1} of the current rollout, both counted from 1); static-CVaR learning needs "
                "finite rewards"
            )
        previous = self.running
        current = previous + rewards
        ended = np.flatnonzero(dones)
        self.lengths += 1
        if ended.size:
            self.running = current.copy()
            self.running[ended] = 0.0
            self.lengths[ended] = 0
            for index in ended.tolist():
                start = int(self.segment_start[index])
                complete = start > 0 or not self.carried_over[index]
                self.finished.append(FinishedEpisode(index, start, self.step, float(current[index]), complete))
            self.segment_start[ended] = self.step + 1
        else:
            self.running = current
        self.step += 1
        self.total_steps += 1
        return previous, current


def _check_finite_observation(obs: Any, when: str) -> None:
    """
    :param obs: A vectorised observation (an array with one row per env copy, or a dict of them).
    :param when: When it was returned, for the message.
    :raises ValueError: If a float observation has a NaN or infinite entry (naming the env copy).
    """
    for key, value in obs.items() if isinstance(obs, dict) else [(None, obs)]:
        array = np.asarray(value)
        if not np.issubdtype(array.dtype, np.floating) or np.isfinite(array).all():
            continue
        index = int(np.flatnonzero(~np.isfinite(array.reshape(len(array), -1)).all(axis=1))[0])
        part = "" if key is None else f" (key {key!r})"
        raise ValueError(
            f"env {index} returned a non-finite observation{part} {when}: {array[index].tolist()}; the policy cannot "
            "act on it (fix the env, or clip its observations)"
        )


class EpisodeRecorderVecEnv(VecEnvWrapper):
    """
    Transient wrapper around the training env that records episode returns and optionally adjusts rewards.

    It is only ever passed to ``OnPolicyAlgorithm.collect_rollouts``; it is never the algorithm's ``env`` (so
    ``EvalCallback``'s normalisation sync and ``get_env()`` see the user's env), and it is not saved.

    :param venv: The algorithm's training env.
    :param episodes: Where returns are recorded.
    :param adjustment: Optional reward adjustment applied to every step.
    :param reward_scale: Factor on the (adjusted) rewards handed to the algorithm, after the returns are recorded
        (see :mod:`sb3_cvar.common.training`): returns, caps and VaR stay in raw units.
    """

    def __init__(
        self,
        venv: VecEnv,
        episodes: EpisodeReturns,
        adjustment: RewardAdjustment | None = None,
        reward_scale: float = 1.0,
    ) -> None:
        super().__init__(venv)
        self.episodes = episodes
        self.adjustment = adjustment
        self.reward_scale = reward_scale

    def reset(self) -> Any:
        obs = self.venv.reset()
        _check_finite_observation(obs, "at reset")
        return obs

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        previous, current = self.episodes.record(rewards, dones)
        _check_finite_observation(
            obs,
            f"at its step {self.episodes.total_steps} (step {self.episodes.step} of the current rollout, both counted from 1)",
        )
        if self.adjustment is not None:
            rewards = np.asarray(self.adjustment(previous, current, rewards), dtype=np.float32)
        if self.reward_scale != 1.0:
            rewards = (np.asarray(rewards, dtype=np.float64) * self.reward_scale).astype(np.float32)
        return obs, rewards, dones, infos


class EpisodeReturnMixin:
    """
    Mixin for an SB3 ``OnPolicyAlgorithm`` subclass (put it first in the bases) that records whole-episode returns
    during every rollout.

    Subclasses set ``cvar_alpha`` and may override :meth:`_reward_adjustment` (per-step reward replacement) and
    :meth:`_on_rollout_collected` (act on the rollout's finished episodes before ``train()``). Logged every rollout:
    ``rollout/n_episodes`` and, when at least one episode finished, ``rollout/var`` and ``rollout/cvar`` (of the
    uncapped returns of the episodes that finished in this rollout; the paper's training-batch metric).
    """

    cvar_alpha: float
    episode_returns: EpisodeReturns | None
    last_batch_cvar: float
    #: The PPO update's options (:class:`~sb3_cvar.common.training.TrainingOptions`), whose ``reward_scale`` applies to
    #: the rewards handed to the algorithm; ``None`` (and for algorithms without options): raw rewards.
    training_options: Any = None
    _recorder_venv: EpisodeRecorderVecEnv | None
    # Provided by BaseAlgorithm.
    env: VecEnv | None
    logger: Any
    _last_obs: Any

    def _init_episode_returns(self) -> None:
        self.episode_returns = None
        self._recorder_venv = None
        # CVaR_α of the last rollout's finished episodes (uncapped; NaN before the first, or when none finished).
        self.last_batch_cvar = math.nan

    def rollout_batch_cvar(self) -> float:
        """
        :return: ``CVaR_α`` of the uncapped returns of the episodes that have finished in the rollout being collected
            (after it: in the last rollout), the paper's training-batch metric; NaN if none has.
        """
        returns = self.episode_returns.finished_returns if self.episode_returns is not None else np.empty(0)
        return cvar(returns, self.cvar_alpha) if len(returns) > 0 else math.nan

    def _reward_adjustment(self) -> RewardAdjustment | None:
        """:return: The per-step reward adjustment for the next rollout, or ``None`` to keep raw rewards."""
        return None

    def _on_rollout_collected(self, episodes: EpisodeReturns) -> None:
        """
        Called after a complete rollout, after GAE, before ``train()``.

        :param episodes: The rollout's finished episodes and the running returns.
        """

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_recorder_venv"]  # type: ignore[misc]

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfEpisodeReturnAlgorithm],
        path: str | os.PathLike | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfEpisodeReturnAlgorithm:
        """
        SB3's ``load``, which first checks that the file holds a model this class can use (its own kind, or a warm
        start listed in ``_load_families``): anything else, and a truncated or corrupt file, is a ``ValueError``
        that names the file, what it holds and which class loads it. A warm start uses this class's default
        rollout buffer (unless ``rollout_buffer_class`` is given).

        :param path: Path to the ``.zip`` file (or an open binary file).
        :param env: The env to continue training on.
        :param device: Torch device.
        :param custom_objects: As in SB3's ``load``.
        :param print_system_info: As in SB3's ``load``.
        :param force_reset: As in SB3's ``load``.
        :param kwargs: Attributes to set on the loaded model.
        :return: The model.
        :raises ValueError: If the file cannot be read or holds another kind of model.
        """
        families = getattr(cls, "_load_families", None)
        if families:
            data = read_model_data(path, custom_objects, cls.__name__)
            masked_policy = getattr(cls, "policy_aliases", {}).get("MlpPolicy")
            masked = isinstance(masked_policy, type) and issubclass(masked_policy, MaskableActorCriticPolicy)
            kind = check_model_kind(data, path, cls.__name__, families, masked)
            if kind.removeprefix("Maskable") != families[0]:
                # A warm start: the saved buffer class (PPO's RolloutBuffer, ...) need not be one this class uses.
                kwargs.setdefault("rollout_buffer_class", None)
            if "cvar_alpha" in kwargs:
                kwargs["cvar_alpha"] = check_alpha(kwargs["cvar_alpha"], "cvar_alpha")
        return super().load(  # type: ignore[misc]
            path,
            env=env,
            device=device,
            custom_objects=custom_objects,
            print_system_info=print_system_info,
            force_reset=force_reset,
            **kwargs,
        )

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """
        SB3's ``set_env``, with the constructor's reward checks: a ``VecNormalize`` with ``norm_reward=True`` is
        refused, Gymnasium reward wrappers are warned about (see :func:`~sb3_cvar.common.validation.check_raw_rewards`).

        :param env: The new training env.
        :param force_reset: Reset the env before training (SB3's default).
        :raises ValueError: If the env normalises rewards.
        """
        check_raw_rewards(env, type(self).__name__)
        super().set_env(env, force_reset)  # type: ignore[misc]

    def _setup_learn(self, total_timesteps: int, callback: Any = None, reset_num_timesteps: bool = True, *args, **kwargs):
        # SB3 resets the env exactly when this holds (base_class.py, _setup_learn); episodes restart with it.
        env_resets = reset_num_timesteps or self._last_obs is None
        result = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, *args, **kwargs)  # type: ignore[misc]
        assert self.env is not None
        if env_resets or self.episode_returns is None or self.episode_returns.n_envs != self.env.num_envs:
            self.episode_returns = EpisodeReturns(self.env.num_envs)
        return result

    def collect_rollouts(
        self, env: VecEnv, callback: BaseCallback, rollout_buffer: Any, n_rollout_steps: int, *args: Any, **kwargs: Any
    ) -> bool:
        assert self.episode_returns is not None, "_setup_learn() must run before collect_rollouts()"
        recorder = self._recorder_venv
        if recorder is None or recorder.venv is not env or recorder.episodes is not self.episode_returns:
            recorder = self._recorder_venv = EpisodeRecorderVecEnv(env, self.episode_returns)
        recorder.adjustment = self._reward_adjustment()
        recorder.reward_scale = 1.0 if self.training_options is None else self.training_options.reward_scale
        if self.episode_returns.total_steps == 0:
            _check_finite_observation(self._last_obs, "at reset")
        self.episode_returns.begin_rollout()
        # Extra arguments (e.g. MaskablePPO's use_masking) go through unchanged.
        completed = super().collect_rollouts(recorder, callback, rollout_buffer, n_rollout_steps, *args, **kwargs)  # type: ignore[misc]
        if not completed:
            return False
        returns = self.episode_returns.finished_returns
        self.logger.record("rollout/n_episodes", len(returns))
        self.last_batch_cvar = self.rollout_batch_cvar()
        if len(returns) > 0:
            self.logger.record("rollout/var", var(returns, self.cvar_alpha))
            self.logger.record("rollout/cvar", self.last_batch_cvar)
        self._on_rollout_collected(self.episode_returns)
        return True

    def learn(
        self: SelfEpisodeReturnAlgorithm,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
        **kwargs: Any,
    ) -> SelfEpisodeReturnAlgorithm:
        """
        SB3's ``learn()``; the TensorBoard run is named after the algorithm class (``CappedPPO_1``, ...) by default.

        :param total_timesteps: Env steps to train for.
        :param callback: Callback(s) called at every step.
        :param log_interval: Iterations between log dumps.
        :param tb_log_name: TensorBoard run name; ``None`` uses the class name.
        :param reset_num_timesteps: Whether to reset the step counter (``False`` resumes).
        :param progress_bar: Show a progress bar (tqdm and rich).
        :param kwargs: Further arguments of the base algorithm's ``learn()`` (e.g. MaskablePPO's ``use_masking``).
        :return: The trained model.
        """
        return super().learn(  # type: ignore[misc]
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=type(self).__name__ if tb_log_name is None else tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
            **kwargs,
        )
