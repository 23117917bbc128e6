"""CVaR-PPO: PPO trained on the worst-α episodes of each rollout (the baseline of Mead et al. 2025, Appendix A)."""

from __future__ import annotations

import dataclasses
import io
import os
import warnings
from collections.abc import Mapping
from typing import Any, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_cvar.common.arguments import AlgorithmArguments
from sb3_cvar.common.buffers import (
    SelectedDictRolloutBuffer,
    SelectedRolloutBuffer,
    check_buffer_class,
    default_buffer_class,
    record_selection,
)
from sb3_cvar.common.episodes import EpisodeReturnMixin, EpisodeReturns, worst_alpha_episodes
from sb3_cvar.common.risk import check_alpha
from sb3_cvar.common.training import ConfigurableUpdateMixin, TrainingOptions, constructor_arguments
from sb3_cvar.common.validation import check_raw_rewards

__all__ = [
    "SELECTIONS",
    "CVaRPPO",
    "CVaRPPOArguments",
    "CVaRPPOMixin",
    "selection_is_trainable",
    "worst_episode_mask",
    "worst_frame_mask",
]

SelfCVaRPPO = TypeVar("SelfCVaRPPO", bound="CVaRPPOMixin")

#: What CVaR-PPO's α counts: whole episodes (the paper's text) or transitions (the paper's reference code).
SELECTIONS = ("episodes", "frames")


def worst_episode_mask(episodes: EpisodeReturns, n_steps: int, alpha: float) -> np.ndarray:
    """
    Transitions of the worst-α episodes that finished in a rollout (paper Appendix A, Equation 9).

    An episode is selected when its uncapped return is ``<= VaR̂_α`` of the rollout's finished episodes. An episode
    that began in an earlier rollout counts with its full return (its tail in this buffer is eligible); episodes
    still running at the end of the rollout are left out.

    :param episodes: The rollout's finished episodes.
    :param n_steps: Rollout length (buffer size) per env copy.
    :param alpha: CVaR level.
    :return: Boolean mask of shape ``(n_steps, n_envs)``, indexed like the rollout buffer's ``rewards``.
    """
    mask = np.zeros((n_steps, episodes.n_envs), dtype=bool)
    for episode in worst_alpha_episodes(episodes.finished, alpha)[0]:
        mask[episode.start : episode.end + 1, episode.env_index] = True
    return mask


def worst_frame_mask(episodes: EpisodeReturns, n_steps: int, alpha: float) -> np.ndarray:
    """
    The worst-α transitions of a rollout, ranked by their episode's return (the paper's reference code's selection).

    Of the ``N`` transitions that belong to episodes which finished in the rollout (an earlier rollout's part of one is
    not in this buffer; episodes still running are left out), the ``max(1, ⌊α·N⌋)`` whose episode has the lowest
    uncapped return are selected. Episodes are taken whole in order of return (ties: env copy, then start), and the
    last one taken is cut after its first transitions in the buffer, as a sort of frames cuts the episode at the
    boundary.

    :param episodes: The rollout's finished episodes.
    :param n_steps: Rollout length (buffer size) per env copy.
    :param alpha: CVaR level.
    :return: Boolean mask of shape ``(n_steps, n_envs)``, indexed like the rollout buffer's ``rewards``.
    """
    mask = np.zeros((n_steps, episodes.n_envs), dtype=bool)
    ranked = sorted(episodes.finished, key=lambda episode: (episode.episode_return, episode.env_index, episode.start))
    n_frames = sum(episode.end - episode.start + 1 for episode in ranked)
    wanted = max(1, int(alpha * n_frames)) if n_frames else 0
    for episode in ranked:
        if wanted <= 0:
            break
        taken = min(wanted, episode.end - episode.start + 1)
        mask[episode.start : episode.start + taken, episode.env_index] = True
        wanted -= taken
    return mask


def selection_is_trainable(model: Any) -> bool:
    """
    Whether PPO's update can run on the transitions a rollout's selection kept (CVaR-PPO's, and Return Capping's
    CVaR-PPO phase); logs their number as ``train/n_selected_transitions``.

    Not when none was selected (no episode finished in the rollout), nor when one was and ``normalize_advantage``
    would standardise a single advantage: each is a ``RuntimeWarning`` that says so, and the caller skips the update.

    :param model: The algorithm, in its ``train()``: a selection buffer as ``rollout_buffer``, a ``logger`` and
        ``normalize_advantage``.
    :return: Whether to run the update.
    """
    # stacklevel 3: the warnings point at the caller of the algorithm's train(), as when train() warned itself.
    if not record_selection(model, stacklevel=3):
        return False
    if model.rollout_buffer.n_selected == 1 and model.normalize_advantage:
        warnings.warn(
            f"{type(model).__name__}: only one transition was selected in this rollout and one advantage cannot be "
            "standardised; skipping the update (increase n_steps, or set normalize_advantage=False)",
            RuntimeWarning,
            stacklevel=3,
        )
        return False
    return True


@dataclasses.dataclass(frozen=True)
class CVaRPPOArguments(AlgorithmArguments):
    """
    CVaR-PPO's own constructor arguments, declared once, with their defaults and checks.

    :class:`CVaRPPOMixin` takes these fields from an algorithm's keyword arguments (the public classes,
    :class:`CVaRPPO` and :class:`~sb3_cvar.MaskableCVaRPPO`, spell them out in this order, with these defaults and
    types: a test checks it) and sets each as an attribute of the model; ``load()`` validates the ones it is given
    through the same class. Their meanings and ranges are documented in :class:`CVaRPPO`. Building one validates the
    values: a ``ValueError`` names the argument and its accepted range.
    """

    cvar_alpha: float = 0.2
    selection: str = "episodes"

    def __post_init__(self) -> None:
        object.__setattr__(self, "cvar_alpha", check_alpha(self.cvar_alpha, "cvar_alpha"))
        if not isinstance(self.selection, str) or self.selection not in SELECTIONS:
            raise ValueError(f"selection must be one of {SELECTIONS}, got {self.selection!r}")


class CVaRPPOMixin(EpisodeReturnMixin):
    """
    CVaR-PPO on top of any SB3 PPO-style on-policy algorithm (put it first in the bases): the ``cvar_alpha``
    argument, the worst-α transition selection and the skipped update when no episode finished. See
    :class:`CVaRPPO` for the method and the arguments.
    """

    #: The selection buffers this algorithm accepts: (flat observations, ``Dict`` observations).
    selection_buffer_classes: tuple[type, type] = (SelectedRolloutBuffer, SelectedDictRolloutBuffer)
    rollout_buffer: SelectedRolloutBuffer | SelectedDictRolloutBuffer
    #: The kinds of saved model ``load`` takes (their ``Maskable`` versions for MaskableCVaRPPO): a resume, then
    #: warm starts (policy and value function kept, the masked buffer installed).
    _load_families: tuple[str, ...] = ("CVaRPPO", "PPO", "CappedPPO")
    # Provided by the SB3 algorithm this is mixed into.
    _vec_normalize_env: Any
    rollout_buffer_class: type | None
    observation_space: spaces.Space
    n_steps: int
    normalize_advantage: bool

    # Set from CVaRPPOArguments (its fields are the attributes; typed here for mypy).
    cvar_alpha: float
    selection: str

    def __init__(
        self,
        policy: str | type[ActorCriticPolicy],
        env: GymEnv | str,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        arguments = CVaRPPOArguments(**CVaRPPOArguments.pop_from(kwargs))
        check_buffer_class(kwargs.get("rollout_buffer_class"), self.selection_buffer_classes)
        super().__init__(policy, env, _init_setup_model=False, **kwargs)  # type: ignore[call-arg]
        check_raw_rewards(self.env, type(self).__name__)
        self.__dict__.update(arguments.values())
        self._init_episode_returns()
        if _init_setup_model:
            self._setup_model()

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfCVaRPPO],
        path: str | os.PathLike | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfCVaRPPO:
        """
        Load a CVaR-PPO model, or warm-start CVaR-PPO from a trained ``PPO`` or ``CappedPPO`` model (their
        ``Maskable`` versions for MaskableCVaRPPO): the policy and value function are kept, the selection buffer
        installed. Any other file is a ``ValueError`` that says what it holds and which class loads it.

        :param path: Path to the ``.zip`` file.
        :param env: The env to continue training on.
        :param device: Torch device.
        :param custom_objects: As in SB3's ``load``.
        :param print_system_info: As in SB3's ``load``.
        :param force_reset: As in SB3's ``load``.
        :param kwargs: Attributes to set on the loaded model: the fields of :class:`CVaRPPOArguments` (validated
            as in the constructor), ``training_options`` and any PPO attribute.
        :return: The model.
        :raises ValueError: For an argument outside its accepted range, or a file this class does not load.
        """
        given = CVaRPPOArguments.pop_from(kwargs)
        checked = CVaRPPOArguments(**given).values()
        kwargs.update({name: checked[name] for name in given})
        return super().load(  # type: ignore[misc]
            path,
            env=env,
            device=device,
            custom_objects=custom_objects,
            print_system_info=print_system_info,
            force_reset=force_reset,
            **kwargs,
        )

    def _setup_model(self) -> None:
        if self.rollout_buffer_class is None:
            self.rollout_buffer_class = default_buffer_class(self.selection_buffer_classes, self.observation_space)
        super()._setup_model()  # type: ignore[misc]

    def _on_rollout_collected(self, episodes: EpisodeReturns) -> None:
        select = worst_frame_mask if self.selection == "frames" else worst_episode_mask
        self.rollout_buffer.set_mask(select(episodes, self.n_steps, self.cvar_alpha))

    def train(self) -> None:
        if selection_is_trainable(self):
            super().train()  # type: ignore[misc]


class CVaRPPO(CVaRPPOMixin, ConfigurableUpdateMixin, PPO):  # type: ignore[misc]
    """
    CVaR-PPO: the PPO clipped objective (policy and value loss) over the transitions of the worst-α episodes only.

    After each rollout, the episodes that finished in it are ranked by uncapped return; minibatches are drawn only
    from the transitions of those with return ``<= VaR̂_α`` (a :class:`~sb3_cvar.common.buffers.SelectedRolloutBuffer`),
    so ``PPO.train()`` runs unchanged. A rollout in which no episode finished (or, with ``normalize_advantage``, only
    one transition was selected) skips the update with a warning. A trailing one-transition minibatch joins the
    one before it.
    Rewards are raw. Logged: ``rollout/var``, ``rollout/cvar``, ``rollout/n_episodes``,
    ``train/n_selected_transitions``.

    Paper: Mead et al. (ICML 2025), Appendix A, after Tamar et al. (2015), "Optimizing the CVaR via Sampling".

    :param policy: The policy model to use (``MlpPolicy``, ``CnnPolicy``, ``MultiInputPolicy``, ...).
    :param env: The environment to learn from (if registered in Gym, can be str). Rewards must be raw.
    :param cvar_alpha: CVaR level ``α``, ``0 < α <= 1``.
    :param selection: ``"episodes"``: the transitions of the worst-α episodes (the paper's text); ``"frames"``: the
        worst α of the transitions, ranked by their episode's return (the paper's reference code;
        :func:`worst_frame_mask`).
    :param training_options: As :class:`~sb3_cvar.CappedPPO`'s: ``None`` for SB3's ``PPO.train()`` (on the selected
        transitions), or the reference code's update (a :class:`~sb3_cvar.common.training.TrainingOptions` or a
        mapping of its fields).
    :param learning_rate: As PPO's.
    :param n_steps: As PPO's.
    :param batch_size: As PPO's.
    :param n_epochs: As PPO's.
    :param gamma: As PPO's.
    :param gae_lambda: As PPO's.
    :param clip_range: As PPO's.
    :param clip_range_vf: As PPO's.
    :param normalize_advantage: As PPO's.
    :param ent_coef: As PPO's.
    :param vf_coef: As PPO's.
    :param max_grad_norm: As PPO's.
    :param use_sde: As PPO's.
    :param sde_sample_freq: As PPO's.
    :param rollout_buffer_class: As PPO's, and it must be a selection buffer if given (defaults to the right one).
    :param rollout_buffer_kwargs: As PPO's.
    :param target_kl: As PPO's.
    :param stats_window_size: As PPO's.
    :param tensorboard_log: As PPO's.
    :param policy_kwargs: As PPO's.
    :param verbose: As PPO's.
    :param seed: As PPO's.
    :param device: As PPO's.
    :param _init_setup_model: As PPO's.
    """

    def __init__(
        self,
        policy: str | type[ActorCriticPolicy],
        env: GymEnv | str,
        cvar_alpha: float = 0.2,
        selection: str = "episodes",
        training_options: TrainingOptions | Mapping[str, Any] | None = None,
        learning_rate: float | Schedule = 3e-4,
        n_steps: int = 2048,
        batch_size: int = 64,
        n_epochs: int = 10,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        clip_range: float | Schedule = 0.2,
        clip_range_vf: float | Schedule | None = None,
        normalize_advantage: bool = True,
        ent_coef: float = 0.0,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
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
