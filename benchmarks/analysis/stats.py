"""The paper's metric and the statistics over seeds: batch CVaR per update, t- and Wilson intervals, optimum thresholds.

Pure functions of arrays and tables (unit-tested on synthetic monitor files), plus the exact optimum of an env
from :mod:`sb3_cvar.exact`. See :mod:`benchmarks.analysis.metrics` for the choices made where the paper is silent.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from sb3_cvar.common.risk import cvar

__all__ = [
    "ENV_ALPHA",
    "LAST_K",
    "SMOOTHING",
    "batch_curve",
    "exact_optimum",
    "guard_route_cvar_bound",
    "reach_threshold",
    "rollout_ends",
    "route_threshold",
    "steps_to_threshold",
    "t_interval",
    "update_index",
    "wilson_interval",
]

#: The CVaR level the paper reports for each env (all algorithms, PPO included, are scored at this α).
ENV_ALPHA: dict[str, float] = {
    "CappedBetting-v0": 0.2,
    "CappedAutonomousVehicle-v0": 0.05,
    "CappedGuardedMaze-v0": 0.05,
    "CappedGuardedMazeDiscrete-v0": 0.2,
    "CappedLunarLander-v0": 0.2,
}

SMOOTHING = 3  # updates averaged before "steps to 90%" counts as reached
LAST_K = 10  # updates averaged for the less noisy "last 10" final CVaR


def update_index(lengths: Sequence[int] | np.ndarray, n_steps: int, ends: np.ndarray | None = None) -> np.ndarray:
    """
    Rollout (update) in which each episode of one env copy ends.

    :param lengths: Episode lengths of one monitor file, in order.
    :param n_steps: Steps each env copy contributes to a rollout.
    :param ends: Per env copy, the step count at the end of each rollout (:func:`rollout_ends`), for rollouts of
        varying size; ``None``: every rollout has ``n_steps``.
    :return: 0-based update index per episode: ``(cumsum(lengths) - 1) // n_steps`` for fixed rollouts, else the
        first rollout whose end is at or after the episode's last step.
    """
    if n_steps < 1:
        raise ValueError(f"n_steps must be positive, got {n_steps!r}")
    episode_ends = np.cumsum(np.asarray(lengths, dtype=np.int64))
    if ends is None:
        return (episode_ends - 1) // n_steps
    return np.searchsorted(ends, episode_ends, side="left")


def rollout_ends(n_envs: int, n_steps: int, schedule: Any, steps_per_env: int) -> np.ndarray:
    """
    Per env copy, the step count at the end of each rollout, under an ``n_steps_schedule`` (an option of
    the package before issue 27, in the configs of runs recorded then).

    :param n_envs: Number of env copies.
    :param n_steps: The constructor's ``n_steps`` (before the schedule's first entry).
    :param schedule: The run's ``n_steps_schedule`` (``{env steps: n_steps}``).
    :param steps_per_env: Steps to cover (the longest monitor file's).
    :return: Increasing step counts, the last at or beyond ``steps_per_env``.
    """
    # The option was removed in issue 27; runs recorded before it may carry one in their config.
    checked = sorted((int(start), int(size)) for start, size in dict(schedule or {}).items())
    if any(start < 0 or size < 1 for start, size in checked):
        raise ValueError(f"n_steps_schedule must map env steps >= 0 to n_steps >= 1, got {schedule!r}")
    ends, per_env, total = [], 0, 0
    while per_env < steps_per_env or not ends:
        size = next((size for start, size in reversed(checked) if total >= start), n_steps)
        per_env, total = per_env + size, total + n_envs * size
        ends.append(per_env)
    return np.array(ends, dtype=np.int64)


def batch_curve(
    monitors: Iterable[pd.DataFrame], n_envs: int, n_steps: int, alpha: float, schedule: Any = None
) -> pd.DataFrame:
    """
    CVaR_α of each update's episodes, pooled over the env copies.

    :param monitors: One Monitor table per env copy.
    :param n_envs: Number of env copies (steps per update = ``n_envs * n_steps``).
    :param n_steps: Steps per env copy per update.
    :param alpha: CVaR level.
    :param schedule: The run's ``n_steps_schedule`` (rollouts of varying size; see :func:`rollout_ends`), or
        ``None``.
    :return: One row per update that has at least one finished episode: ``update`` (0-based), ``env_steps`` (at
        the end of the update), ``batch_cvar``, ``batch_mean``, ``n_episodes``.
    """
    monitors = list(monitors)
    ends = None
    if schedule is not None:
        longest = max((int(m["l"].sum()) for m in monitors), default=0)
        ends = rollout_ends(n_envs, n_steps, schedule, longest)
    parts = [
        pd.DataFrame({"update": update_index(m["l"].to_numpy(), n_steps, ends), "r": m["r"].to_numpy()}) for m in monitors
    ]
    parts = [part for part in parts if len(part)]
    if not parts:
        return pd.DataFrame(columns=["update", "env_steps", "batch_cvar", "batch_mean", "n_episodes"])
    episodes = pd.concat(parts, ignore_index=True)
    rows = [
        {
            "update": int(update),
            "env_steps": int(n_envs * (ends[update] if ends is not None else (update + 1) * n_steps)),
            "batch_cvar": cvar(group["r"].to_numpy(), alpha),
            "batch_mean": float(group["r"].mean()),
            "n_episodes": len(group),
        }
        for update, group in episodes.groupby("update", sort=True)
    ]
    return pd.DataFrame(rows)


def t_interval(values: Sequence[float] | np.ndarray, confidence: float = 0.95) -> tuple[float, float]:
    """
    Mean and half-width of the Student-t confidence interval of the mean.

    :param values: Per-seed values (NaNs dropped).
    :param confidence: Coverage of the interval.
    :return: ``(mean, half_width)``; half-width NaN with fewer than two values, both NaN with none.
    """
    from scipy import stats

    sample = np.asarray(values, dtype=np.float64)
    sample = sample[np.isfinite(sample)]
    if sample.size == 0:
        return math.nan, math.nan
    mean = float(sample.mean())
    if sample.size < 2:
        return mean, math.nan
    half = float(stats.t.ppf(0.5 + confidence / 2, sample.size - 1) * sample.std(ddof=1) / math.sqrt(sample.size))
    return mean, half


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """
    Wilson score interval of a binomial proportion (Wilson 1927), ``(nan, nan)`` for ``n == 0``.

    :param successes: Successes.
    :param n: Trials.
    :param confidence: Coverage.
    """
    if n == 0:
        return math.nan, math.nan
    from scipy import stats

    z = float(stats.norm.ppf(0.5 + confidence / 2))
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def reach_threshold(optimum: float, fraction: float = 0.9) -> float:
    """
    The CVaR that counts as reaching ``fraction`` of the optimum: ``opt - (1 - fraction) |opt|``.

    :param optimum: The exact optimal CVaR.
    :param fraction: 0.9 for "90% of the optimum" (for a negative optimum: within 10% of its magnitude).
    """
    return optimum - (1.0 - fraction) * abs(optimum)


def guard_route_cvar_bound(alpha: float, env_kwargs: dict | None = None) -> float:
    """
    An upper bound on CVaR_α of any policy of the continuous Guarded Maze that always takes the short route through
    the guard: at best the 6-step path (return ``goal - 5 · step penalty``) minus the guard cost, which is charged
    with probability ``guard_prob``; when ``guard_prob ≥ α`` the worst α of episodes all pay it, and for an
    ``Exponential(mean m)`` cost the worst ``α / guard_prob`` fraction of costs averages ``m (1 + ln(guard_prob / α))``.
    (Paper variant, α = 0.05: ``11 - 32 (1 + ln 4) = -65.4``; reference-code variant, fixed cost 64: ``-53``.)

    :param alpha: CVaR level.
    :param env_kwargs: The run's env keyword arguments (``guard_prob``, ``guard_cost_mean``, ``fixed_guard_cost``,
        ``goal_reward``, ``step_penalty``); missing ones take the env's defaults.
    :return: The bound, or NaN when ``guard_prob < α`` (the guard need not appear in the worst α at all).
    """
    kwargs = env_kwargs or {}
    guard_prob = float(kwargs.get("guard_prob", 0.2))
    if guard_prob < alpha:
        return math.nan
    best_path = float(kwargs.get("goal_reward", 16.0)) - 5 * float(kwargs.get("step_penalty", 1.0))
    fixed = kwargs.get("fixed_guard_cost")
    tail_mean = float(kwargs.get("guard_cost_mean", 32.0)) * (1 + math.log(guard_prob / alpha))
    cost = float(fixed) if fixed is not None else tail_mean
    return best_path - cost


def route_threshold(env: str, alpha: float, env_kwargs: dict | None = None) -> float:
    """
    For an env without an exact optimum, the CVaR above which a run counts as having found the risk-avoiding route.

    Continuous Guarded Maze: halfway between :func:`guard_route_cvar_bound` and 0 (the guard-avoiding route ends at
    about 16 - 13 = 3 minus noise-induced detours; the paper puts its VaR at -3.7), so a policy above it cannot be
    walking through the guard. NaN for other envs.

    :param env: Env id.
    :param alpha: CVaR level.
    :param env_kwargs: The run's env keyword arguments.
    """
    if env == "CappedGuardedMaze-v0":
        return guard_route_cvar_bound(alpha, env_kwargs) / 2
    return math.nan


def steps_to_threshold(env_steps: np.ndarray, batch_cvar: np.ndarray, threshold: float, window: int = SMOOTHING) -> float:
    """
    Env steps of the first update at which the trailing mean of ``window`` batch CVaRs reaches ``threshold``.

    :param env_steps: Env steps at the end of each update (increasing).
    :param batch_cvar: Batch CVaR of each update.
    :param threshold: The CVaR to reach.
    :param window: Number of consecutive updates averaged.
    :return: The env steps, or NaN if never reached (or no threshold).
    """
    if not math.isfinite(threshold) or len(batch_cvar) < window:
        return math.nan
    smoothed = np.convolve(np.asarray(batch_cvar, dtype=np.float64), np.ones(window) / window, mode="valid")
    hits = np.flatnonzero(smoothed >= threshold)
    return float(np.asarray(env_steps)[hits[0] + window - 1]) if hits.size else math.nan


@functools.cache
def exact_optimum(env: str, alpha: float, env_kwargs: tuple[tuple[str, Any], ...] = ()) -> float:
    """
    The exact optimal CVaR_α of ``env`` from :mod:`sb3_cvar.exact`, NaN where it has none (or is not installed).

    :param env: Env id.
    :param alpha: CVaR level.
    :param env_kwargs: The env's keyword arguments, as sorted ``(key, value)`` pairs.
    """
    try:
        from sb3_cvar.exact import optimal_cvar

        return float(optimal_cvar(env, alpha, **dict(env_kwargs)).cvar)
    except Exception:  # no exact solution for this env (continuous state), or the module is not there yet
        return math.nan
