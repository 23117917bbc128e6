"""Callbacks: evaluation of a policy's return distribution on a separate env (CVaR and VaR at several levels), its
exact return distribution on the envs with a finite model, and the entropy-coefficient schedules of
:mod:`sb3_cvar.entropy_schedules` (re-exported here for RL Zoo rows).

The paper's metric is the CVaR of each training batch's own episodes (``rollout/cvar``). That metric mixes the
policy's improvement with its exploration during the batch; :class:`CVaREvalCallback` gives the cleaner one: the
CVaR of ``n_eval_episodes`` fresh episodes of the current (by default stochastic) policy, on its own env, computed
by the package's one CVaR evaluation (:func:`sb3_cvar.common.evaluation.evaluate_cvar`). On ``CappedBetting-v0``
and ``CappedAutonomousVehicle-v0`` :class:`ExactCVaRCallback` gives it without sampling error: the exact CVaR of
the current policy, from its exact return distribution (:func:`sb3_cvar.exact.return_distribution`).
"""

from __future__ import annotations

import csv
import math
import os
import warnings
from collections.abc import Sequence
from numbers import Real
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import (
    DummyVecEnv,
    SubprocVecEnv,
    VecEnv,
    VecEnvWrapper,
    VecNormalize,
    sync_envs_normalization,
    unwrap_vec_normalize,
)

from sb3_cvar.common.evaluation import default_eval_episodes, evaluate_cvar, evaluate_returns, isolated_rng
from sb3_cvar.common.risk import check_alpha
from sb3_cvar.common.validation import check_integer, check_number
from sb3_cvar.common.wrappers import DEFAULT_EPISODE_STEP_LIMIT, check_episode_step_limit
from sb3_cvar.entropy_schedules import EntropyCoefficientOnCVaR, EntropyCoefficientSchedule
from sb3_cvar.exact.solve import CAPPED_ENV_IDS, finite_model, return_distribution
from sb3_cvar.exact.solve import capped_optimum as solve_capped_optimum

# Re-exported: evaluate_returns from sb3_cvar.common.evaluation, the entropy schedules from sb3_cvar.entropy_schedules.
__all__ = [
    "CVaREvalCallback",
    "EntropyCoefficientOnCVaR",
    "EntropyCoefficientSchedule",
    "ExactCVaRCallback",
    "evaluate_returns",
]

#: File name of the evaluations when ``log_path`` is a folder or is found from the training env's Monitor.
EVALUATIONS_FILE = "cvar_evaluations.npz"
#: File name of :class:`ExactCVaRCallback`'s evaluations when its ``log_path`` is a folder or found likewise.
EXACT_EVALUATIONS_FILE = "exact_cvar.csv"


def training_env_spec(training_env: VecEnv) -> gym.envs.registration.EnvSpec | None:
    """
    The registered spec of the training env's first copy (read with ``training_env.get_attr("spec")``).

    :param training_env: The model's training env.
    :return: The spec, or ``None`` if the env was not made from a registered id.
    """
    try:
        spec = training_env.get_attr("spec", indices=[0])[0]
    except (AttributeError, IndexError, NotImplementedError):
        spec = None
    if spec is None or not getattr(spec, "id", None):
        return None
    return spec


def monitor_folder(training_env: VecEnv) -> str | None:
    """
    The folder of the training env's Monitor files (RL Zoo's run folder).

    :param training_env: The model's training env.
    :return: The folder, or ``None`` if the env's first copy writes no Monitor file, or runs in a subprocess
        (``SubprocVecEnv``: its worker would have to pickle the Monitor's open file, and dies trying).
    """
    inner: VecEnv = training_env
    while isinstance(inner, VecEnvWrapper):
        inner = inner.venv
    if isinstance(inner, SubprocVecEnv):
        return None
    try:
        writer = training_env.get_attr("results_writer", indices=[0])[0]
    except (AttributeError, IndexError, NotImplementedError):
        writer = None
    handler = getattr(writer, "file_handler", None)
    if handler is None:
        return None
    return os.path.dirname(os.path.abspath(handler.name))


def resolve_log_path(log_path: str | None, training_env: VecEnv, file_name: str, owner: str) -> str | None:
    """
    Where a callback saves its evaluations, its folder created: ``log_path`` if it ends with ``file_name``'s
    suffix, else ``file_name`` in the folder ``log_path``; for ``log_path=None``, ``file_name`` beside the training
    env's Monitor files (:func:`monitor_folder`), or nothing (with a warning) if there are none.

    :param log_path: The file or folder given, or ``None``.
    :param training_env: The model's training env.
    :param file_name: The file's name in a folder (``cvar_evaluations.npz``, ``exact_cvar.csv``).
    :param owner: The callback's name, for the warning.
    :return: The file, or ``None`` for none.
    """
    if log_path is None:
        folder = monitor_folder(training_env)
        if folder is None:
            warnings.warn(
                f"{owner}: no log_path and no Monitor file to put it beside (none found in this process); evaluations "
                "are only logged",
                stacklevel=3,
            )
            return None
        log_path = os.path.join(folder, file_name)
    elif not log_path.endswith(os.path.splitext(file_name)[1]):
        log_path = os.path.join(log_path, file_name)
    os.makedirs(os.path.dirname(os.path.abspath(log_path)), exist_ok=True)
    return log_path


class CVaREvalCallback(BaseCallback):
    """
    Every ``eval_freq`` env steps, run ``n_eval_episodes`` episodes on a separate env (by default
    :func:`~sb3_cvar.common.evaluation.default_eval_episodes` of the smallest level) and log the CVaR and VaR of
    their returns at several levels: ``eval/cvar_<α>``, ``eval/var_<α>`` (``α`` as ``str(float(α))``, e.g.
    ``eval/cvar_0.05``, ``eval/cvar_1.0``) and ``eval/mean``, with the package's one estimator
    (:func:`sb3_cvar.cvar`). Each evaluation is also appended as one row to an ``.npz`` file with arrays
    ``timesteps (n_evals,)``, ``returns (n_evals, n_eval_episodes)``, ``ep_lengths (n_evals, n_eval_episodes)``,
    ``alphas (n_alphas,)``, ``cvar (n_evals, n_alphas)``, ``var (n_evals, n_alphas)``, ``mean (n_evals,)``.

    Usable from RL Zoo YAML with keyword arguments only, e.g.::

        callback:
          - sb3_cvar.callbacks.CVaREvalCallback: {eval_freq: 10000, n_eval_episodes: 500}

    With ``eval_env=None`` the eval env is built when training starts, with ``make_vec_env`` from the training
    env's registered id and keyword arguments (read from ``training_env.get_attr("spec")``); wrappers other than
    ``VecNormalize`` are *not* recovered (pass ``eval_env`` yourself if the training env has any). With
    ``log_path=None`` the ``.npz`` goes next to the training env's Monitor files (``cvar_evaluations.npz`` in RL
    Zoo's run folder, beside its ``evaluations.npz``); if there are none, nothing is saved (a warning says so).

    :param eval_env: The eval env: a ``VecEnv``, a ``gym.Env``, an env id, or ``None`` for the training env's id.
    :param eval_freq: Evaluate every this many env steps (``model.num_timesteps``, all env copies counted).
    :param n_eval_episodes: Episodes per evaluation (a positive integer); ``None`` (the default):
        :func:`~sb3_cvar.common.evaluation.default_eval_episodes` of the smallest of ``alphas``, the package's one
        rule ``max(100, ⌈20/α⌉)``: 400 for the default levels (a fixed 100 before the evaluations shared
        one rule; see the changelog).
    :param alphas: CVaR/VaR levels, each in ``(0, 1]`` (a single number is one level).
    :param deterministic: Evaluate the deterministic (mode) policy; the default samples, as static CVaR is a
        property of the stochastic policy that was trained.
    :param n_eval_envs: Env copies when this callback builds the eval env (from an id or ``None``).
    :param env_kwargs: Keyword arguments for the env when it is built from an id (``None``: the training env's
        when ``eval_env=None``, none when it is an id).
    :param log_path: ``.npz`` file, or a folder for ``cvar_evaluations.npz`` in it; ``None``: see above.
    :param final_eval: Also evaluate when training ends (unless the last evaluation was at that very step).
    :param seed: Seed of the eval env (``None``: the model's seed plus 10_000 if it has one, else unseeded).
    :param verbose: 1 prints each evaluation's results.
    :param episode_step_limit: An evaluation episode that runs this many steps without ending raises
        :class:`~sb3_cvar.common.wrappers.EpisodeStepLimitError` (a ``RuntimeError``), instead of the evaluation
        waiting forever on an env whose episodes never end: an integer ``>= 1`` (default 100_000), or ``None`` for
        no limit.
    """

    def __init__(
        self,
        eval_env: VecEnv | gym.Env | str | None = None,
        eval_freq: int = 10_000,
        n_eval_episodes: int | None = None,
        alphas: Sequence[float] | float = (0.05, 0.2, 1.0),
        deterministic: bool = False,
        n_eval_envs: int = 8,
        env_kwargs: dict[str, Any] | None = None,
        log_path: str | os.PathLike | None = None,
        final_eval: bool = True,
        seed: int | None = None,
        verbose: int = 1,
        episode_step_limit: int | None = DEFAULT_EPISODE_STEP_LIMIT,
    ) -> None:
        super().__init__(verbose=verbose)
        if int(eval_freq) != eval_freq or eval_freq < 1:
            raise ValueError(f"eval_freq must be a positive integer, got {eval_freq!r}")
        if n_eval_episodes is not None and (int(n_eval_episodes) != n_eval_episodes or n_eval_episodes < 1):
            raise ValueError(f"n_eval_episodes must be a positive integer or None, got {n_eval_episodes!r}")
        if int(n_eval_envs) != n_eval_envs or n_eval_envs < 1:
            raise ValueError(f"n_eval_envs must be a positive integer, got {n_eval_envs!r}")
        if isinstance(alphas, (int, float, np.integer, np.floating)) and not isinstance(alphas, bool):
            alphas = (float(alphas),)
        levels = cast(Sequence[float], alphas)  # for mypy only: a bool fails len() as before
        if len(levels) == 0:
            raise ValueError("alphas must name at least one CVaR level")
        self.alphas = tuple(check_alpha(alpha, "alphas") for alpha in levels)
        self.eval_freq = int(eval_freq)
        self.n_eval_episodes = default_eval_episodes(min(self.alphas)) if n_eval_episodes is None else int(n_eval_episodes)
        self.deterministic = deterministic
        self.n_eval_envs = int(n_eval_envs)
        self.env_kwargs = env_kwargs
        self.log_path = None if log_path is None else os.fspath(log_path)
        self.final_eval = final_eval
        self.seed = seed
        self.episode_step_limit = check_episode_step_limit(episode_step_limit, "episode_step_limit")
        if isinstance(eval_env, gym.Env):
            eval_env = DummyVecEnv([lambda: eval_env])  # type: ignore[list-item, return-value]
        self.eval_env: VecEnv | str | None = eval_env
        self._next_eval = self.eval_freq
        self._last_eval_timestep = -1
        self.evaluations_timesteps: list[int] = []
        self.evaluations_returns: list[np.ndarray] = []
        self.evaluations_lengths: list[np.ndarray] = []
        self.evaluations_cvar: list[list[float]] = []
        self.evaluations_var: list[list[float]] = []

    @staticmethod
    def key(kind: str, alpha: float) -> str:
        """
        Logger key of one statistic, e.g. ``key("cvar", 0.05) == "eval/cvar_0.05"``.

        :param kind: ``"cvar"`` or ``"var"``.
        :param alpha: The level.
        """
        return f"eval/{kind}_{float(alpha)}"

    def _training_spec(self) -> gym.envs.registration.EnvSpec:
        spec = training_env_spec(self.training_env)
        if spec is None:
            raise ValueError(
                "CVaREvalCallback(eval_env=None) needs a training env made from a registered id (gym.make / make_vec_env) "
                "to build its eval env from; pass eval_env explicitly"
            )
        return spec

    def _build_eval_env(self) -> VecEnv:
        if isinstance(self.eval_env, str):
            env_id, env_kwargs = self.eval_env, self.env_kwargs or {}
        else:
            spec = self._training_spec()
            env_id = spec.id
            env_kwargs = self.env_kwargs if self.env_kwargs is not None else dict(spec.kwargs or {})
            env_kwargs.pop("render_mode", None)
        env: VecEnv = make_vec_env(env_id, n_envs=self.n_eval_envs, env_kwargs=env_kwargs)
        if unwrap_vec_normalize(self.training_env) is not None:
            # Same observation statistics as training (synced before each evaluation), raw rewards.
            env = VecNormalize(env, training=False, norm_reward=False)
        return env

    def _init_callback(self) -> None:
        if not isinstance(self.eval_env, VecEnv):
            with isolated_rng():  # building envs must not move the training run's random streams either
                self.eval_env = self._build_eval_env()
        seed = self.seed if self.seed is not None else (None if self.model.seed is None else self.model.seed + 10_000)
        if seed is not None:
            self.eval_env.seed(seed)
        self.log_path = resolve_log_path(self.log_path, self.training_env, EVALUATIONS_FILE, "CVaREvalCallback")
        # Resume the schedule when learn() continues a model (reset_num_timesteps=False).
        self._next_eval = (self.num_timesteps // self.eval_freq + 1) * self.eval_freq

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next_eval:
            self.evaluate()
            while self._next_eval <= self.num_timesteps:
                self._next_eval += self.eval_freq
        return True

    def _on_training_end(self) -> None:
        if self.final_eval and self._last_eval_timestep != self.num_timesteps:
            self.evaluate()

    def evaluate(self) -> dict[str, float]:
        """
        Evaluate the current policy now: log, print (``verbose >= 1``) and save one row.

        :return: The logged values, by logger key.
        """
        assert isinstance(self.eval_env, VecEnv), "the callback is not initialised (call init_callback(model) first)"
        if unwrap_vec_normalize(self.eval_env) is not None:
            sync_envs_normalization(self.training_env, self.eval_env)
        what = f"CVaREvalCallback at num_timesteps={self.num_timesteps} ({self.n_eval_episodes} episodes)"
        # On its own random streams (num_timesteps): the training run with this callback is the run without it.
        evaluation = evaluate_cvar(
            self.model, self.eval_env, self.n_eval_episodes, self.alphas, self.deterministic,
            self.episode_step_limit, what, "CVaREvalCallback's episode_step_limit", self.num_timesteps,
        )  # fmt: skip
        returns, lengths = evaluation.returns, evaluation.lengths
        values = {"eval/mean": evaluation.mean}
        cvars, vars_ = list(evaluation.cvar), list(evaluation.var)
        for alpha, cvar_value, var_value in zip(self.alphas, cvars, vars_, strict=True):
            values[self.key("cvar", alpha)] = cvar_value
            values[self.key("var", alpha)] = var_value
        self._last_eval_timestep = self.num_timesteps
        self.evaluations_timesteps.append(self.num_timesteps)
        self.evaluations_returns.append(returns)
        self.evaluations_lengths.append(lengths)
        self.evaluations_cvar.append(cvars)
        self.evaluations_var.append(vars_)
        if self.log_path is not None:
            self._save()
        for key, value in values.items():
            self.logger.record(key, value)
        self.logger.record("eval/mean_ep_length", float(np.mean(lengths)))
        if self.verbose >= 1:
            stats = ", ".join(f"CVaR_{alpha:g}={value:.4g}" for alpha, value in zip(self.alphas, cvars, strict=True))
            mean = values["eval/mean"]
            print(f"Eval num_timesteps={self.num_timesteps}: {self.n_eval_episodes} episodes, {stats}, mean={mean:.4g}")
        # Written now (mid-rollout), as SB3's EvalCallback does, so each evaluation has its own row.
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(self.num_timesteps)
        return values

    def _save(self) -> None:
        assert self.log_path is not None
        np.savez(
            self.log_path,
            timesteps=np.array(self.evaluations_timesteps, dtype=np.int64),
            returns=np.array(self.evaluations_returns, dtype=np.float64),
            ep_lengths=np.array(self.evaluations_lengths, dtype=np.int64),
            alphas=np.array(self.alphas, dtype=np.float64),
            cvar=np.array(self.evaluations_cvar, dtype=np.float64),
            var=np.array(self.evaluations_var, dtype=np.float64),
            mean=np.array([returns.mean() for returns in self.evaluations_returns], dtype=np.float64),
        )


#: Columns of :class:`ExactCVaRCallback`'s CSV file (then ``capped_optimum`` with ``capped_optimum=True``).
EXACT_COLUMNS: tuple[str, ...] = ("timesteps", "cap", "cvar", "cvar_greedy", "mean", "var", "capped_objective")


def _check_flag(value: Any, name: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


class ExactCVaRCallback(BaseCallback):
    """
    At every ``every``-th rollout end, the exact return distribution of the current policy on the training env's
    finite model (``CappedBetting-v0``, ``CappedAutonomousVehicle-v0``), by enumerating its outcome tree
    (:func:`sb3_cvar.exact.return_distribution`): no episodes, no sampling error. Logged in the logger row of that
    rollout (beside its ``rollout/cvar`` and ``rollout/cap``):

    - ``exact/cvar``: the exact CVaR_α of the stochastic policy, the one that collected the rollout (the update that
      follows it has not run yet); α is the model's ``cvar_alpha`` unless ``alpha`` is given;
    - ``exact/cvar_greedy``: the same for the deterministic (mode) policy (``greedy=True``, the default);
    - ``exact/mean`` and ``exact/var`` (VaR_α, the lower α-quantile) of the stochastic policy;
    - for a capped model (a finite ``cap`` attribute, as ``CappedPPO``'s): ``exact/capped_objective``, E[min(R, C)]
      of the stochastic policy at the cap C that this rollout's rewards were capped at (``rollout/cap``), the
      objective the following update ascends; with ``capped_optimum=True`` also ``exact/capped_optimum``, its
      maximum over all policies at that cap (:func:`sb3_cvar.exact.capped_optimum`'s ``capped_value``: a backward
      induction, run once per distinct cap).

    Each evaluation is also one row of a CSV file, with the columns of ``EXACT_COLUMNS``: ``timesteps`` (the
    model's ``num_timesteps`` at the rollout's end), ``cap``, ``cvar``, ``cvar_greedy``, ``mean``, ``var``,
    ``capped_objective`` (then ``capped_optimum`` with ``capped_optimum=True``); a value that does not apply is
    ``nan`` (``cap`` and ``capped_objective`` of an uncapped model, ``cvar_greedy`` with ``greedy=False``). The
    policy left by the last update of ``learn()`` collects no rollout, so it is not evaluated here;
    ``return_distribution(env_id, model)`` after training gives it.

    The env id and keyword arguments are read from the training env (``training_env.get_attr("spec")``, as
    :class:`CVaREvalCallback` does) unless ``env_id`` is given. The finite model produces the env's own
    observations, so a training env whose wrappers change them (``VecNormalize`` normalising observations, frame
    stacking) is refused when training starts, as is an env with no finite model. Training is the same with and
    without this callback: the enumeration draws no random numbers (and runs inside
    :func:`~sb3_cvar.common.evaluation.isolated_rng` regardless).

    Cost: the stochastic policy's outcome tree holds every (state, return) node that a policy with positive action
    probabilities reaches, so it is about the same size whatever the policy. Measured on CappedBetting-v0 with the
    shipped ``net_arch=dict(pi=[256, 256], vf=[256, 256])``, one torch thread, on a 2-core machine with both cores
    busy: 0.23-0.47 s of CPU per evaluation (median 0.35 s, stochastic and greedy together; the greedy tree is
    tiny), about 2% of one update of the shipped row (20,000 env steps, ~17 s of CPU), hence ``every=1``;
    ``capped_optimum=True`` adds ~0.8 s at each new cap. Measured likewise on CappedAutonomousVehicle-v0: ~8.6 s of
    CPU per evaluation (a larger tree), the cost of ~16 updates of its shipped row (1,000 env steps, ~0.55 s of CPU
    each); there ``every=100`` adds ~16%.

    Usable from RL Zoo YAML with keyword arguments only, e.g.::

        callback:
          - sb3_cvar.callbacks.ExactCVaRCallback: {every: 5}

    :param every: Evaluate at every this-many-th rollout end (an integer >= 1; rollouts counted from this
        callback's first one).
    :param alpha: The CVaR and VaR level, in ``(0, 1]``; ``None``: the model's ``cvar_alpha``.
    :param greedy: Also evaluate the deterministic (mode) policy (``exact/cvar_greedy``).
    :param capped_optimum: Also log ``exact/capped_optimum`` (capped models only).
    :param log_path: The ``.csv`` file, or a folder for ``exact_cvar.csv`` in it; ``None``: ``exact_cvar.csv``
        beside the training env's Monitor files (RL Zoo's run folder, beside its ``evaluations.npz``), or no file
        (a warning says so) if there are none.
    :param env_id: The registered env whose finite model is enumerated; ``None``: the training env's id.
    :param env_kwargs: Its keyword arguments; ``None``: the training env's when ``env_id`` is ``None``, else none.
    :param verbose: 1 prints each evaluation.
    """

    def __init__(
        self,
        every: int = 1,
        alpha: float | None = None,
        greedy: bool = True,
        capped_optimum: bool = False,
        log_path: str | os.PathLike | None = None,
        env_id: str | None = None,
        env_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose=verbose)
        self.every = cast(int, check_integer(every, "every", 1))
        self.alpha_arg = None if alpha is None else check_number(alpha, "alpha", 0.0, 1.0, open_low=True, strings=False)
        self.greedy = _check_flag(greedy, "greedy")
        self.capped_optimum = _check_flag(capped_optimum, "capped_optimum")
        if log_path is not None and not isinstance(log_path, (str, os.PathLike)):
            raise ValueError(f"log_path must be a file or folder path, or None, got {log_path!r}")
        self.log_path = None if log_path is None else os.fspath(log_path)
        if env_id is not None and not isinstance(env_id, str):
            raise ValueError(f"env_id must be a registered env id (a string) or None, got {env_id!r}")
        if env_kwargs is not None and not isinstance(env_kwargs, dict):
            raise ValueError(f"env_kwargs must be a dict of the env's keyword arguments or None, got {env_kwargs!r}")
        self.env_id = env_id
        self.env_kwargs: dict[str, Any] = dict(env_kwargs or {})
        #: The CVaR level in use (``alpha``, or the model's ``cvar_alpha`` once training starts).
        self.alpha = self.alpha_arg
        self.columns = EXACT_COLUMNS + (("capped_optimum",) if self.capped_optimum else ())
        #: One dict per evaluation, by CSV column.
        self.evaluations: list[dict[str, float]] = []
        self._n_rollouts = 0
        self._csv_started = False
        self._capped_optima: dict[float, float] = {}
        self._observation_space: spaces.Space | None = None
        if env_id is not None:
            self._check_env()  # an env given here is checked here, not when training starts

    def _check_env(self) -> None:
        """Make the env (on its own random streams) and refuse one without a finite model."""
        assert self.env_id is not None
        with isolated_rng():
            try:
                model, env = finite_model(self.env_id, self.env_kwargs)
            except gym.error.Error as error:
                raise ValueError(f"ExactCVaRCallback: cannot make the env {self.env_id!r}: {error}") from error
            env.close()
        if model is None:
            raise ValueError(
                f"ExactCVaRCallback: {self.env_id} has no finite model, so its exact return distribution cannot be "
                f"computed; supported: {', '.join(CAPPED_ENV_IDS)}"
            )
        self._observation_space = env.observation_space

    def _init_callback(self) -> None:
        if self._observation_space is None:
            spec = training_env_spec(self.training_env)
            if spec is None:
                raise ValueError(
                    "ExactCVaRCallback needs a training env made from a registered id (gym.make / make_vec_env) to "
                    f"know which finite model to enumerate, or env_id= (supported: {', '.join(CAPPED_ENV_IDS)})"
                )
            self.env_id = spec.id
            self.env_kwargs = dict(spec.kwargs or {})
            self.env_kwargs.pop("render_mode", None)
            registered = gym.spec(spec.id).max_episode_steps if spec.id in gym.registry else None
            if spec.max_episode_steps != registered:  # a time limit given to gym.make: the model checks it
                self.env_kwargs["max_episode_steps"] = spec.max_episode_steps
            self._check_env()
        assert self._observation_space is not None
        model_space, space = self.model.observation_space, self._observation_space
        if type(model_space) is not type(space) or model_space.shape != space.shape:
            raise ValueError(
                f"ExactCVaRCallback: the model's observation space {model_space} is not {self.env_id}'s own {space}; "
                "the finite model produces the env's own observations, so wrappers that change them are not supported"
            )
        vec_normalize = unwrap_vec_normalize(self.training_env)
        if vec_normalize is not None and vec_normalize.norm_obs:
            raise ValueError(
                "ExactCVaRCallback: the training env's VecNormalize normalises observations, but the finite model "
                f"produces {self.env_id}'s raw observations; use VecNormalize(..., norm_obs=False) or no VecNormalize"
            )
        if self.alpha_arg is None:
            cvar_alpha = getattr(self.model, "cvar_alpha", None)
            if cvar_alpha is None:
                raise ValueError(
                    f"ExactCVaRCallback: {type(self.model).__name__} has no cvar_alpha; pass alpha (a number in (0, 1])"
                )
            self.alpha = check_number(cvar_alpha, "the model's cvar_alpha", 0.0, 1.0, open_low=True)
        self.log_path = resolve_log_path(self.log_path, self.training_env, EXACT_EVALUATIONS_FILE, "ExactCVaRCallback")

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self._n_rollouts += 1
        if self._n_rollouts % self.every == 0:
            self.evaluate()

    def current_cap(self) -> float | None:
        """
        :return: The model's cap ``C`` if it has a finite one (a capped model), else ``None``.
        """
        cap = getattr(self.model, "cap", None)
        if isinstance(cap, Real) and not isinstance(cap, bool) and math.isfinite(cap):
            return float(cap)
        return None

    def evaluate(self) -> dict[str, float]:
        """
        Evaluate the current policy now: log, print (``verbose >= 1``) and save one row.

        :return: The logged values, by logger key.
        """
        assert self.env_id is not None and self.alpha is not None, (
            "the callback is not initialised (call init_callback(model) first)"
        )
        alpha, cap = self.alpha, self.current_cap()
        with isolated_rng():  # the enumeration draws no random numbers; whatever it calls, training's streams stay
            returns = return_distribution(self.env_id, self.model, False, **self.env_kwargs)
            greedy = return_distribution(self.env_id, self.model, True, **self.env_kwargs) if self.greedy else None
            optimum = None
            if self.capped_optimum and cap is not None:
                if cap not in self._capped_optima:
                    self._capped_optima[cap] = solve_capped_optimum(self.env_id, cap, **self.env_kwargs).capped_value
                optimum = self._capped_optima[cap]
        values = {"exact/cvar": returns.cvar(alpha), "exact/mean": returns.mean, "exact/var": returns.var(alpha)}
        if greedy is not None:
            values["exact/cvar_greedy"] = greedy.cvar(alpha)
        if cap is not None:
            values["exact/capped_objective"] = returns.capped_mean(cap)
        if optimum is not None:
            values["exact/capped_optimum"] = optimum
        for key, value in values.items():
            self.logger.record(key, value)
        nan = float("nan")
        row = {column: values.get(f"exact/{column}", nan) for column in self.columns}
        row["timesteps"], row["cap"] = self.num_timesteps, nan if cap is None else cap
        self.evaluations.append(row)
        if self.log_path is not None:
            self._append_row(row)
        if self.verbose >= 1:
            stats = [f"CVaR_{alpha:g}={values['exact/cvar']:.4g}"]
            if greedy is not None:
                stats.append(f"greedy CVaR_{alpha:g}={values['exact/cvar_greedy']:.4g}")
            stats += [f"VaR_{alpha:g}={values['exact/var']:.4g}", f"mean={values['exact/mean']:.4g}"]
            if cap is not None:
                stats.append(f"E[min(R, {cap:.4g})]={values['exact/capped_objective']:.4g}")
            if optimum is not None:
                stats.append(f"(optimum {optimum:.4g})")
            print(f"Exact num_timesteps={self.num_timesteps}: {', '.join(stats)}")
        return values

    def _append_row(self, row: dict[str, float]) -> None:
        assert self.log_path is not None
        with open(self.log_path, "a" if self._csv_started else "w", newline="") as file:
            writer = csv.writer(file)
            if not self._csv_started:
                writer.writerow(self.columns)
            writer.writerow([row[column] for column in self.columns])
        self._csv_started = True
