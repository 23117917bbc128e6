"""The entry points by env id: :func:`optimal_cvar` and :func:`capped_optimum` (dispatching to each env's solver), and
:func:`return_distribution`."""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable
from numbers import Real
from typing import Any

import gymnasium as gym
import numpy as np

import sb3_cvar.envs  # noqa: F401  (registers the environments)
from sb3_cvar.common.risk import check_alpha
from sb3_cvar.envs.autonomous_vehicle import AutonomousVehicleEnv
from sb3_cvar.envs.betting import BettingEnv
from sb3_cvar.envs.guarded_maze_discrete import GuardedMazeDiscreteEnv
from sb3_cvar.exact.autonomous_vehicle import (
    AutonomousVehicleModel,
    solve_autonomous_vehicle,
    solve_capped_autonomous_vehicle,
)
from sb3_cvar.exact.betting import BettingModel, solve_betting, solve_capped_betting
from sb3_cvar.exact.distribution import ReturnDistribution, enumerate_returns, policy_probs_fn
from sb3_cvar.exact.guarded_maze import maze_closed_form
from sb3_cvar.exact.model import FiniteModel, Node
from sb3_cvar.exact.solution import CappedOptimum, ExactPolicy, OptimalCVaR

__all__ = ["CAPPED_ENV_IDS", "capped_optimum", "finite_model", "optimal_cvar", "return_distribution"]

#: The envs :func:`capped_optimum` solves.
CAPPED_ENV_IDS: tuple[str, ...] = ("CappedBetting-v0", "CappedAutonomousVehicle-v0")


def finite_model(env_id: str, env_kwargs: dict[str, Any]) -> tuple[FiniteModel | None, gym.Env]:
    """
    Make the registered env and its finite model.

    :param env_id: The registered environment id.
    :param env_kwargs: Keyword arguments of the environment (and of ``gym.make``).
    :return: ``(model, env)``; the model is ``None`` for an env without a finite outcome set.
    :raises ValueError: For ``max_episode_steps`` shorter than the env's own horizon (``gym.make``'s time limit,
        which the models do not model: set the env's ``n_rounds`` / ``max_steps`` instead).
    """
    env = gym.make(env_id, **env_kwargs)
    core = env.unwrapped
    limit = env_kwargs.get("max_episode_steps")
    if limit is not None:
        horizon_name = "n_rounds" if isinstance(core, BettingEnv) else "max_steps"
        horizon = getattr(core, horizon_name, None)
        if horizon is None or limit < horizon:
            env.close()
            raise ValueError(
                f"max_episode_steps={limit!r} would truncate {env_id}'s episodes (gym.make's TimeLimit) before their "
                f"own end (they last up to {horizon} steps), which the exact model does not model; set the env's "
                f"horizon instead ({horizon_name}={limit!r}) or drop max_episode_steps (accepted: None or >= {horizon})"
            )
    try:
        return_scale: float | None = float(env.get_wrapper_attr("return_scale"))
    except AttributeError:
        return_scale = None
    if isinstance(core, BettingEnv):
        return BettingModel(core, return_scale), env
    if isinstance(core, AutonomousVehicleEnv):
        return AutonomousVehicleModel(core, return_scale), env
    return None, env


def return_distribution(env_id: str, policy: Any, deterministic: bool = False, **env_kwargs: Any) -> ReturnDistribution:
    """
    The exact distribution of the episode return of ``policy`` in ``env_id`` (``CappedBetting-v0`` or
    ``CappedAutonomousVehicle-v0``), by enumerating the outcome tree and merging equal (state, Σr) nodes.

    :param env_id: The registered environment id.
    :param policy: Either a function of the observation (as the registered env emits it, Σr feature included)
        returning an action or a vector of action probabilities, or an SB3 model with a ``Discrete`` action space
        (its stochastic policy, read from ``model.policy.get_distribution``; for sb3-contrib's masked policies, as
        ``MaskableCappedPPO``'s, with the env's action masks in every state).
    :param deterministic: Use the most likely action instead of the stochastic policy.
    :param env_kwargs: Keyword arguments of the environment.
    :return: The return distribution.
    """
    model, env = finite_model(env_id, env_kwargs)
    env.close()
    if model is None:
        raise NotImplementedError(f"{env_id} has no finite outcome set; exact return distributions need one")
    return enumerate_returns(model, policy_probs_fn(model, policy, model.n_actions, deterministic))


def optimal_cvar(env_id: str, alpha: float, **env_kwargs: Any) -> OptimalCVaR:
    """
    The optimal static ``CVaR_alpha`` of the episode return, an optimal policy, and that policy's VaR and mean.

    ``CappedBetting-v0`` and ``CappedAutonomousVehicle-v0``: for every threshold ``b`` (the optimum of the
    Rockafellar–Uryasev objective is attained at an achievable return, because for each policy the objective is
    piecewise linear with kinks only there), ``min E[(b − R)^+]`` is solved exactly by backward induction over the
    augmented state; the best ``b`` gives an optimal policy (its CVaR is at least the objective at ``b``, which is
    the maximum). Its return distribution is then enumerated exactly to report CVaR, VaR and mean. Among policies
    that are optimal for the chosen ``b``, ties go to the higher mean, so ``var`` and ``mean`` describe that policy.

    ``CappedGuardedMazeDiscrete-v0`` (continuous noise): the closed form ``max(−4, 4 − 30·φ(Φ⁻¹(α))/α)`` (the
    guard-avoiding route vs. the shortest route through the guard R; with other keywords, the same two routes' returns).
    Why no policy does better. (1) A randomised history-dependent policy is a mixture of deterministic ones; the
    Rockafellar–Uryasev objective ``b − E(b − R)^+/α`` of a mixture is the mixture of the components' objectives,
    so its maximum over ``b`` is at most the best component's CVaR: consider a deterministic policy. (2) Until its
    first entry onto R nothing is random, so either (a) it never enters R and its return is a constant: at most
    the shortest guard-avoiding route's (14 steps, −4) if it reaches the goal, else the timeout return (checked to be
    no better than that); or (b) it enters R, and then pathwise ``R ≤ c + 30·S_N``, where ``c`` = 4 is the return
    of the shortest route through R without noise (a goal path through R has ≥ 6 steps; timing out is worse),
    ``S_N = Z_1 + … + Z_N`` sums the standard normals of the ``N ≥ 1`` entries. (3) Each ``Z_j`` is independent of
    everything before it, and whether entry ``j`` happens is decided before ``Z_j`` is drawn (even though the
    policy sees earlier noise through Σr), so ``E[S_N − Z_1 | Z_1] = 0``: ``S_N`` is a mean-preserving spread of
    ``Z_1``. As ``x ↦ −(b − x)^+`` is concave, conditional Jensen gives ``E(b − S_N)^+ ≥ E(b − Z_1)^+`` for every
    ``b``, hence ``CVaR_α(S_N) ≤ CVaR_α(Z_1) = −φ(Φ⁻¹(α))/α``; CVaR is monotone and translation-equivariant, so
    ``CVaR_α(R) ≤ 4 − 30·φ(Φ⁻¹(α))/α``, which the shortest route attains. Hence the optimum is the better of (a)
    and (b)'s bounds, each attained by one of the two routes.

    :param env_id: ``CappedBetting-v0``, ``CappedAutonomousVehicle-v0`` or ``CappedGuardedMazeDiscrete-v0``.
    :param alpha: CVaR level in ``(0, 1]``.
    :param env_kwargs: Keyword arguments of the environment (e.g. ``win_prob=0.88``).
    :return: The optimal value and policy.
    """
    alpha = check_alpha(alpha, "alpha")
    model, env = finite_model(env_id, env_kwargs)
    env.close()
    if isinstance(env.unwrapped, GuardedMazeDiscreteEnv):
        return maze_closed_form(env.unwrapped, env_id, alpha)
    if isinstance(model, BettingModel):
        b, act = solve_betting(model, alpha)
    elif isinstance(model, AutonomousVehicleModel):
        b, act = solve_autonomous_vehicle(model, alpha)
    else:
        raise NotImplementedError(f"no exact solver for {env_id}")

    policy, dist = _policy_and_distribution(model, act)
    return OptimalCVaR(env_id, alpha, dist.cvar(alpha), dist.var(alpha), dist.mean, policy, dist, b)


def capped_optimum(env_id: str, cap: float, **env_kwargs: Any) -> CappedOptimum:
    """
    An exact maximiser of Return Capping's objective ``E[min(R, cap)]`` at a fixed cap, and its return distribution.

    ``min(R, C) = C − (C − R)^+``, so this is ``min E[(C − R)^+]``: the backward induction over the augmented state
    that :func:`optimal_cvar` runs for its threshold ``b`` (at ``cap = b`` the policies are the same). By the paper's
    result, at ``cap`` = VaR_α of a CVaR-optimal policy every capped-optimal policy is CVaR_α-optimal; at other caps
    the capped optimum shows what the cap-tracking rule ``C ← C + η(VaR_α − C)`` meets: ``distribution.var(alpha)``.

    Ties between actions of equal capped value go to the higher expected (uncapped) return, then to the env's
    preferred action (the smaller bet; a real move over a free off-grid stay), as in :func:`optimal_cvar`: of all
    capped-optimal policies, the one with the highest mean (the risk-seeking end of that set).

    :param env_id: ``CappedBetting-v0`` or ``CappedAutonomousVehicle-v0``.
    :param cap: The cap ``C``: any finite real number (caps beyond the range of returns are valid: ``min(R, C)`` is
        then ``C`` or ``R``).
    :param env_kwargs: Keyword arguments of the environment (e.g. ``win_prob=0.88``).
    :return: The cap, the optimal capped value, the policy and its exact return distribution.
    :raises ValueError: For a cap that is not a finite real number.
    :raises NotImplementedError: For other envs.
    """
    if isinstance(cap, bool) or not isinstance(cap, Real) or not math.isfinite(cap):
        raise ValueError(f"cap must be a finite real number (any value in (-inf, inf)), got {cap!r}")
    cap = float(cap)
    model, env = finite_model(env_id, env_kwargs)
    env.close()
    if isinstance(model, BettingModel):
        value, act = solve_capped_betting(model, cap)
    elif isinstance(model, AutonomousVehicleModel):
        value, act = solve_capped_autonomous_vehicle(model, cap)
    else:
        raise NotImplementedError(f"no exact capped-return solver for {env_id}; supported: {', '.join(CAPPED_ENV_IDS)}")
    policy, dist = _policy_and_distribution(model, act)
    return CappedOptimum(env_id, cap, value, policy, dist)


def _policy_and_distribution(
    model: FiniteModel, act: Callable[[Hashable, float], int]
) -> tuple[ExactPolicy, ReturnDistribution]:
    """
    :param model: The env's finite model.
    :param act: ``act(state, G)``: a deterministic policy of the augmented MDP.
    :return: The policy callable on observations (its table: every observation of its own outcome tree), and its
        exact return distribution.
    """
    table: dict[bytes, int] = {}

    def probs(nodes: list[Node]) -> np.ndarray:
        # The policy's own outcome tree, recording the action taken at each observation met on the way.
        rows = np.zeros((len(nodes), model.n_actions))
        for i, (state, ret) in enumerate(nodes):
            action = act(state, ret)
            rows[i, action] = 1.0
            table.setdefault(model.obs(state, ret).tobytes(), action)
        return rows

    dist = enumerate_returns(model, probs)
    return ExactPolicy(act, table, model.decode), dist
