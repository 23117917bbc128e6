"""Return Capping (Mead, Costen, Lacerda & Hawes, ICML 2025, Algorithm 1) on top of SB3's PPO."""

from __future__ import annotations

import dataclasses
import io
import pathlib
import warnings
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib.common.maskable.buffers import MaskableDictRolloutBuffer, MaskableRolloutBuffer
from stable_baselines3 import PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import DictRolloutBuffer, RolloutBuffer
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.vec_env import VecNormalize

from sb3_cvar.common.arguments import AlgorithmArguments
from sb3_cvar.common.buffers import SelectedDictRolloutBuffer, SelectedRolloutBuffer, check_buffer_class, default_buffer_class
from sb3_cvar.common.capping import (
    CapStep,
    adjusted_rewards,
    cap_step,
    check_cap_eta_down,
    check_cap_params,
    check_min_cap_estimate,
    check_uncapped_weight,
    update_cap,
)
from sb3_cvar.common.episodes import EpisodeReturnMixin, EpisodeReturns, RewardAdjustment
from sb3_cvar.common.min_cap import estimate_min_cap
from sb3_cvar.common.risk import check_alpha, var
from sb3_cvar.common.training import ConfigurableUpdateMixin, TrainingOptions, constructor_arguments
from sb3_cvar.common.validation import check_integer, check_raw_rewards, read_model_data
from sb3_cvar.common.wrappers import DEFAULT_EPISODE_STEP_LIMIT, check_episode_step_limit
from sb3_cvar.cvar_ppo.cvar_ppo import selection_is_trainable, worst_episode_mask

__all__ = ["CapArguments", "CappedPPO", "ReturnCappingMixin"]

SelfCappedPPO = TypeVar("SelfCappedPPO", bound="ReturnCappingMixin")

#: When the rollout buffer must be a selection buffer, for the error that refuses another.
_PHASE_NEEDS_SELECTION = " when cvar_ppo_steps > 0 (the CVaR-PPO phase trains on the worst-α episodes' transitions only)"
#: The buffers SB3 and sb3-contrib pick when none is given (``None`` for files saved before SB3 kept the class).
_PLAIN_BUFFERS = (None, RolloutBuffer, DictRolloutBuffer, MaskableRolloutBuffer, MaskableDictRolloutBuffer)


@dataclasses.dataclass(frozen=True)
class CapArguments(AlgorithmArguments):
    """
    Return Capping's own constructor arguments, declared once, with their defaults and checks.

    :class:`ReturnCappingMixin` takes these fields from an algorithm's keyword arguments (the public classes,
    :class:`CappedPPO` and :class:`~sb3_cvar.MaskableCappedPPO`, spell them out in this order, with these defaults
    and types: a test checks it) and sets each as an attribute of the model; ``load()`` validates the ones it is
    given, with the saved ones, through the same class. Their meanings and ranges are documented in
    :class:`CappedPPO`. Building one validates the values: a ``ValueError`` names the argument and its accepted
    range; numbers come out as floats (``min_cap_episodes`` and ``cvar_ppo_steps`` ints, ``initial_cap`` ``min_cap``
    when ``None``).
    """

    cvar_alpha: float = 0.2
    cap_eta: CapStep = 0.2
    min_cap: float | str = 0.0
    initial_cap: float | None = None
    min_cap_policy: Callable | BaseAlgorithm | None = None
    min_cap_episodes: int = 1000
    min_cap_episode_step_limit: int | None = DEFAULT_EPISODE_STEP_LIMIT
    uncapped_weight: float = 0.0
    cap_eta_down: CapStep | None = None
    cvar_ppo_steps: int = 0

    def __post_init__(self) -> None:
        set_field = object.__setattr__  # a frozen dataclass: the checked values replace the given ones once, here
        set_field(self, "cvar_alpha", check_alpha(self.cvar_alpha, "cvar_alpha"))
        set_field(self, "uncapped_weight", check_uncapped_weight(self.uncapped_weight))
        set_field(self, "cap_eta_down", check_cap_eta_down(self.cap_eta_down))
        cap_eta, min_cap, initial_cap = check_cap_params(self.cap_eta, self.min_cap, self.initial_cap)
        check_min_cap_estimate(min_cap, initial_cap, self.min_cap_policy, self.min_cap_episodes)
        set_field(self, "cap_eta", cap_eta)
        set_field(self, "min_cap", min_cap)
        set_field(self, "initial_cap", initial_cap)
        set_field(self, "min_cap_episodes", int(self.min_cap_episodes))
        limit = check_episode_step_limit(self.min_cap_episode_step_limit, "min_cap_episode_step_limit")
        set_field(self, "min_cap_episode_step_limit", limit)
        set_field(self, "cvar_ppo_steps", check_integer(self.cvar_ppo_steps, "cvar_ppo_steps", 0))


class ReturnCappingMixin(EpisodeReturnMixin):
    """
    Return Capping on top of any SB3 PPO-style on-policy algorithm (put it first in the bases): the constructor
    arguments, the per-step reward adjustment, the cap update, estimated minimum caps, warm-start loading and the
    optional first CVaR-PPO phase.
    See :class:`CappedPPO` for the method and the arguments.
    """

    #: The kinds of saved model ``load`` takes (their ``Maskable`` versions for a masked algorithm): a resume, then
    #: warm starts.
    _load_families: tuple[str, ...] = ("CappedPPO", "PPO", "CVaRPPO")
    #: The selection buffers of the CVaR-PPO phase (``cvar_ppo_steps > 0``): (flat observations, ``Dict`` observations).
    selection_buffer_classes: tuple[type, type] = (SelectedRolloutBuffer, SelectedDictRolloutBuffer)
    # Provided by the SB3 algorithm this is mixed into.
    _vec_normalize_env: VecNormalize | None
    _last_episode_starts: np.ndarray | None
    verbose: int
    num_timesteps: int
    _total_timesteps: int
    n_steps: int
    normalize_advantage: bool
    observation_space: spaces.Space
    rollout_buffer_class: type[RolloutBuffer] | None
    # Set from CapArguments (its fields are the attributes; typed here for mypy).
    cvar_alpha: float
    cap_eta: CapStep
    #: ``C^M``: a number, or ``"random"`` / ``"conservative"`` until estimated at the start of ``learn()``.
    min_cap: float | str
    initial_cap: float | None
    min_cap_policy: Callable | BaseAlgorithm | None
    min_cap_episodes: int
    min_cap_episode_step_limit: int | None
    uncapped_weight: float
    cap_eta_down: CapStep | None
    cvar_ppo_steps: int

    def __init__(
        self,
        policy: str | type[ActorCriticPolicy],
        env: GymEnv | str,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        arguments = CapArguments(**CapArguments.pop_from(kwargs))
        if arguments.cvar_ppo_steps > 0:
            check_buffer_class(kwargs.get("rollout_buffer_class"), self.selection_buffer_classes, _PHASE_NEEDS_SELECTION)
        super().__init__(policy, env, _init_setup_model=False, **kwargs)  # type: ignore[call-arg]
        check_raw_rewards(self.env, type(self).__name__)
        self.__dict__.update(arguments.values())
        #: Whether the rollout being collected (after it: the last one) is in the CVaR-PPO phase (``cvar_ppo_steps``).
        self.cvar_ppo_phase = False
        #: The current cap ``C`` (raw return units); saved with the model, so ``learn()`` resumes with it.
        self.cap = arguments.initial_cap if arguments.initial_cap is not None else float("nan")
        #: ``VaR̂_α`` of the last rollout that finished an episode (``nan`` before any).
        self.last_var = float("nan")
        self._init_episode_returns()
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        if self.cvar_ppo_steps > 0 and self.rollout_buffer_class is None:
            # The phase selects the worst-α episodes' transitions; after it, the buffer's reset selects every one.
            self.rollout_buffer_class = default_buffer_class(self.selection_buffer_classes, self.observation_space)
        super()._setup_model()  # type: ignore[misc]

    def _excluded_save_params(self) -> list[str]:
        # The policy is only needed to estimate min_cap (after which min_cap is a number); it may be a whole model.
        return [*super()._excluded_save_params(), "min_cap_policy"]

    def _setup_learn(self, *args: Any, **kwargs: Any) -> Any:
        result = super()._setup_learn(*args, **kwargs)
        if isinstance(self.min_cap, str):
            self._estimate_min_cap()
        return result

    def _estimate_min_cap(self) -> None:
        assert self.env is not None
        policy = None if self.min_cap == "random" else self.min_cap_policy
        estimate, steps = estimate_min_cap(
            self.env,
            policy,
            self.cvar_alpha,
            self.min_cap_episodes,
            getattr(self, "min_cap_episode_step_limit", DEFAULT_EPISODE_STEP_LIMIT),
            parameter=f"{type(self).__name__}'s min_cap_episode_step_limit",
        )
        if self.verbose >= 1:
            print(
                f"Estimated min_cap = {estimate:.4g}: CVaR_{self.cvar_alpha} of the {self.min_cap} policy over "
                f"{self.min_cap_episodes} episodes ({steps} env steps)"
            )
        self.min_cap = self.cap = estimate
        self.logger.record("train/min_cap", estimate)
        self.logger.record("train/min_cap_episodes", self.min_cap_episodes)
        self.logger.record("train/min_cap_env_steps", steps)
        # The estimate ran episodes on the training env: start learning from a fresh reset, as SB3 would.
        self._last_obs = self.env.reset()  # type: ignore[assignment]
        self._last_episode_starts = np.ones((self.env.num_envs,), dtype=bool)
        self.episode_returns = EpisodeReturns(self.env.num_envs)

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfCappedPPO],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfCappedPPO:
        """
        Load a CappedPPO model, or warm-start Return Capping from a trained SB3 ``PPO`` model.

        A CappedPPO checkpoint resumes with its saved cap (floored at a new ``min_cap`` if one is given). A PPO or
        CVaRPPO ``.zip`` (MaskablePPO or MaskableCVaRPPO for MaskableCappedPPO; the paper's "Return Capping
        (offset)") keeps its policy and value function, and the cap starts at ``initial_cap`` (default
        ``min_cap``). Any other file is a ``ValueError`` that says what it holds and which class loads it. Risk
        arguments given here are validated as in the constructor. A file saved before ``cvar_ppo_steps`` existed
        loads with 0; with ``cvar_ppo_steps > 0`` the model gets the selection buffer the phase needs (in place of a
        saved plain ``RolloutBuffer``; any other non-selection ``rollout_buffer_class`` is a ``ValueError``).

        :param path: Path to the ``.zip`` file.
        :param env: The env to continue training on.
        :param device: Torch device.
        :param custom_objects: As in SB3's ``load``.
        :param print_system_info: As in SB3's ``load``.
        :param force_reset: As in SB3's ``load``.
        :param kwargs: Attributes to set on the loaded model: the fields of :class:`CapArguments` (Return Capping's
            arguments; those not given keep their saved values, or their defaults for a warm start),
            ``training_options`` and any PPO attribute.
        :return: The model.
        :raises ValueError: For a risk argument outside its accepted range, a file this class does not load, or a
            ``rollout_buffer_class`` (given or saved) that is not a selection buffer with ``cvar_ppo_steps > 0``.
        """
        data = read_model_data(path, custom_objects, cls.__name__)
        resume = "cap" in data
        given = CapArguments.pop_from(kwargs)
        merged = {name: given.get(name, data.get(name, default)) for name, default in CapArguments.defaults().items()}
        # A resume keeps its saved cap: initial_cap is not checked against a new min_cap then.
        checked = CapArguments(**{**merged, "initial_cap": None} if resume else merged)
        if not resume:
            kwargs.pop("cap", None)
        if checked.cvar_ppo_steps > 0:
            if "rollout_buffer_class" in kwargs:
                check_buffer_class(kwargs["rollout_buffer_class"], cls.selection_buffer_classes, _PHASE_NEEDS_SELECTION)
            elif resume and data.get("rollout_buffer_class") in _PLAIN_BUFFERS:
                kwargs["rollout_buffer_class"] = None  # saved without the phase: _setup_model picks the selection buffer
            elif resume:
                check_buffer_class(data.get("rollout_buffer_class"), cls.selection_buffer_classes, _PHASE_NEEDS_SELECTION)
        # SB3's load runs _setup_model before the checked values are set below: it needs this one to pick the buffer.
        kwargs["cvar_ppo_steps"] = checked.cvar_ppo_steps
        model = super().load(  # type: ignore[misc]
            path,
            env=env,
            device=device,
            custom_objects=custom_objects,
            print_system_info=print_system_info,
            force_reset=force_reset,
            **kwargs,
        )
        model.__dict__.update({**checked.values(), "initial_cap": merged["initial_cap"]})
        if resume:
            if isinstance(model.min_cap, float):
                model.cap = max(model.cap, model.min_cap)
        else:
            # A number when min_cap is one (the start, >= min_cap); an estimated min_cap sets the cap in learn().
            model.cap = float("nan") if checked.initial_cap is None else checked.initial_cap
            model.last_var = float("nan")
            model.episode_returns = None
        return model

    def collect_rollouts(self, *args: Any, **kwargs: Any) -> bool:
        # SB3's env steps before this rollout decide; they count from the start of training (of the first learn() when
        # a later one passes reset_num_timesteps=False), so a model resumed past the phase stays past it.
        self.cvar_ppo_phase = self.num_timesteps < self.cvar_ppo_steps
        return super().collect_rollouts(*args, **kwargs)

    def _reward_adjustment(self) -> RewardAdjustment | None:
        if self.cvar_ppo_phase:
            return None  # CVaR-PPO learns from the raw rewards
        cap, weight = self.cap, self.uncapped_weight  # load() gives models saved before it existed the default 0
        return lambda previous, current, _raw: adjusted_rewards(previous, current, cap, weight)

    def _on_rollout_collected(self, episodes: EpisodeReturns) -> None:
        self.logger.record("rollout/cap", self.cap)
        returns = episodes.finished_returns
        if self.cvar_ppo_phase:
            # CVaR-PPO (paper Appendix A): train on the worst-α finished episodes only; the cap stays where it started,
            # as when Return Capping continues a CVaR-PPO model from initial_cap.
            buffer: Any = self.rollout_buffer  # type: ignore[attr-defined]  # a selection buffer (_setup_model, load)
            buffer.set_mask(worst_episode_mask(episodes, self.n_steps, self.cvar_alpha))
            if len(returns) > 0:
                self.last_var = var(returns, self.cvar_alpha)
            return
        name = type(self).__name__
        if len(returns) == 0:
            longest = int(episodes.lengths.max()) if episodes.lengths.size else 0
            warnings.warn(
                f"{name}: no episode finished in this rollout (the longest running episode has {longest} steps), so "
                f"the cap stays at {self.cap:.4g} and the adjusted rewards of unfinished episodes only reflect the cap "
                "(all 0 once every running return is above it); increase n_steps, or give the env a time limit "
                "(gymnasium.wrappers.TimeLimit), so that rollouts contain complete episodes",
                RuntimeWarning,
                stacklevel=2,
            )
            return
        if len(returns) * self.cvar_alpha < 1.0:
            warnings.warn(
                f"{name}: the VaR_{self.cvar_alpha:g} estimate of this rollout rests on {len(returns)} finished "
                f"episode(s), fewer than 1/cvar_alpha = {1.0 / self.cvar_alpha:.4g}, so it is the worst return of the "
                "rollout and the cap update is noisy; increase n_steps or the number of envs",
                RuntimeWarning,
                stacklevel=2,
            )
        assert isinstance(self.min_cap, float), "an estimated min_cap is resolved in _setup_learn"
        self.last_var = var(returns, self.cvar_alpha)
        # SB3's progress remaining after this rollout (its own is updated only after collect_rollouts returns).
        total = self._total_timesteps
        progress = 1.0 if total <= 0 else min(max(1.0 - self.num_timesteps / total, 0.0), 1.0)
        eta = cap_step(self.cap_eta, progress, "cap_eta")
        eta_down = None if self.cap_eta_down is None else cap_step(self.cap_eta_down, progress, "cap_eta_down")
        self.cap = update_cap(self.cap, self.last_var, eta, self.min_cap, eta_down)

    def train(self) -> None:
        if self.cvar_ppo_steps > 0:
            self.logger.record("train/cvar_ppo_phase", int(self.cvar_ppo_phase))
        # In the CVaR-PPO phase, CVaR-PPO's skips: no selected transition, or a single one to standardise.
        if self.cvar_ppo_phase and not selection_is_trainable(self):
            return
        super().train()  # type: ignore[misc]


class CappedPPO(ReturnCappingMixin, ConfigurableUpdateMixin, PPO):
    """
    Return Capping: PPO on episode returns capped at ``C``, where ``C`` tracks the ``VaR_α`` of the current policy.

    Paper: "Return Capping: Sample-Efficient CVaR Policy Gradient Optimisation", Mead, Costen, Lacerda & Hawes
    (ICML 2025), https://arxiv.org/abs/2504.20887

    Maximising ``E[min(R, C)]`` with ``C = VaR_α(π*)`` has the same optimum as maximising ``CVaR_α`` (paper
    Section 4.1), but every trajectory contributes to the gradient instead of only the worst ``α``. Each step's
    reward is replaced, per env copy, by ``r^a_t = min(R_t, C) - min(R_{t-1}, C)`` where ``R_t`` is the episode's
    running undiscounted, uncapped return (``R_{-1} = 0``), *before* SB3's timeout bootstrap and GAE; PPO then
    discounts the adjusted rewards as usual. After each rollout, ``C <- max(C + η (VaR̂_α - C), C^M)`` with
    ``VaR̂_α`` the empirical VaR of the uncapped returns of the episodes that ended in the rollout (``C`` is kept
    when none ended, with a ``RuntimeWarning``; another warns when fewer than ``1/α`` ended, as ``VaR̂_α`` is then
    the rollout's worst return).

    Logged every rollout: ``rollout/cap`` (the cap applied to this rollout's rewards), ``rollout/var`` and
    ``rollout/cvar`` (of this rollout's finished episodes, uncapped), ``rollout/n_episodes``. Monitor and
    ``rollout/ep_rew_mean`` keep reporting raw returns.

    :param policy: The policy model to use (``MlpPolicy``, ``CnnPolicy``, ``MultiInputPolicy``, ...).
    :param env: The environment to learn from (if registered in Gym, can be str). Its rewards must be raw:
        a ``VecNormalize`` with ``norm_reward=True`` is refused.
    :param cvar_alpha: CVaR level ``α`` of the objective, ``0 < α <= 1``.
    :param cap_eta: Cap step size ``η``, ``0 < η <= 1``, or a schedule: a function of the progress remaining (1 at the
        start of ``learn()``, 0 at its end) returning a step in ``[0, 1]``, as SB3's ``learning_rate`` (e.g.
        :class:`~sb3_cvar.common.capping.LinearCapStep`; RL Zoo: ``cap_eta: lin_0.2``).
    :param min_cap: Minimum cap ``C^M`` in raw return units (finite). Any policy's ``CVaR_α`` is a valid minimum
        (paper Section 4.2), e.g. that of a policy that does nothing. The default 0 suits envs whose
        do-nothing return is 0 (the betting game); set it for your env. Or ``"random"``: estimate it, before the
        first rollout, as the ``CVaR_α`` of the uniformly random policy over ``min_cap_episodes`` episodes on the
        training env; or ``"conservative"``: the same for ``min_cap_policy``. The estimate replaces the string
        (so it is saved) and is logged as ``train/min_cap`` with ``train/min_cap_episodes``.
    :param initial_cap: Cap at the start of training, ``>= min_cap``; ``None`` starts at ``min_cap`` (Algorithm 1).
        Must be ``None`` when ``min_cap`` is estimated.
    :param min_cap_policy: The policy for ``min_cap="conservative"``: an SB3 model or a function of the batched
        observation returning actions (one action is broadcast to every env copy).
    :param min_cap_episodes: Number of episodes for an estimated ``min_cap`` (positive integer).
    :param min_cap_episode_step_limit: While estimating ``min_cap``, an episode that runs this many steps without
        ending raises :class:`~sb3_cvar.common.wrappers.EpisodeStepLimitError` (a ``RuntimeError``) instead of
        waiting forever on an env whose episodes never end: an integer ``>= 1`` (default 100_000), or ``None``
        for no limit.
    :param uncapped_weight: ``ε`` in ``[0, 1)``: train on ``(1 - ε) E[min(R, C)] + ε E[R]`` instead of
        ``E[min(R, C)]`` (each step's reward becomes ``(1 - ε) r^a_t + ε r_t``). 0 (the default) is the paper's method.
        A small ``ε`` breaks the capped objective's ties in favour of the higher uncapped mean, the same rule as
        :func:`sb3_cvar.exact.capped_optimum`: where every return is above the cap (a flat capped objective, e.g. an
        agent that never reaches the goal and never pays the guard while ``C`` sits at that return) the uncapped
        return still orders the policies. Not in the paper (results: ``benchmarks/RESULTS.md``).
    :param cap_eta_down: Step size ``η_down`` in ``(0, 1]`` (or a schedule, as ``cap_eta``) used instead of ``η`` when
        ``VaR̂_α < C`` (the cap comes down); ``None`` (the default, the paper's rule) uses ``η`` both ways. With
        ``initial_cap`` above a return that many episodes share, ``cap_eta=1`` and a smaller ``cap_eta_down``, the cap
        takes a few updates to come down to the VaR and then follows it up at once: an exit from a plateau where the
        capped objective and the CVaR are flat. Not in the paper.
    :param cvar_ppo_steps: Env steps of a first CVaR-PPO phase: an integer ``>= 0``; 0 (the default) is the paper's
        method. A rollout is in the phase when SB3's ``num_timesteps`` at the start of its collection is below
        ``cvar_ppo_steps`` (counted from the start of training: a model resumed with ``learn(...,
        reset_num_timesteps=False)`` past the phase stays past it; ``reset_num_timesteps=True`` starts the count, and
        the phase, again). A phase rollout is :class:`~sb3_cvar.CVaRPPO`'s with ``selection="episodes"``: raw rewards
        (times ``training_options.reward_scale``), an update on the transitions of the rollout's worst-α finished
        episodes only (skipped with a ``RuntimeWarning`` when none is selected, or one with ``normalize_advantage``),
        and no cap update: the cap stays at its initial value (``rollout/cap`` is still logged). Later rollouts are
        Return Capping's. Logged at every update when ``cvar_ppo_steps > 0`` (with SB3's other ``train/`` keys):
        ``train/cvar_ppo_phase`` (1 in the phase, 0 after) and, in the phase, ``train/n_selected_transitions``. The
        rollout buffer is then a :class:`~sb3_cvar.common.buffers.SelectedRolloutBuffer` (``SelectedDictRolloutBuffer``
        for ``Dict`` observations); after the phase it selects every transition, and its minibatches are SB3's except
        that a trailing one-transition minibatch joins the one before. Not in the paper. Why: on the unmasked discrete
        Guarded Maze, Return Capping from scratch commits early to the risky guard route, while a two-stage pipeline,
        CVaR-PPO for the first half of the budget and then Return Capping continuing its model, reached the safe route
        on 10/10 selection seeds where the plain row had 3/10 (``benchmarks/study_findings.md``, arm
        ``cvar_ppo_50k_nomask``). The phase built in here is not that pipeline (one model, with one set of
        hyperparameters, one learning-rate schedule and one optimiser state across both parts). On that maze's row it
        has not helped yet: 2 of 5 selection seeds at the safe route with ``cvar_ppo_steps=50000``, one left where every
        episode times out and two on the guard route (arm ``cvar_ppo_phase_50k_nomask``); no shipped row uses it.
    :param training_options: ``None`` (the default): SB3's ``PPO.train()``. Else a
        :class:`~sb3_cvar.common.training.TrainingOptions`, or a mapping of some of its fields (an RL Zoo row's nested
        ``training_options:`` key): the paper's reference code's PPO update (reward scale, advantage normalisation
        and floor, GAE recomputed per epoch, Huber value loss, minibatches drawn with replacement).
    :param learning_rate: As :class:`stable_baselines3.PPO`'s (a number or a schedule).
    :param n_steps: As PPO's: steps per env copy per rollout (a rollout should finish several episodes).
    :param batch_size: As PPO's.
    :param n_epochs: As PPO's.
    :param gamma: As PPO's (discounts the adjusted rewards).
    :param gae_lambda: As PPO's.
    :param clip_range: As PPO's.
    :param clip_range_vf: As PPO's.
    :param normalize_advantage: As PPO's.
    :param ent_coef: As PPO's (change it during training with :class:`~sb3_cvar.callbacks.EntropyCoefficientSchedule`
        or :class:`~sb3_cvar.callbacks.EntropyCoefficientOnCVaR`).
    :param vf_coef: As PPO's.
    :param max_grad_norm: As PPO's.
    :param use_sde: As PPO's.
    :param sde_sample_freq: As PPO's.
    :param rollout_buffer_class: As PPO's; with ``cvar_ppo_steps > 0`` it must be a selection buffer if given (defaults
        to the right one).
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
