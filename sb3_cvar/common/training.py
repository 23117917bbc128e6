"""How the PPO-based algorithms train: options beside SB3's PPO defaults, shared by CappedPPO and CVaRPPO.

The paper's reference implementation (Mead et al., 2025; its own PPO on TorchRL) trains differently from SB3's
``PPO`` in several ways (``shared/specs/algorithms.md``, "How the paper's reference implementation trains"). Each
difference is one option here, so that a study can switch them on one at a time:

- ``reward_scale``: the rewards PPO learns from are multiplied by it (the reference code divides by 256). Caps, VaR,
  CVaR, the Monitor files and ``rollout/ep_rew_mean`` stay in the env's raw units; only the critic and advantages
  see scaled rewards.
- ``advantage_normalization``: ``"minibatch"`` (SB3: follows ``normalize_advantage``, per minibatch), ``"rollout"``
  (standardised once over every transition of the rollout, before any CVaR-PPO selection, as TorchRL's
  ``GAE(average_gae=True)``), or ``"none"``.
- ``advantage_std_floor`` (raw return units, default 0): standardised advantages are divided by
  ``max(std, floor · reward_scale)`` instead of ``std + 1e-8``. Return Capping needs it: at its optimum every
  capped return equals the cap, the advantages are only the critic's noise, and standardising rescales that noise
  to unit size, so that the policy takes full-size random steps and can leave the optimum (seen on the discrete
  Guarded Maze: runs at the optimal route for 50k steps, then a sudden collapse). With a floor, advantages smaller
  than the floor are not blown up.
- ``recompute_advantages``: GAE recomputed with the current critic at the start of every epoch after the first.
  Timeout bootstraps already added to the rewards at collection are kept (this package's envs terminate at their
  horizons, so they have none).
- ``value_loss``: ``"mse"`` (SB3) or ``"huber"`` (smooth-L1, δ = 1 in the learning units, i.e. after
  ``reward_scale``). The coefficient stays SB3's ``vf_coef``, value clipping SB3's ``clip_range_vf``.
- ``minibatch_sampling``: ``"permutation"`` (SB3: every transition once per epoch) or ``"replacement"`` (the
  same number of minibatches per epoch, each drawn uniformly with replacement).

One option changes how much is collected rather than how it is learned from:

- ``n_steps_schedule`` (default ``None``: SB3's fixed ``n_steps``): ``{env steps: n_steps}``; each rollout that starts
  at or after an entry's env steps (``num_timesteps``) collects that entry's ``n_steps`` per env copy (the latest
  entry reached wins; before the first, the constructor's ``n_steps``). The rollout buffer is rebuilt when the size
  changes. Small rollouts early give many updates while the policy is far from good; large ones later give each
  update more episodes, so a smaller share of it is the outcomes' noise. Not in the paper.

And one changes a PPO coefficient over training:

- ``ent_coef_schedule`` (default ``None``: SB3's fixed ``ent_coef``): ``{env steps: ent_coef}``; each update that
  starts at or after an entry's env steps (``num_timesteps``, the rollout just collected included) uses that entry's
  entropy coefficient (the latest entry reached wins; before the first, the constructor's ``ent_coef``). A negative
  coefficient penalises entropy: it sharpens a policy whose most likely actions are already the right ones, which
  a small, noisy advantage signal does only slowly. ``train/ent_coef`` logs the value used. Not in the paper.
- ``ent_coef_cvar_schedule`` (default ``None``): ``{batch CVaR level: ent_coef}``, keyed on how far the policy has
  come rather than on env steps. An update whose rollout's batch CVaR_α (``rollout/cvar``: the uncapped returns of
  the episodes that finished in it) is at or above a level *reaches* that level; from then on every update uses the
  entry of the highest level reached so far, whatever later batches do (``ent_coef_cvar_level`` holds it, saved with
  the model; a ``learn()`` that resets ``num_timesteps`` clears it). Before any level is reached the coefficient is
  ``ent_coef_schedule``'s (or the constructor's ``ent_coef``). Its use: sharpen a policy only once it is on a good
  route, per run, where a step schedule sharpens every run at the same step, and so locks a run that is still on a
  bad route at that step onto it (the continuous Guarded Maze's late leavers). Not in the paper.
- ``ent_coef_cvar_start`` (default 0, env steps): the levels' coefficients apply only to updates at or after it (a
  level reached earlier counts from then on). Combined, a run is sharpened once it is both good and late enough:
  a policy sharpened early has longer to drift, near-deterministic, into a collapse.

The two remaining differences are SB3 arguments already: PyTorch's default initialisation is
``policy_kwargs=dict(ortho_init=False)``, a linear learning-rate decay is RL Zoo's ``learning_rate: lin_1e-3``.

With every option at its default, training is SB3's own ``PPO.train()`` (or sb3-contrib's ``MaskablePPO.train()``),
unchanged. Otherwise :meth:`TrainingOptionsMixin.train` runs the PPO update of Schulman et al. (2017) written here,
which with default options computes exactly what SB3's does (a test checks it, parameter for parameter).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.utils import explained_variance
from torch.nn import functional as F

from sb3_cvar.common.buffers import flatten_rollout

__all__ = [
    "ADVANTAGE_NORMALIZATIONS",
    "MINIBATCH_SAMPLINGS",
    "TRAINING_OPTION_DEFAULTS",
    "VALUE_LOSSES",
    "TrainingOptionsMixin",
    "check_ent_coef_cvar_schedule",
    "check_ent_coef_cvar_start",
    "check_ent_coef_schedule",
    "check_n_steps_schedule",
    "check_training_options",
    "generalized_advantages",
    "reached_cvar_level",
    "scheduled_n_steps",
    "scheduled_value",
]

ADVANTAGE_NORMALIZATIONS = ("minibatch", "rollout", "none")
VALUE_LOSSES = ("mse", "huber")
MINIBATCH_SAMPLINGS = ("permutation", "replacement")

#: The options and their defaults (SB3's behaviour).
TRAINING_OPTION_DEFAULTS: dict[str, Any] = {
    "reward_scale": 1.0,
    "advantage_normalization": "minibatch",
    "advantage_std_floor": 0.0,
    "recompute_advantages": False,
    "value_loss": "mse",
    "minibatch_sampling": "permutation",
}


def _choice(value: Any, name: str, accepted: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in accepted:
        raise ValueError(f"{name} must be one of {accepted}, got {value!r}")
    return value


def check_training_options(
    reward_scale: Any,
    advantage_normalization: Any,
    advantage_std_floor: Any,
    recompute_advantages: Any,
    value_loss: Any,
    minibatch_sampling: Any,
) -> dict[str, Any]:
    """
    Validate the training options (see the module docstring).

    :param reward_scale: Positive finite factor on the rewards PPO learns from.
    :param advantage_normalization: One of ``ADVANTAGE_NORMALIZATIONS``.
    :param advantage_std_floor: Non-negative finite floor on the advantages' standard deviation (raw return units).
    :param recompute_advantages: A bool.
    :param value_loss: One of ``VALUE_LOSSES``.
    :param minibatch_sampling: One of ``MINIBATCH_SAMPLINGS``.
    :return: The options by name, ``reward_scale`` as a float.
    :raises ValueError: Naming the offending parameter and its accepted values.
    """
    try:
        scale = float(reward_scale)
    except (TypeError, ValueError):
        raise ValueError(f"reward_scale must be a positive finite number, got {reward_scale!r}") from None
    if isinstance(reward_scale, bool) or not math.isfinite(scale) or scale <= 0.0:
        raise ValueError(f"reward_scale must be a positive finite number, got {reward_scale!r}")
    try:
        floor = float(advantage_std_floor)
    except (TypeError, ValueError):
        raise ValueError(f"advantage_std_floor must be a non-negative finite number, got {advantage_std_floor!r}") from None
    if isinstance(advantage_std_floor, bool) or not math.isfinite(floor) or floor < 0.0:
        raise ValueError(f"advantage_std_floor must be a non-negative finite number, got {advantage_std_floor!r}")
    if not isinstance(recompute_advantages, (bool, np.bool_)):
        raise ValueError(f"recompute_advantages must be True or False, got {recompute_advantages!r}")
    return {
        "reward_scale": scale,
        "advantage_normalization": _choice(advantage_normalization, "advantage_normalization", ADVANTAGE_NORMALIZATIONS),
        "advantage_std_floor": floor,
        "recompute_advantages": bool(recompute_advantages),
        "value_loss": _choice(value_loss, "value_loss", VALUE_LOSSES),
        "minibatch_sampling": _choice(minibatch_sampling, "minibatch_sampling", MINIBATCH_SAMPLINGS),
    }


def check_n_steps_schedule(value: Any) -> dict[int, int] | None:
    """
    Validate ``n_steps_schedule`` (see the module docstring).

    :param value: ``None``, or a non-empty mapping from env steps (whole numbers ``>= 0``, or their decimal strings
        as JSON gives them back after ``save()``) to ``n_steps`` (whole numbers ``>= 1``); whole floats such as YAML's
        ``5e5`` are accepted.
    :return: ``None``, or the schedule as ``int -> int`` sorted by env steps.
    :raises ValueError: Naming the parameter and its accepted values.
    """

    def n_steps(entry: Any) -> int | None:
        whole = _whole(entry)
        return whole if whole is not None and whole >= 1 else None

    return _check_step_schedule(value, "n_steps_schedule", "n_steps (int >= 1)", n_steps)


def check_ent_coef_schedule(value: Any) -> dict[int, float] | None:
    """
    Validate ``ent_coef_schedule`` (see the module docstring).

    :param value: ``None``, or a non-empty mapping from env steps (whole numbers ``>= 0``, or their decimal strings
        as JSON gives them back after ``save()``) to entropy coefficients (finite numbers; negative ones penalise
        entropy).
    :return: ``None``, or the schedule as ``int -> float`` sorted by env steps.
    :raises ValueError: Naming the parameter and its accepted values.
    """

    return _check_step_schedule(value, "ent_coef_schedule", "ent_coef (finite float)", _finite)


def check_ent_coef_cvar_schedule(value: Any) -> dict[float, float] | None:
    """
    Validate ``ent_coef_cvar_schedule`` (see the module docstring).

    :param value: ``None``, or a non-empty mapping from batch CVaR levels (finite numbers in the env's raw return
        units, or their decimal strings as JSON gives them back after ``save()``) to entropy coefficients (finite
        numbers; negative ones penalise entropy).
    :return: ``None``, or the schedule as ``float -> float`` sorted by level.
    :raises ValueError: Naming the parameter and its accepted values.
    """
    return _check_schedule(
        value, "ent_coef_cvar_schedule", "batch CVaR level (finite float)", _cvar_level, "ent_coef (finite float)", _finite
    )


def check_ent_coef_cvar_start(value: Any) -> int:
    """
    Validate ``ent_coef_cvar_start`` (see the module docstring).

    :param value: Env steps, a whole number ``>= 0`` (whole floats such as YAML's ``7e5`` are accepted).
    :return: It as an int.
    :raises ValueError: Naming the parameter and its accepted values.
    """
    whole = _whole(value)
    if whole is None or whole < 0:
        raise ValueError(f"ent_coef_cvar_start must be a whole number of env steps >= 0, got {value!r}")
    return whole


def reached_cvar_level(schedule: Mapping[float, Any], reached: float | None, batch_cvar: float) -> float | None:
    """
    :param schedule: A checked ``ent_coef_cvar_schedule``.
    :param reached: The highest level reached before this update, or ``None``.
    :param batch_cvar: This update's batch CVaR (NaN when no episode finished: it reaches nothing).
    :return: The highest level reached so far, this update included, or ``None``.
    """
    levels = [level for level in schedule if batch_cvar >= level]
    if reached is not None:
        levels.append(reached)
    return max(levels) if levels else None


def _check_step_schedule(value: Any, name: str, what: str, convert: Any) -> dict[int, Any] | None:
    """
    :param value: The schedule as given: ``None`` or a mapping from env steps to values.
    :param name: The parameter's name, for the error.
    :param what: The accepted values, for the error.
    :param convert: Maps one value to its checked form, or to ``None`` if it is not accepted.
    :return: ``None``, or the checked schedule sorted by env steps (string keys of whole numbers, as JSON gives
        them back after ``save()``, are accepted).
    """
    return _check_schedule(value, name, "env steps (int >= 0)", _env_steps, what, convert)


def _env_steps(key: Any) -> int | None:
    """:return: A schedule key as env steps (an int ``>= 0``; JSON's decimal strings accepted), else ``None``."""
    steps = int(key) if isinstance(key, str) and key.isdigit() else _whole(key)
    return steps if steps is not None and steps >= 0 else None


def _cvar_level(key: Any) -> float | None:
    """:return: A schedule key as a batch CVaR level (a finite float; JSON's decimal strings accepted), else ``None``."""
    if isinstance(key, str):
        try:
            return _finite(float(key))
        except ValueError:
            return None
    return _finite(key)


def _check_schedule(value: Any, name: str, key_what: str, convert_key: Any, what: str, convert: Any) -> dict[Any, Any] | None:
    """
    The mapping walk shared by the schedule options.

    :param value: The schedule as given: ``None`` or a mapping.
    :param name: The parameter's name, for the error.
    :param key_what: The accepted keys, for the error.
    :param convert_key: Maps one key to its checked form, or to ``None`` if it is not accepted.
    :param what: The accepted values, for the error.
    :param convert: Maps one value to its checked form, or to ``None`` if it is not accepted.
    :return: ``None``, or the checked schedule sorted by key.
    :raises ValueError: Naming the parameter and its accepted keys and values.
    """
    if value is None:
        return None
    expected = f"None or a non-empty mapping {{{key_what}: {what}}}"
    if not isinstance(value, Mapping) or not value:
        raise ValueError(f"{name} must be {expected}, got {value!r}")
    schedule = {}
    for key, entry in value.items():
        checked_key, checked = convert_key(key), convert(entry)
        if checked_key is None or checked is None:
            raise ValueError(f"{name} must be {expected}, got the entry {key!r}: {entry!r}")
        schedule[checked_key] = checked
    return dict(sorted(schedule.items()))


def _finite(value: Any) -> float | None:
    """:return: ``value`` as a float if it is a finite number (not a bool), else ``None``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        return None
    return float(value) if math.isfinite(value) else None


def _whole(value: Any) -> int | None:
    """:return: ``value`` as an int if it is a whole number (not a bool), else ``None``."""
    number = _finite(value)
    return int(number) if number is not None and number == int(number) else None


def scheduled_n_steps(schedule: dict[int, int] | None, initial: int, num_timesteps: int) -> int:
    """
    :param schedule: A checked ``n_steps_schedule`` (sorted), or ``None``.
    :param initial: The constructor's ``n_steps``, used before the schedule's first entry.
    :param num_timesteps: Env steps taken before the rollout.
    :return: The rollout's ``n_steps``: the latest entry at or before ``num_timesteps``.
    """
    return scheduled_value(schedule, initial, num_timesteps)


def scheduled_value(schedule: Mapping[int, Any] | None, initial: Any, num_timesteps: int) -> Any:
    """
    :param schedule: A checked step schedule (sorted by env steps), or ``None``.
    :param initial: The value before the schedule's first entry.
    :param num_timesteps: Env steps taken so far.
    :return: The latest entry's value at or before ``num_timesteps``, else ``initial``.
    """
    value = initial
    for start, entry in (schedule or {}).items():
        if num_timesteps >= start:
            value = entry
    return value


def generalized_advantages(
    rewards: np.ndarray,
    values: np.ndarray,
    episode_starts: np.ndarray,
    last_values: np.ndarray,
    dones: np.ndarray,
    gamma: float,
    gae_lambda: float,
) -> tuple[np.ndarray, np.ndarray]:
    """
    GAE(γ, λ) (Schulman et al., 2016, Equation 16) over a rollout of shape ``(n_steps, n_envs)``.

    ``A_t = δ_t + γλ (1 - d_{t+1}) A_{t+1}`` with ``δ_t = r_t + γ (1 - d_{t+1}) V(s_{t+1}) - V(s_t)``, where
    ``d_{t+1}`` is whether step ``t`` ended its episode (the next step's ``episode_start``, or ``dones`` at the end).

    :param rewards: Rewards ``r_t``.
    :param values: Critic values ``V(s_t)``.
    :param episode_starts: Whether ``s_t`` began an episode.
    :param last_values: ``V`` of the observation after the rollout, shape ``(n_envs,)``.
    :param dones: Whether the rollout's last step ended an episode, shape ``(n_envs,)``.
    :param gamma: Discount.
    :param gae_lambda: GAE λ.
    :return: ``(advantages, returns)`` with ``returns = advantages + values`` (the critic's TD(λ) target).
    """
    n_steps = rewards.shape[0]
    advantages = np.zeros_like(rewards, dtype=np.float32)
    next_nonterminal = 1.0 - np.asarray(dones, dtype=np.float32)
    next_values = np.asarray(last_values, dtype=np.float32)
    running = np.zeros(rewards.shape[1:], dtype=np.float32)
    for step in reversed(range(n_steps)):
        delta = rewards[step] + gamma * next_values * next_nonterminal - values[step]
        running = delta + gamma * gae_lambda * next_nonterminal * running
        advantages[step] = running
        next_nonterminal = 1.0 - episode_starts[step].astype(np.float32)
        next_values = values[step]
    return advantages, advantages + values


class TrainingOptionsMixin:
    """
    The training options of the module docstring, for an SB3 ``PPO`` or sb3-contrib ``MaskablePPO`` subclass (in the
    bases before the SB3 class). Its constructor takes the options as keywords and passes the rest on.
    """

    # Provided by the SB3 algorithm this is mixed into.
    policy: Any
    rollout_buffer: Any
    action_space: spaces.Space
    logger: Any
    n_epochs: int
    batch_size: int
    gamma: float
    gae_lambda: float
    ent_coef: float
    vf_coef: float
    max_grad_norm: float
    target_kl: float | None
    normalize_advantage: bool
    clip_range: Any
    clip_range_vf: Any
    verbose: int
    _current_progress_remaining: float
    _n_updates: int
    _last_obs: Any
    _last_episode_starts: Any
    n_steps: int
    n_envs: int
    num_timesteps: int
    observation_space: spaces.Space
    device: Any
    rollout_buffer_class: Any
    rollout_buffer_kwargs: dict[str, Any]

    def __init__(
        self,
        *args: Any,
        reward_scale: float = 1.0,
        advantage_normalization: str = "minibatch",
        advantage_std_floor: float = 0.0,
        recompute_advantages: bool = False,
        value_loss: str = "mse",
        minibatch_sampling: str = "permutation",
        n_steps_schedule: dict[int, int] | None = None,
        ent_coef_schedule: dict[int, float] | None = None,
        ent_coef_cvar_schedule: dict[float, float] | None = None,
        ent_coef_cvar_start: int = 0,
        **kwargs: Any,
    ) -> None:
        options = check_training_options(
            reward_scale, advantage_normalization, advantage_std_floor, recompute_advantages, value_loss, minibatch_sampling
        )
        schedule = check_n_steps_schedule(n_steps_schedule)
        ent_schedule = check_ent_coef_schedule(ent_coef_schedule)
        cvar_schedule = check_ent_coef_cvar_schedule(ent_coef_cvar_schedule)
        cvar_start = check_ent_coef_cvar_start(ent_coef_cvar_start)
        super().__init__(*args, **kwargs)
        self.n_steps_schedule = schedule
        self.ent_coef_schedule = ent_schedule
        self.ent_coef_cvar_schedule = cvar_schedule
        self.ent_coef_cvar_start = cvar_start
        # The highest level of ent_coef_cvar_schedule a batch CVaR has reached (None: none yet).
        self.ent_coef_cvar_level: float | None = None
        # The constructor's ent_coef, for updates before the schedule's first entry (the schedule sets self.ent_coef).
        self._initial_ent_coef: float = self.ent_coef
        # The constructor's n_steps: the schedule changes self.n_steps, and a new learn() starts from this again.
        self._initial_n_steps: int = self.n_steps
        n_envs = getattr(self, "n_envs", None)
        if schedule is not None and n_envs is not None and min(schedule.values()) * n_envs < 2:
            # SB3's own requirement on n_steps * n_envs (PPO's constructor asserts it for n_steps).
            raise ValueError(f"n_steps_schedule: every n_steps times the {n_envs} env copies must be > 1, got {schedule!r}")
        self.reward_scale: float = options["reward_scale"]
        self.advantage_normalization: str = options["advantage_normalization"]
        self.advantage_std_floor: float = options["advantage_std_floor"]
        self.recompute_advantages: bool = options["recompute_advantages"]
        self.value_loss: str = options["value_loss"]
        self.minibatch_sampling: str = options["minibatch_sampling"]

    def _setup_model(self) -> None:
        # SB3's save() stores attributes as JSON, whose object keys are strings, so load() brings the schedule back
        # as {"500000": 2000}; it (or a schedule given to load() as a keyword) is checked and restored here.
        self.n_steps_schedule = check_n_steps_schedule(getattr(self, "n_steps_schedule", None))
        self.ent_coef_schedule = check_ent_coef_schedule(getattr(self, "ent_coef_schedule", None))
        self.ent_coef_cvar_schedule = check_ent_coef_cvar_schedule(getattr(self, "ent_coef_cvar_schedule", None))
        self.ent_coef_cvar_start = check_ent_coef_cvar_start(getattr(self, "ent_coef_cvar_start", 0))
        level = getattr(self, "ent_coef_cvar_level", None)
        self.ent_coef_cvar_level = None if level is None else float(level)
        if not hasattr(self, "_initial_ent_coef"):  # loading a model saved before the option existed
            self._initial_ent_coef = self.ent_coef
        super()._setup_model()  # type: ignore[misc]

    def _setup_learn(self, total_timesteps: int, callback: Any = None, reset_num_timesteps: bool = True, *args, **kwargs):
        if reset_num_timesteps:  # a new training run: no ent_coef_cvar_schedule level reached yet
            self.ent_coef_cvar_level = None
        return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, *args, **kwargs)  # type: ignore[misc]

    def collect_rollouts(
        self, env: Any, callback: Any, rollout_buffer: Any, n_rollout_steps: int, *args: Any, **kwargs: Any
    ) -> bool:
        """SB3's ``collect_rollouts``, into a buffer of the ``n_steps_schedule``'s size when one is given."""
        schedule = getattr(self, "n_steps_schedule", None)  # models saved before the option existed have none
        if schedule is not None and rollout_buffer is self.rollout_buffer:
            n_steps = scheduled_n_steps(schedule, self._initial_n_steps, self.num_timesteps)
            if n_steps != self.rollout_buffer.buffer_size:
                self.n_steps = n_steps
                # As SB3's (and sb3-contrib's) _setup_model builds it.
                self.rollout_buffer = self.rollout_buffer_class(
                    n_steps,
                    self.observation_space,
                    self.action_space,
                    device=self.device,
                    gamma=self.gamma,
                    gae_lambda=self.gae_lambda,
                    n_envs=self.n_envs,
                    **self.rollout_buffer_kwargs,
                )
            rollout_buffer, n_rollout_steps = self.rollout_buffer, n_steps
        return super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps, *args, **kwargs)  # type: ignore[misc]

    def _uses_sb3_train(self) -> bool:
        return all(getattr(self, name, default) == default for name, default in TRAINING_OPTION_DEFAULTS.items())

    def train(self) -> None:
        """The PPO update: SB3's own with default options, else the one below with the options applied."""
        ent_schedule = getattr(self, "ent_coef_schedule", None)  # models saved before the options existed have none
        cvar_schedule = getattr(self, "ent_coef_cvar_schedule", None)
        if ent_schedule is not None or cvar_schedule is not None:
            coef = scheduled_value(ent_schedule, self._initial_ent_coef, self.num_timesteps)
            if cvar_schedule is not None:
                # The batch CVaR of the rollout just collected (EpisodeReturnMixin records it; NaN: no episode ended).
                batch_cvar = float(getattr(self, "last_batch_cvar", math.nan))
                self.ent_coef_cvar_level = reached_cvar_level(cvar_schedule, self.ent_coef_cvar_level, batch_cvar)
                if self.ent_coef_cvar_level is not None and self.num_timesteps >= self.ent_coef_cvar_start:
                    coef = cvar_schedule[self.ent_coef_cvar_level]
                    self.logger.record("train/ent_coef_cvar_level", self.ent_coef_cvar_level)
            self.ent_coef = float(coef)
            self.logger.record("train/ent_coef", self.ent_coef)
        if self._uses_sb3_train():
            super().train()  # type: ignore[misc]
            return
        self._train_with_options()

    # ----------------------------------------------------------------------------------------------------------------
    def _recompute_advantages(self) -> None:
        """GAE with the current critic, on the flattened buffer (env-major, as ``swap_and_flatten`` leaves it)."""
        buffer = self.rollout_buffer
        n_steps, n_envs = buffer.buffer_size, buffer.n_envs
        with th.no_grad():
            values = np.concatenate(
                [
                    self.policy.predict_values(self._observation_batch(buffer, chunk)).cpu().numpy().ravel()
                    for chunk in np.array_split(np.arange(n_steps * n_envs), max(1, (n_steps * n_envs) // 4096))
                ]
            )
            last_obs, _ = self.policy.obs_to_tensor(self._last_obs)
            last_values = self.policy.predict_values(last_obs).cpu().numpy().ravel()
        values_2d = values.reshape(n_envs, n_steps).T.astype(np.float32)
        advantages, returns = generalized_advantages(
            buffer.rewards, values_2d, buffer.episode_starts, last_values, self._last_episode_starts,
            self.gamma, self.gae_lambda,
        )  # fmt: skip
        buffer.values = values_2d.T.reshape(-1, 1)
        buffer.advantages = advantages.T.reshape(-1, 1)
        buffer.returns = returns.T.reshape(-1, 1)

    def _advantage_scale(self, advantages: Any) -> Any:
        """The divisor of standardisation: SB3's ``std + 1e-8``, or ``max(std, floor)`` with a floor."""
        floor = self.advantage_std_floor * self.reward_scale
        if floor == 0.0:
            return advantages.std() + 1e-8
        std = advantages.std()
        return max(float(std), floor)

    @staticmethod
    def _observation_batch(buffer: Any, indices: np.ndarray) -> Any:
        if isinstance(buffer.observations, dict):
            return {key: buffer.to_torch(obs[indices]) for key, obs in buffer.observations.items()}
        return buffer.to_torch(buffer.observations[indices])

    def _minibatches(self) -> Iterator[Any]:
        buffer = self.rollout_buffer
        if self.minibatch_sampling == "permutation":
            yield from buffer.get(self.batch_size)
            return
        # With replacement: as many minibatches as a permutation would give, each drawn uniformly from the
        # transitions the buffer samples from (CVaR-PPO's selection, if any).
        n_transitions = buffer.buffer_size * buffer.n_envs
        pool = buffer.selected_indices() if hasattr(buffer, "selected_indices") else np.arange(n_transitions)
        if len(pool) == 0:
            return
        for _ in range(max(1, len(pool) // self.batch_size)):
            yield buffer._get_samples(pool[np.random.randint(0, len(pool), size=min(self.batch_size, len(pool)))])

    def _train_with_options(self) -> None:
        """The clipped-surrogate PPO update (Schulman et al., 2017, Equations 7 and 9), with the options applied."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)  # type: ignore[attr-defined]
        clip_range = self.clip_range(self._current_progress_remaining)
        clip_range_vf = None if self.clip_range_vf is None else self.clip_range_vf(self._current_progress_remaining)
        buffer = self.rollout_buffer
        flatten_rollout(buffer)
        per_minibatch_norm = self.advantage_normalization == "minibatch" and self.normalize_advantage
        pg_losses, value_losses, entropy_losses, clip_fractions, approx_kl_divs = [], [], [], [], []
        loss = th.zeros(())
        continue_training = True
        for epoch in range(self.n_epochs):
            if self.recompute_advantages and epoch > 0:
                self._recompute_advantages()
            if self.advantage_normalization == "rollout" and (epoch == 0 or self.recompute_advantages):
                # Over every transition of the rollout, before CVaR-PPO's selection (the reference code's order).
                buffer.advantages = (buffer.advantages - buffer.advantages.mean()) / self._advantage_scale(buffer.advantages)
            approx_kl_divs = []
            for data in self._minibatches():
                actions = data.actions
                if isinstance(self.action_space, spaces.Discrete):
                    actions = actions.long().flatten()
                masks = getattr(data, "action_masks", None)
                if masks is not None:
                    values, log_prob, entropy = self.policy.evaluate_actions(data.observations, actions, action_masks=masks)
                else:
                    values, log_prob, entropy = self.policy.evaluate_actions(data.observations, actions)
                values = values.flatten()
                advantages = data.advantages
                if per_minibatch_norm and len(advantages) > 1:
                    advantages = (advantages - advantages.mean()) / self._advantage_scale(advantages)
                ratio = th.exp(log_prob - data.old_log_prob)
                policy_loss = -th.min(advantages * ratio, advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range)).mean()
                if clip_range_vf is None:
                    values_pred = values
                else:
                    values_pred = data.old_values + th.clamp(values - data.old_values, -clip_range_vf, clip_range_vf)
                if self.value_loss == "huber":
                    value_loss = F.smooth_l1_loss(values_pred, data.returns, beta=1.0)
                else:
                    value_loss = F.mse_loss(data.returns, values_pred)
                entropy_loss = -th.mean(-log_prob) if entropy is None else -th.mean(entropy)
                loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
                pg_losses.append(policy_loss.item())
                value_losses.append(value_loss.item())
                entropy_losses.append(entropy_loss.item())
                clip_fractions.append(th.mean((th.abs(ratio - 1) > clip_range).float()).item())
                with th.no_grad():
                    log_ratio = log_prob - data.old_log_prob
                    approx_kl_div = th.mean((th.exp(log_ratio) - 1) - log_ratio).cpu().numpy()
                    approx_kl_divs.append(approx_kl_div)
                if self.target_kl is not None and approx_kl_div > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(f"Early stopping at step {epoch} due to reaching max kl: {approx_kl_div:.2f}")
                    break
                self.policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()
            self._n_updates += 1
            if not continue_training:
                break
        losses = (pg_losses, value_losses, entropy_losses, clip_fractions, approx_kl_divs)
        self._log_training(*losses, loss, clip_range, clip_range_vf)

    def _log_training(
        self,
        pg_losses: list[float],
        value_losses: list[float],
        entropy_losses: list[float],
        clip_fractions: list[float],
        approx_kl_divs: list[Any],
        loss: th.Tensor,
        clip_range: float,
        clip_range_vf: float | None,
    ) -> None:
        buffer = self.rollout_buffer
        record = self.logger.record
        record("train/entropy_loss", np.mean(entropy_losses) if entropy_losses else math.nan)
        record("train/policy_gradient_loss", np.mean(pg_losses) if pg_losses else math.nan)
        record("train/value_loss", np.mean(value_losses) if value_losses else math.nan)
        record("train/approx_kl", np.mean(approx_kl_divs) if approx_kl_divs else math.nan)
        record("train/clip_fraction", np.mean(clip_fractions) if clip_fractions else math.nan)
        record("train/loss", loss.item())
        record("train/explained_variance", explained_variance(buffer.values.flatten(), buffer.returns.flatten()))
        if hasattr(self.policy, "log_std"):
            record("train/std", th.exp(self.policy.log_std).mean().item())
        record("train/n_updates", self._n_updates, exclude="tensorboard")
        record("train/clip_range", clip_range)
        if clip_range_vf is not None:
            record("train/clip_range_vf", clip_range_vf)
