"""CVaR-PG: the unmodified CVaR policy gradient of Tamar et al. (2015), the paper's Equation 6 baseline."""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple, cast

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import ActorCriticCnnPolicy, ActorCriticPolicy, BasePolicy, MultiInputActorCriticPolicy
from stable_baselines3.common.type_aliases import GymEnv, PyTorchObs, Schedule

from sb3_cvar.common.buffers import (
    MaskableSelectedDictRolloutBuffer,
    MaskableSelectedRolloutBuffer,
    SelectedDictRolloutBuffer,
    SelectedRolloutBuffer,
    check_buffer_class,
    default_buffer_class,
    record_selection,
)
from sb3_cvar.common.episodes import EpisodeReturnMixin, EpisodeReturns, worst_alpha_episodes
from sb3_cvar.common.risk import check_alpha
from sb3_cvar.common.validation import check_integer, check_number, check_raw_rewards

__all__ = [
    "CVaRPG",
    "CVaRPGDictRolloutBuffer",
    "CVaRPGRolloutBuffer",
    "CVaRPGSamples",
    "EpisodeWeights",
    "MaskableCVaRPGDictRolloutBuffer",
    "MaskableCVaRPGRolloutBuffer",
    "cvar_pg_episode_weights",
    "equation_6_loss",
]


class EpisodeWeights(NamedTuple):
    """
    The per-transition factors of Equation 6 for one rollout.

    :param weights: ``1[R_i <= VaR̂] (R_i - VaR̂)`` of the episode each transition belongs to (0 elsewhere),
        shape ``(n_steps, n_envs)``, indexed like the rollout buffer's ``rewards``.
    :param mask: Transitions of the selected episodes (``R_i <= VaR̂``), same shape.
    :param n_episodes: ``N``, the number of complete episodes in the rollout.
    :param value_at_risk: ``VaR̂_α`` of their returns (NaN if ``N == 0``).
    """

    weights: np.ndarray
    mask: np.ndarray
    n_episodes: int
    value_at_risk: float


def cvar_pg_episode_weights(episodes: EpisodeReturns, n_steps: int, alpha: float) -> EpisodeWeights:
    """
    Which transitions enter CVaR-PG's update, and with which factor (Tamar et al. 2015; paper Equation 6).

    The sample is the rollout's *complete* episodes: those that finished in the rollout and whose every transition
    is in this buffer. An episode that began in an earlier rollout is left out altogether (from ``N``, from
    ``VaR̂`` and from the sum): its first transitions were collected by an older policy and are gone, so its
    ``Σ_t ∇log π`` cannot be formed. Episodes still running at the end of the rollout are left out too.

    :param episodes: The rollout's finished episodes.
    :param n_steps: Rollout length (buffer size) per env copy.
    :param alpha: CVaR level.
    :return: The weights, the selection mask, ``N`` and ``VaR̂``.
    """
    weights = np.zeros((n_steps, episodes.n_envs), dtype=np.float32)
    mask = np.zeros((n_steps, episodes.n_envs), dtype=bool)
    complete = [episode for episode in episodes.finished if episode.complete]
    selected, threshold = worst_alpha_episodes(complete, alpha)
    for episode in selected:
        rows = slice(episode.start, episode.end + 1)
        mask[rows, episode.env_index] = True
        weights[rows, episode.env_index] = episode.episode_return - threshold
    return EpisodeWeights(weights, mask, len(complete), threshold)


def equation_6_loss(log_prob: th.Tensor, weights: th.Tensor, n_selected: int, n_episodes: int, alpha: float) -> th.Tensor:
    """
    Minibatch loss whose gradient, on the full set of selected transitions, is minus Equation 6.

    ``-(M / (αN)) · mean_t (R_i - VaR̂) log π(a_t|s_t)`` over the minibatch, with ``M = n_selected``: on all ``M``
    transitions this is ``-(1/(αN)) Σ_i (R_i - VaR̂) Σ_t log π`` exactly, and on a uniformly drawn minibatch of any
    size its gradient is an unbiased estimate of that (so ``learning_rate`` means the same whatever ``batch_size``).

    :param log_prob: ``log π(a_t|s_t)`` of the minibatch's transitions.
    :param weights: Their factors ``R_i - VaR̂`` (``<= 0``).
    :param n_selected: ``M``, the number of selected transitions in the rollout.
    :param n_episodes: ``N``, the number of complete episodes in the rollout.
    :param alpha: CVaR level.
    :return: The scalar loss.
    """
    return -(n_selected / (alpha * n_episodes)) * (weights * log_prob).mean()


class CVaRPGSamples(NamedTuple):
    """
    A minibatch of CVaR-PG: observations, actions, the Equation 6 factor ``R_i - VaR̂`` of each transition and,
    from the ``Maskable...`` buffers, the invalid-action masks (``None`` otherwise).
    """

    observations: PyTorchObs
    actions: th.Tensor
    weights: th.Tensor
    action_masks: th.Tensor | None = None


class _EpisodeWeightsMixin:
    """Adds a per-transition weight array to a masked rollout buffer; minibatches carry it as ``weights``."""

    buffer_size: int
    n_envs: int
    generator_ready: bool
    episode_weights: np.ndarray
    #: Flattened with the standard per-transition arrays (:func:`sb3_cvar.common.buffers.flatten_rollout`).
    extra_flat_fields = ("episode_weights",)

    def reset(self) -> None:
        super().reset()  # type: ignore[misc]
        self.episode_weights = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)

    def set_episode_weights(self, episode_weights: EpisodeWeights) -> None:
        """
        Select the transitions of the worst episodes and store their Equation 6 factors.

        :param episode_weights: The output of :func:`cvar_pg_episode_weights` for this rollout.
        """
        if episode_weights.weights.shape != (self.buffer_size, self.n_envs):
            raise ValueError(f"weights must have shape {(self.buffer_size, self.n_envs)}, got {episode_weights.weights.shape}")
        self.set_mask(episode_weights.mask)  # type: ignore[attr-defined]
        self.episode_weights = episode_weights.weights.astype(np.float32)

    def _get_samples(self, batch_inds: np.ndarray, env: Any = None) -> CVaRPGSamples:  # type: ignore[override]
        samples = super()._get_samples(batch_inds, env)  # type: ignore[misc]
        weights = self.to_torch(self.episode_weights[batch_inds].flatten())  # type: ignore[attr-defined]
        return CVaRPGSamples(samples.observations, samples.actions, weights, getattr(samples, "action_masks", None))


class CVaRPGRolloutBuffer(_EpisodeWeightsMixin, SelectedRolloutBuffer):  # type: ignore[misc]
    """
    :class:`~sb3_cvar.common.buffers.SelectedRolloutBuffer` whose minibatches also carry each transition's
    Equation 6 factor ``R_i - VaR̂`` (:class:`CVaRPGSamples`). Takes ``RolloutBuffer``'s arguments.
    """


class CVaRPGDictRolloutBuffer(_EpisodeWeightsMixin, SelectedDictRolloutBuffer):  # type: ignore[misc]
    """The ``Dict``-observation version of :class:`CVaRPGRolloutBuffer`."""


class MaskableCVaRPGRolloutBuffer(_EpisodeWeightsMixin, MaskableSelectedRolloutBuffer):  # type: ignore[misc]
    """
    :class:`CVaRPGRolloutBuffer` that also stores sb3-contrib's invalid-action masks (minibatches carry them as
    ``action_masks``), for :class:`~sb3_cvar.MaskableCVaRPG`. Takes ``MaskableRolloutBuffer``'s arguments.
    """


class MaskableCVaRPGDictRolloutBuffer(_EpisodeWeightsMixin, MaskableSelectedDictRolloutBuffer):  # type: ignore[misc]
    """The ``Dict``-observation version of :class:`MaskableCVaRPGRolloutBuffer`."""


class CVaRPG(EpisodeReturnMixin, OnPolicyAlgorithm):
    """
    CVaR policy gradient, the likelihood-ratio estimator of Tamar et al. (2015) as used, unmodified, by the paper's
    Equation 6: actor only, no critic, no discounting, complete episodes only,

        ∇J = 1/(αN) Σ_i 1[R_i <= VaR̂_α] (R_i - VaR̂_α) Σ_t ∇log π(a_t|s_t),

    where ``N`` is the number of complete episodes collected in the rollout and ``VaR̂_α`` the empirical VaR of their
    undiscounted (raw) returns. An episode that began in an earlier rollout, or is still running at the rollout's
    end, is not part of the sample (see :func:`cvar_pg_episode_weights`).

    Optimisation is SB3's: ``n_epochs`` passes over the selected transitions in shuffled minibatches of
    ``batch_size``, one optimiser step each, gradient-norm clipping at ``max_grad_norm``. Minibatch loss:
    ``-(M / (αN)) · mean_{t in batch} (R_i - VaR̂) log π(a_t|s_t)`` with ``M`` the number of selected transitions,
    so a full batch (``batch_size >= M``) has exactly the gradient of Equation 6 (negated, for descent) and every
    smaller minibatch an unbiased estimate of it (same scale whatever ``batch_size``).
    When the Equation 6 gradient is identically zero (all selected returns equal ``VaR̂``, e.g. a policy with a
    deterministic return) no optimiser step is taken, so Adam's momentum does not move a converged policy.

    The policy is SB3's ``ActorCriticPolicy`` (``"MlpPolicy"`` etc.); its value head is evaluated during rollouts
    (SB3's ``collect_rollouts`` asks for values) but never trained or used. Rewards must be raw.
    Logged: ``rollout/var``, ``rollout/cvar``, ``rollout/n_episodes`` (all episodes that finished in the rollout),
    ``train/n_complete_episodes`` (``N``), ``train/var`` (the ``VaR̂`` of Equation 6),
    ``train/n_selected_transitions``, ``train/policy_gradient_loss``, ``train/entropy``.

    Paper: Mead et al. (ICML 2025), Equation 6, https://arxiv.org/abs/2504.20887 ;
    Tamar, Glassner & Mannor (AAAI 2015), "Optimizing the CVaR via Sampling", https://arxiv.org/abs/1404.3862

    :param policy: The policy model to use (``MlpPolicy``, ``CnnPolicy``, ``MultiInputPolicy``, ...).
    :param env: The environment to learn from (if registered in Gym, can be str). Rewards must be raw.
    :param cvar_alpha: CVaR level ``α``, ``0 < α <= 1``.
    :param learning_rate: The learning rate, a constant or a function of the remaining progress (from 1 to 0).
    :param n_steps: Env steps per env copy per rollout (the rollout has ``n_steps * n_envs`` transitions).
    :param batch_size: Minibatch size, over the selected transitions.
    :param n_epochs: Number of passes over the selected transitions per rollout.
    :param ent_coef: Entropy bonus coefficient; 0 (the default) is the unmodified Equation 6.
    :param max_grad_norm: Maximum gradient norm (clipping).
    :param use_sde: Whether to use generalized State Dependent Exploration (gSDE) instead of action noise.
    :param sde_sample_freq: Sample a new gSDE noise matrix every n steps (-1: only at the start of the rollout).
    :param rollout_buffer_class: Rollout buffer class; :class:`CVaRPGRolloutBuffer` (or the Dict version) or a
        subclass. ``None`` picks the right one.
    :param rollout_buffer_kwargs: Keyword arguments for the rollout buffer.
    :param stats_window_size: Window size for the rollout logging (number of episodes averaged).
    :param tensorboard_log: The log location for tensorboard (if None, no logging).
    :param policy_kwargs: Additional arguments for the policy on creation.
    :param verbose: Verbosity level: 0 no output, 1 info messages, 2 debug messages.
    :param seed: Seed for the pseudo random generators.
    :param device: Device (cpu, cuda, ...) on which the code should be run.
    :param _init_setup_model: Whether or not to build the network at the creation of the instance.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": ActorCriticPolicy,
        "CnnPolicy": ActorCriticCnnPolicy,
        "MultiInputPolicy": MultiInputActorCriticPolicy,
    }
    #: The rollout buffers this algorithm accepts: (flat observations, ``Dict`` observations).
    weight_buffer_classes: tuple[type, type] = (CVaRPGRolloutBuffer, CVaRPGDictRolloutBuffer)
    rollout_buffer: CVaRPGRolloutBuffer | CVaRPGDictRolloutBuffer  # type: ignore[assignment]
    #: The kind of saved model ``load`` takes (``MaskableCVaRPG`` for MaskableCVaRPG); anything else is refused.
    _load_families: tuple[str, ...] = ("CVaRPG",)
    policy: ActorCriticPolicy

    def __init__(
        self,
        policy: str | type[ActorCriticPolicy],
        env: GymEnv | str,
        cvar_alpha: float = 0.2,
        learning_rate: float | Schedule = 3e-4,
        n_steps: int = 2048,
        batch_size: int = 64,
        n_epochs: int = 10,
        ent_coef: float = 0.0,
        max_grad_norm: float = 0.5,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        rollout_buffer_class: type[RolloutBuffer] | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        cvar_alpha = check_alpha(cvar_alpha, "cvar_alpha")
        n_steps = cast(int, check_integer(n_steps, "n_steps"))
        batch_size = cast(int, check_integer(batch_size, "batch_size"))
        n_epochs = cast(int, check_integer(n_epochs, "n_epochs"))
        ent_coef = check_number(ent_coef, "ent_coef", 0.0)
        max_grad_norm = check_number(max_grad_norm, "max_grad_norm", 0.0, open_low=True)
        check_buffer_class(rollout_buffer_class, self.weight_buffer_classes)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            # No discounting and no critic (Equation 6): SB3's GAE still runs on the buffer but is never used.
            gamma=1.0,
            gae_lambda=1.0,
            ent_coef=ent_coef,
            vf_coef=0.0,
            max_grad_norm=max_grad_norm,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            rollout_buffer_class=rollout_buffer_class,
            rollout_buffer_kwargs=rollout_buffer_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
            supported_action_spaces=(spaces.Box, spaces.Discrete, spaces.MultiDiscrete, spaces.MultiBinary),
        )
        check_raw_rewards(self.env, type(self).__name__)
        self.batch_size = batch_size
        self.n_epochs = n_epochs
        self.cvar_alpha = cvar_alpha
        self._init_episode_returns()
        self._n_complete_episodes = 0
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        if self.rollout_buffer_class is None:
            self.rollout_buffer_class = default_buffer_class(self.weight_buffer_classes, self.observation_space)
        super()._setup_model()

    def _on_rollout_collected(self, episodes: EpisodeReturns) -> None:
        selection = cvar_pg_episode_weights(episodes, self.n_steps, self.cvar_alpha)
        self.rollout_buffer.set_episode_weights(selection)
        self._n_complete_episodes = selection.n_episodes
        self.logger.record("train/n_complete_episodes", selection.n_episodes)
        if selection.n_episodes > 0:
            self.logger.record("train/var", selection.value_at_risk)

    def _policy_distribution(self, batch: CVaRPGSamples) -> Any:
        """
        :param batch: A minibatch.
        :return: The current policy's action distribution at the minibatch's observations.
        """
        return self.policy.get_distribution(batch.observations)

    def train(self) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        if not record_selection(self, stacklevel=2):
            return
        n_selected = self.rollout_buffer.n_selected
        if not np.any(self.rollout_buffer.episode_weights):
            # Every selected return equals VaR̂: Equation 6's gradient is exactly zero, so there is nothing to step.
            self.logger.record("train/policy_gradient_loss", 0.0)
            return
        pg_losses, entropies = [], []
        for _ in range(self.n_epochs):
            for batch in self.rollout_buffer.get(self.batch_size):
                actions = batch.actions
                if isinstance(self.action_space, spaces.Discrete):
                    actions = actions.long().flatten()
                distribution = self._policy_distribution(batch)
                log_prob = distribution.log_prob(actions)
                # Gradient ascent on J of Equation 6, scaled for minibatch means (see equation_6_loss).
                policy_loss = equation_6_loss(log_prob, batch.weights, n_selected, self._n_complete_episodes, self.cvar_alpha)
                entropy = distribution.entropy()
                entropy_mean = entropy.mean() if entropy is not None else -log_prob.mean()
                loss = policy_loss - self.ent_coef * entropy_mean if self.ent_coef > 0 else policy_loss

                self.policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()
                pg_losses.append(policy_loss.item())
                entropies.append(entropy_mean.item())
        self._n_updates += self.n_epochs
        self.logger.record("train/policy_gradient_loss", float(np.mean(pg_losses)))
        self.logger.record("train/entropy", float(np.mean(entropies)))
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if hasattr(self.policy, "log_std"):
            self.logger.record("train/std", th.exp(self.policy.log_std).mean().item())
