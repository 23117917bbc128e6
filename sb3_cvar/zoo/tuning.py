"""RL Zoo's ``-optimize`` with a CVaR objective: samplers, the trial evaluation callback and the zoo patch.

``python -m rl_zoo3.train --algo capped_ppo --env CappedBetting-v0 -optimize --n-trials 20 --n-evaluations 5
--storage study.log --study-name betting`` tunes this package's algorithms with the zoo's own machinery (its
Optuna samplers and pruners, ``--storage``, ``--study-name``, ``--n-jobs``, reports and ``--trial-id`` replay).
Only two things change, and only for the algorithms in :data:`HYPERPARAMS_SAMPLER`:

- each trial's value, and every intermediate value reported for pruning, is the **CVaR_α of the evaluation
  episodes** (α: the trial model's ``cvar_alpha``, i.e. the YAML row's), not their mean; VaR_α, the mean and the
  episode count go into the trial's user attributes (:class:`CVaRTrialEvalCallback`);
- the search spaces are this module's (:data:`SEARCH_SPACES`), which a YAML row (or ``-params``) can narrow or
  change with a ``search_space`` key, e.g. ``search_space: {min_cap: [0.0, 16.0, "random"], n_steps_pow: [6, 7]}``.

Evaluation uses the stochastic policy (the one static CVaR training optimises); set ``SB3_CVAR_TUNING_DETERMINISTIC=1``
to evaluate the mode instead (RL Zoo has no ``--deterministic-eval`` option). Each evaluation runs at least
``ceil(MIN_TAIL_EPISODES / α)`` episodes, so that the CVaR is the mean of at least :data:`MIN_TAIL_EPISODES`
returns; a larger ``--eval-episodes`` is used as given.

:func:`patch_experiment_manager` is called by :mod:`sb3_cvar.zoo.registration` when ``rl_zoo3.exp_manager`` is imported.
"""

from __future__ import annotations

import functools
import math
import os
import socket
import threading
from collections import OrderedDict
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

import numpy as np
import optuna
from torch import nn

from sb3_cvar.common.capping import MIN_CAP_ESTIMATES
from sb3_cvar.common.evaluation import evaluate_returns
from sb3_cvar.common.risk import check_alpha, cvar, var
from sb3_cvar.common.wrappers import DEFAULT_EPISODE_STEP_LIMIT

__all__ = [
    "HYPERPARAMS_CONVERTER",
    "HYPERPARAMS_SAMPLER",
    "MIN_TAIL_EPISODES",
    "SEARCH_SPACES",
    "CVaRTrialEvalCallback",
    "Categorical",
    "FloatRange",
    "IntRange",
    "check_search_space",
    "convert_cvar_params",
    "n_eval_episodes_for",
    "patch_experiment_manager",
    "sample_capped_ppo_params",
    "sample_cvar_pg_params",
    "sample_cvar_ppo_params",
]

#: Least number of returns in the α tail of each evaluation: evaluations run ``max(--eval-episodes,
#: ceil(MIN_TAIL_EPISODES / α))`` episodes (50 at α = 0.2, 200 at α = 0.05). With fewer, the CVaR of a trial
#: is the mean of a handful of returns and the study ranks noise.
MIN_TAIL_EPISODES = 10

#: ``SB3_CVAR_TUNING_DETERMINISTIC`` values that switch evaluation to the deterministic (mode) policy.
TRUE_VALUES = frozenset({"1", "true", "yes", "on"})


# --------------------------------------------------------------------------------------------------------------------
# Search spaces


@dataclass(frozen=True)
class FloatRange:
    """A float parameter sampled in ``[low, high]`` (log-uniformly if ``log``)."""

    low: float
    high: float
    log: bool = False

    def suggest(self, trial: optuna.Trial, name: str) -> float:
        return trial.suggest_float(name, self.low, self.high, log=self.log)


@dataclass(frozen=True)
class IntRange:
    """An integer parameter sampled in ``[low, high]``."""

    low: int
    high: int

    def suggest(self, trial: optuna.Trial, name: str) -> int:
        return trial.suggest_int(name, self.low, self.high)


@dataclass(frozen=True)
class Categorical:
    """A parameter chosen among ``choices``."""

    choices: tuple = field(default_factory=tuple)

    def suggest(self, trial: optuna.Trial, name: str) -> Any:
        return trial.suggest_categorical(name, list(self.choices))


Distribution = FloatRange | IntRange | Categorical

#: Network sizes by name (the zoo's PPO names): separate policy and value MLPs.
NET_ARCHS: dict[str, dict[str, list[int]]] = {
    "tiny": dict(pi=[64], vf=[64]),
    "small": dict(pi=[64, 64], vf=[64, 64]),
    "medium": dict(pi=[256, 256], vf=[256, 256]),
}
ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU}

# The PPO part: the zoo's ``sample_ppo_params`` names and ranges (so studies compare with the zoo's PPO ones), except
# batch_size (from 32, not 4: CVaR-PPO trains on the ~α of a rollout in the worst episodes, and 4-transition
# minibatches of that subset make the update mostly noise) and the networks (the shipped rows' 256-256 is "medium").
_PPO_SPACE: dict[str, Distribution] = {
    "n_steps_pow": IntRange(5, 12),  # 32 .. 4096 steps per env copy: whole episodes per rollout for the α-tail
    "batch_size_pow": IntRange(5, 10),  # 32 .. 1024
    "one_minus_gamma": FloatRange(1e-4, 0.03, log=True),  # gamma 0.97 .. 0.9999: static CVaR is of the undiscounted return
    "one_minus_gae_lambda": FloatRange(1e-4, 0.1, log=True),
    "learning_rate": FloatRange(1e-5, 2e-3, log=True),  # the shipped rows' 1e-3 inside
    "ent_coef": FloatRange(1e-8, 0.1, log=True),  # the shipped rows' 1e-5 inside
    "clip_range": Categorical((0.1, 0.2, 0.3, 0.4)),
    "n_epochs": Categorical((1, 5, 10, 20)),
    "max_grad_norm": FloatRange(0.3, 2.0),
    "net_arch": Categorical(tuple(NET_ARCHS)),
    "activation_fn": Categorical(("tanh", "relu")),
}

_CVAR_PG_FROM_PPO = (
    "n_steps_pow",
    "batch_size_pow",
    "learning_rate",
    "ent_coef",
    "max_grad_norm",
    "net_arch",
    "activation_fn",
)

#: Default search spaces by RL Zoo algorithm name (Optuna parameter name -> distribution). ``cvar_alpha`` is never
#: sampled: it defines the objective, so it stays the row's. For Return Capping:
#:
#: - ``cap_eta`` (the fraction of the gap to the batch VaR the cap moves per update) log-uniform in [0.01, 1]: the
#:   paper uses 0.2 and 0.6, below 0.01 the cap hardly moves within 1e5..1e6 steps, and 1 is the largest allowed;
#: - ``min_cap``: a choice among the values the row's ``search_space`` gives (numbers, or an estimate
#:   ``"random"`` / ``"conservative"``); by default the row's own ``min_cap`` and ``"random"`` (the uniformly random
#:   policy's estimated CVaR_α, valid for any env: any policy's CVaR_α is a valid minimum cap).
#:
#: CVaR-PG has no critic, discounting or clipping, so it samples the PPO part less those; its minibatches are over
#: the worst-α episodes' transitions (hence also from 32) and its epochs at most 10 (Equation 6 is a plain gradient,
#: re-used epochs only overfit the few tail episodes).
SEARCH_SPACES: dict[str, dict[str, Distribution]] = {
    "cvar_ppo": dict(_PPO_SPACE),
    "capped_ppo": {**_PPO_SPACE, "cap_eta": FloatRange(0.01, 1.0, log=True)},
    "cvar_pg": {name: _PPO_SPACE[name] for name in _CVAR_PG_FROM_PPO} | {"n_epochs": Categorical((1, 5, 10))},
}
SEARCH_SPACES["maskable_cvar_ppo"] = SEARCH_SPACES["cvar_ppo"]
SEARCH_SPACES["maskable_capped_ppo"] = SEARCH_SPACES["capped_ppo"]
SEARCH_SPACES["maskable_cvar_pg"] = SEARCH_SPACES["cvar_pg"]

#: Algorithms that sample ``min_cap`` (not in :data:`SEARCH_SPACES`: its default choices come from the row).
_CAPPED = frozenset({"capped_ppo", "maskable_capped_ppo"})


def _parameter_names(algo: str) -> list[str]:
    return [*SEARCH_SPACES[algo], *(["min_cap"] if algo in _CAPPED else [])]


def _check_min_cap_choice(value: Any) -> Any:
    if isinstance(value, str) and value in MIN_CAP_ESTIMATES:
        return value
    if isinstance(value, str) or isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"search_space min_cap choices must be finite numbers or in {MIN_CAP_ESTIMATES}, got {value!r}")
    return float(value)


def _check_entry(algo: str, name: str, value: Any) -> Distribution:
    default = SEARCH_SPACES[algo].get(name)
    if isinstance(value, Mapping):
        if not isinstance(default, (FloatRange, IntRange)) or set(value) != {"low", "high"}:
            raise ValueError(
                f"search_space {name}: a range {{low: ..., high: ...}} is only accepted for the numeric parameters "
                f"{[key for key, dist in SEARCH_SPACES[algo].items() if not isinstance(dist, Categorical)]}, got {value!r}"
            )
        low, high = value["low"], value["high"]
        kind = int if isinstance(default, IntRange) else float
        numbers = all(isinstance(bound, (int, float)) and not isinstance(bound, bool) for bound in (low, high))
        if not numbers or not low <= high:
            raise ValueError(f"search_space {name} needs numbers low <= high, got {value!r}")
        if kind is int and not (float(low).is_integer() and float(high).is_integer()):
            raise ValueError(f"search_space {name} needs integers low <= high, got {value!r}")
        if isinstance(default, FloatRange) and default.log and low <= 0:
            raise ValueError(f"search_space {name} is sampled log-uniformly, so low must be > 0, got {value!r}")
        return IntRange(int(low), int(high)) if kind is int else FloatRange(float(low), float(high), log=default.log)  # type: ignore[union-attr]
    choices = list(value) if isinstance(value, (list, tuple)) else [value]
    if not choices:
        raise ValueError(f"search_space {name} needs at least one choice, got {value!r}")
    if name == "min_cap":
        choices = [_check_min_cap_choice(choice) for choice in choices]
    for choice in choices:
        if not (choice is None or isinstance(choice, (bool, int, float, str))):
            raise ValueError(f"search_space {name} choices must be numbers or strings, got {choice!r}")
    if name == "net_arch" and set(choices) - set(NET_ARCHS):
        raise ValueError(f"search_space net_arch choices must be among {list(NET_ARCHS)}, got {choices!r}")
    if name == "activation_fn" and set(choices) - set(ACTIVATIONS):
        raise ValueError(f"search_space activation_fn choices must be among {list(ACTIVATIONS)}, got {choices!r}")
    return Categorical(tuple(choices))


def check_search_space(algo: str, search_space: Any) -> dict[str, Distribution]:
    """
    Validate a row's ``search_space``: the parameters whose distributions it replaces.

    Each key is an Optuna parameter name of ``algo``'s sampler (see :data:`SEARCH_SPACES`, plus ``min_cap`` for
    Return Capping). A list (or a single value) is a choice among those values; ``{low: ..., high: ...}`` is a new
    range for a numeric parameter (log-uniform where the default is).

    :param algo: RL Zoo algorithm name, a key of :data:`SEARCH_SPACES`.
    :param search_space: A mapping, or ``None`` for no change.
    :return: The replacement distributions by parameter name.
    :raises ValueError: On an unknown algorithm or parameter name, or a value outside what the parameter accepts.
    """
    if algo not in SEARCH_SPACES:
        raise ValueError(f"no CVaR search space for --algo {algo}; tunable algorithms: {sorted(SEARCH_SPACES)}")
    if search_space is None:
        return {}
    if not isinstance(search_space, Mapping):
        raise ValueError(f"search_space must be a mapping of parameter names to choices or ranges, got {search_space!r}")
    unknown = sorted(set(search_space) - set(_parameter_names(algo)))
    if unknown:
        accepted = _parameter_names(algo)
        raise ValueError(f"search_space for --algo {algo} has unknown parameters {unknown}; accepted: {accepted}")
    return {name: _check_entry(algo, name, value) for name, value in search_space.items()}


# --------------------------------------------------------------------------------------------------------------------
# Samplers and converter (RL Zoo's HYPERPARAMS_SAMPLER / HYPERPARAMS_CONVERTER conventions)


@dataclass
class _Context:
    """What the zoo's objective knows and its sampler signature does not pass: set for the current trial's thread."""

    search_space: dict[str, Distribution]
    row: dict[str, Any]
    deterministic: bool


_local = threading.local()


def _context() -> _Context | None:
    return getattr(_local, "context", None)


def convert_cvar_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """
    Turn sampled (Optuna) parameters into algorithm hyperparameters, as the zoo's ``convert_onpolicy_params`` does:
    ``*_pow`` -> ``2 ** value``, ``one_minus_*`` -> ``1 - value``, ``net_arch`` / ``activation_fn`` names ->
    ``policy_kwargs``. Used by the samplers and by ``--trial-id`` replay.

    A sampled ``min_cap`` also sets ``initial_cap`` to ``None``: the cap starts at the sampled minimum (Algorithm 1),
    whatever ``initial_cap`` the row has (an estimated minimum cap refuses any other start, and a sampled number may
    lie above the row's start).

    :param sampled_params: A trial's parameters (``trial.params``), any subset of the search space's names.
    :return: Keyword arguments for the algorithm's constructor (replacing the row's ``policy_kwargs``).
    """
    hyperparams = dict(sampled_params)
    if "min_cap" in hyperparams:
        hyperparams["initial_cap"] = None
    for name in ("n_steps", "batch_size"):
        if f"{name}_pow" in hyperparams:
            hyperparams[name] = 2 ** int(hyperparams.pop(f"{name}_pow"))
    for name in ("gamma", "gae_lambda"):
        if f"one_minus_{name}" in hyperparams:
            hyperparams[name] = 1.0 - float(hyperparams.pop(f"one_minus_{name}"))
    policy_kwargs: dict[str, Any] = {}
    if "net_arch" in hyperparams:
        policy_kwargs["net_arch"] = NET_ARCHS[hyperparams.pop("net_arch")]
    if "activation_fn" in hyperparams:
        policy_kwargs["activation_fn"] = ACTIVATIONS[hyperparams.pop("activation_fn")]
    if policy_kwargs:
        hyperparams["policy_kwargs"] = policy_kwargs
    return hyperparams


def _sample(algo: str, trial: optuna.Trial) -> dict[str, Any]:
    context = _context()
    overrides = context.search_space if context is not None else {}
    space: dict[str, Distribution] = {**SEARCH_SPACES[algo], **{k: v for k, v in overrides.items() if k != "min_cap"}}
    if algo in _CAPPED:
        if "min_cap" in overrides:
            space["min_cap"] = overrides["min_cap"]
        else:
            row_min_cap = (context.row if context is not None else {}).get("min_cap")
            numeric = isinstance(row_min_cap, (int, float)) and not isinstance(row_min_cap, bool)
            space["min_cap"] = Categorical((float(row_min_cap), "random") if numeric else ("random",))  # type: ignore[arg-type]
    sampled = {name: distribution.suggest(trial, name) for name, distribution in space.items()}
    hyperparams = convert_cvar_params(sampled)
    # Shown in the zoo's report next to the trial's parameters (as the zoo's PPO sampler does).
    for name in ("n_steps", "batch_size", "gamma", "gae_lambda"):
        if name in hyperparams:
            trial.set_user_attr(name, hyperparams[name])
    return hyperparams


def sample_capped_ppo_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    Sampler for Return Capping (``capped_ppo``, ``maskable_capped_ppo``): the PPO part, ``cap_eta`` and ``min_cap``
    (see :data:`SEARCH_SPACES`).

    :param trial: The Optuna trial.
    :param n_actions: Unused (the zoo's sampler signature).
    :param n_envs: Unused.
    :param additional_args: Unused.
    :return: Constructor keyword arguments.
    """
    return _sample("capped_ppo", trial)


def sample_cvar_ppo_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    Sampler for CVaR-PPO (``cvar_ppo``, ``maskable_cvar_ppo``): the PPO part (see :data:`SEARCH_SPACES`).

    :param trial: The Optuna trial.
    :param n_actions: Unused (the zoo's sampler signature).
    :param n_envs: Unused.
    :param additional_args: Unused.
    :return: Constructor keyword arguments.
    """
    return _sample("cvar_ppo", trial)


def sample_cvar_pg_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    Sampler for CVaR-PG (``cvar_pg``, ``maskable_cvar_pg``; see :data:`SEARCH_SPACES`).

    :param trial: The Optuna trial.
    :param n_actions: Unused (the zoo's sampler signature).
    :param n_envs: Unused.
    :param additional_args: Unused.
    :return: Constructor keyword arguments.
    """
    return _sample("cvar_pg", trial)


#: Entries added to ``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER`` (the masked variants share their base's space:
#: masking changes which actions exist, not the hyperparameters).
HYPERPARAMS_SAMPLER: dict[str, Callable[..., dict[str, Any]]] = {
    "capped_ppo": sample_capped_ppo_params,
    "maskable_capped_ppo": sample_capped_ppo_params,
    "cvar_ppo": sample_cvar_ppo_params,
    "maskable_cvar_ppo": sample_cvar_ppo_params,
    "cvar_pg": sample_cvar_pg_params,
    "maskable_cvar_pg": sample_cvar_pg_params,
}
#: Entries added to ``rl_zoo3.hyperparams_opt.HYPERPARAMS_CONVERTER`` (``--trial-id`` replay).
HYPERPARAMS_CONVERTER: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = dict.fromkeys(
    HYPERPARAMS_SAMPLER, convert_cvar_params
)


# --------------------------------------------------------------------------------------------------------------------
# The objective: CVaR of the evaluation episodes


def n_eval_episodes_for(alpha: float, n_eval_episodes: int, min_tail_episodes: int = MIN_TAIL_EPISODES) -> int:
    """
    Episodes per trial evaluation: ``max(n_eval_episodes, ceil(min_tail_episodes / alpha))``.

    :param alpha: CVaR level, in ``(0, 1]``.
    :param n_eval_episodes: The episodes asked for (``--eval-episodes``), a positive integer.
    :param min_tail_episodes: Least number of returns in the α tail, a positive integer.
    :return: The number of episodes.
    :raises ValueError: Naming the parameter outside its range.
    """
    alpha = check_alpha(alpha, "cvar_alpha")
    for name, value in (("n_eval_episodes", n_eval_episodes), ("min_tail_episodes", min_tail_episodes)):
        if isinstance(value, bool) or int(value) != value or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return max(int(n_eval_episodes), math.ceil(round(min_tail_episodes / alpha, 9)))


def _zoo_trial_eval_callback() -> type:
    from rl_zoo3.callbacks import TrialEvalCallback

    return TrialEvalCallback


class CVaRTrialEvalCallback(_zoo_trial_eval_callback()):  # type: ignore[misc]
    """
    RL Zoo's ``TrialEvalCallback`` with the CVaR_α of the evaluation episodes as the trial's objective.

    Every ``eval_freq`` calls it runs :func:`n_eval_episodes_for` episodes (masked policies with the env's masks),
    reports their CVaR_α to the trial (``trial.report(cvar, eval_idx)``), prunes if the pruner says so, and sets
    the trial's user attributes ``cvar``, ``var``, ``mean``, ``n_eval_episodes``, ``cvar_alpha``,
    ``deterministic_eval``, ``eval_timesteps`` and ``worker`` (``host:pid``) to the latest evaluation's.
    ``last_mean_reward`` holds that CVaR, because the zoo's objective returns ``last_mean_reward`` as the trial's
    value (the mean is ``last_mean``). If training ends before any evaluation, one is run then, so every finished
    trial has a value.

    With ``best_model_save_path`` (``--optimization-log-path``), the model with the best CVaR is saved there; with
    ``log_path``, ``evaluations.npz`` holds ``timesteps``, ``results`` (the returns), ``ep_lengths`` and ``cvar``.

    :param eval_env: The evaluation env.
    :param trial: The Optuna trial.
    :param n_eval_episodes: Episodes asked for (raised to ``ceil(min_tail_episodes / α)``).
    :param eval_freq: Evaluate every this many callback calls (``model.num_timesteps / n_envs``).
    :param deterministic: Evaluate the deterministic (mode) policy; ``False`` samples, as in training.
    :param verbose: Verbosity; 1 prints each evaluation.
    :param best_model_save_path: Folder for ``best_model.zip``, or ``None``.
    :param log_path: Folder for ``evaluations.npz``, or ``None``.
    :param alpha: CVaR level; ``None``: the model's ``cvar_alpha``.
    :param min_tail_episodes: Least number of returns in the α tail (positive integer).
    :param episode_step_limit: An evaluation episode that runs this many steps raises (``None``: no limit).
    """

    def __init__(
        self,
        eval_env: Any,
        trial: optuna.Trial,
        n_eval_episodes: int = 5,
        eval_freq: int = 10000,
        deterministic: bool = False,
        verbose: int = 0,
        best_model_save_path: str | None = None,
        log_path: str | None = None,
        alpha: float | None = None,
        min_tail_episodes: int = MIN_TAIL_EPISODES,
        episode_step_limit: int | None = DEFAULT_EPISODE_STEP_LIMIT,
    ) -> None:
        super().__init__(
            eval_env,
            trial,
            n_eval_episodes=n_eval_episodes,
            eval_freq=eval_freq,
            deterministic=deterministic,
            verbose=verbose,
            best_model_save_path=best_model_save_path,
            log_path=log_path,
        )
        self.alpha = None if alpha is None else check_alpha(alpha, "alpha")
        n_eval_episodes_for(0.5, 1, min_tail_episodes)  # validates min_tail_episodes
        self.min_tail_episodes = int(min_tail_episodes)
        self.episode_step_limit = episode_step_limit
        self.last_mean = -np.inf
        self.last_var = -np.inf
        self.best_cvar = -np.inf
        self.evaluations_cvar: list[float] = []

    def _init_callback(self) -> None:
        super()._init_callback()
        if self.alpha is None:
            alpha = getattr(self.model, "cvar_alpha", None)
            if alpha is None:
                name = type(self.model).__name__
                raise ValueError(f"CVaRTrialEvalCallback needs alpha, or a model with cvar_alpha (got a {name})")
            self.alpha = check_alpha(alpha, "cvar_alpha")
        self.n_eval_episodes = n_eval_episodes_for(self.alpha, self.n_eval_episodes, self.min_tail_episodes)

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            return self.evaluate_and_report()
        return True

    def _on_training_end(self) -> None:
        if not self.evaluations_cvar and not self.is_pruned:
            self.evaluate_and_report()

    def evaluate_and_report(self) -> bool:
        """
        Evaluate now, report the CVaR to the trial and set its user attributes.

        :return: ``False`` if the trial is to be pruned (training stops), else ``True``.
        """
        from stable_baselines3.common.vec_env import sync_envs_normalization, unwrap_vec_normalize

        assert self.alpha is not None, "the callback is not initialised"
        if unwrap_vec_normalize(self.eval_env) is not None:
            sync_envs_normalization(self.training_env, self.eval_env)
        what = f"trial {self.trial.number} evaluation at num_timesteps={self.num_timesteps}"
        returns, lengths = evaluate_returns(
            self.model, self.eval_env, self.n_eval_episodes, self.deterministic,
            self.episode_step_limit, what, "CVaRTrialEvalCallback's episode_step_limit",
        )  # fmt: skip
        value, value_at_risk, mean = cvar(returns, self.alpha), var(returns, self.alpha), float(np.mean(returns))
        self.last_mean_reward, self.last_var, self.last_mean = value, value_at_risk, mean
        self.evaluations_cvar.append(value)
        self.evaluations_timesteps.append(self.num_timesteps)
        self.evaluations_results.append(returns.tolist())
        self.evaluations_length.append(lengths.tolist())
        if self.log_path is not None:
            np.savez(
                self.log_path,
                timesteps=self.evaluations_timesteps,
                results=self.evaluations_results,
                ep_lengths=self.evaluations_length,
                cvar=self.evaluations_cvar,
            )
        if value > self.best_cvar:
            self.best_cvar = value
            if self.best_model_save_path is not None:
                self.model.save(os.path.join(self.best_model_save_path, "best_model"))
        attrs = {
            "cvar": value,
            "var": value_at_risk,
            "mean": mean,
            "n_eval_episodes": len(returns),
            "cvar_alpha": self.alpha,
            "deterministic_eval": bool(self.deterministic),
            "eval_timesteps": int(self.num_timesteps),
            "worker": f"{socket.gethostname()}:{os.getpid()}",
        }
        for key, attr in attrs.items():
            self.trial.set_user_attr(key, attr)
        self.logger.record("eval/cvar", value)
        self.logger.record("eval/var", value_at_risk)
        self.logger.record("eval/mean_reward", mean)
        if self.verbose >= 1:
            print(f"Trial {self.trial.number}, num_timesteps={self.num_timesteps}: CVaR_{self.alpha:g}={value:.4g} "
                  f"VaR={value_at_risk:.4g} mean={mean:.4g} ({len(returns)} episodes)")
        self.eval_idx += 1
        self.trial.report(value, self.eval_idx)
        if self.trial.should_prune():
            self.is_pruned = True
            return False
        return True


# --------------------------------------------------------------------------------------------------------------------
# The RL Zoo patch


def _deterministic_from_environment() -> bool:
    return os.environ.get("SB3_CVAR_TUNING_DETERMINISTIC", "").strip().lower() in TRUE_VALUES


def _make_trial_eval_callback(zoo_class: type) -> Callable[..., Any]:
    @functools.wraps(zoo_class, updated=())
    def make(*args: Any, **kwargs: Any) -> Any:
        context = _context()
        if context is None:  # another algorithm's trial: the zoo's own callback
            return zoo_class(*args, **kwargs)
        kwargs["deterministic"] = context.deterministic
        return CVaRTrialEvalCallback(*args, **kwargs)

    make._sb3_cvar_zoo_class = zoo_class  # type: ignore[attr-defined]
    return make


def patch_experiment_manager(module: ModuleType) -> None:
    """
    Make RL Zoo's ``-optimize`` tune this package's algorithms for CVaR (idempotent).

    Adds :data:`HYPERPARAMS_SAMPLER` / :data:`HYPERPARAMS_CONVERTER` to the zoo's dicts (keeping any entry the
    zoo already has); for those algorithms only, the objective's ``TrialEvalCallback`` becomes
    :class:`CVaRTrialEvalCallback` and the row's ``search_space`` key is taken out of the hyperparameters (checked,
    and given to the sampler); ``--trial-id 0`` replays trial 0 (the zoo skips a trial id of 0).

    :param module: ``rl_zoo3.exp_manager``.
    """
    manager = module.ExperimentManager
    if getattr(manager, "_sb3_cvar_tuning_patched", False):
        return
    for name, sampler in HYPERPARAMS_SAMPLER.items():
        module.HYPERPARAMS_SAMPLER.setdefault(name, sampler)
        module.HYPERPARAMS_CONVERTER.setdefault(name, HYPERPARAMS_CONVERTER[name])
    module.TrialEvalCallback = _make_trial_eval_callback(module.TrialEvalCallback)

    preprocess, objective, read_hyperparameters = (
        manager._preprocess_hyperparams,
        manager.objective,
        manager.read_hyperparameters,
    )

    @functools.wraps(preprocess)
    def _preprocess_hyperparams(self: Any, hyperparams: dict[str, Any]) -> Any:
        if self.algo in SEARCH_SPACES:
            self._sb3_cvar_search_space = check_search_space(self.algo, hyperparams.pop("search_space", None))
        return preprocess(self, hyperparams)

    @functools.wraps(objective)
    def _objective(self: Any, trial: optuna.Trial) -> float:
        if self.algo not in SEARCH_SPACES:
            return objective(self, trial)
        _local.context = _Context(
            getattr(self, "_sb3_cvar_search_space", {}), dict(self._hyperparams), _deterministic_from_environment()
        )
        try:
            return objective(self, trial)
        finally:
            _local.context = None

    @functools.wraps(read_hyperparameters)
    def _read_hyperparameters(self: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        hyperparams, saved = read_hyperparameters(self)
        if self.algo in SEARCH_SPACES and self.trial_id == 0 and self.storage and self.study_name:
            print("Loading trial 0 from Optuna study...")
            custom = self.custom_hyperparams or {}
            hyperparams.update({k: v for k, v in self.load_trial(self.storage, self.study_name, 0).items() if k not in custom})
            saved = OrderedDict((key, hyperparams[key]) for key in sorted(hyperparams))
        return hyperparams, saved

    manager._preprocess_hyperparams = _preprocess_hyperparams
    manager.objective = _objective
    manager.read_hyperparameters = _read_hyperparameters
    manager._sb3_cvar_tuning_patched = True
