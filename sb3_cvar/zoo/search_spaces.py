"""The search spaces and samplers of RL Zoo's ``-optimize`` for this package's algorithms (:mod:`sb3_cvar.zoo.tuning`).

:data:`SEARCH_SPACES` are the default distributions by RL Zoo algorithm name; a YAML row (or ``-params``) narrows or
changes them with a ``search_space`` key (:func:`check_search_space`), e.g.
``search_space: {min_cap: [0.0, 16.0, "random"], n_steps_pow: [6, 7]}``. The samplers (:data:`HYPERPARAMS_SAMPLER`)
and the converter for ``--trial-id`` replay (:data:`HYPERPARAMS_CONVERTER`, :func:`convert_cvar_params`) follow the
zoo's ``HYPERPARAMS_SAMPLER`` / ``HYPERPARAMS_CONVERTER`` conventions; :func:`sb3_cvar.zoo.tuning.patch_experiment_manager`
adds them to the zoo's dicts and sets, for the current trial's thread, the row's ``search_space`` and ``min_cap`` that
the samplers read (:class:`_Context`: the zoo's sampler signature does not pass them).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import optuna
from torch import nn

from sb3_cvar.common.capping import MIN_CAP_ESTIMATES

__all__ = [
    "ACTIVATIONS",
    "HYPERPARAMS_CONVERTER",
    "HYPERPARAMS_SAMPLER",
    "NET_ARCHS",
    "SEARCH_SPACES",
    "Categorical",
    "Distribution",
    "FloatRange",
    "IntRange",
    "check_search_space",
    "convert_cvar_params",
    "sample_capped_ppo_params",
    "sample_cvar_pg_params",
    "sample_cvar_ppo_params",
]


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
