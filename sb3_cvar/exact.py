"""Exact static-CVaR solutions of the paper's finite benchmarks, and exact return distributions of given policies.

The reference values that learned policies are judged against (Mead et al. 2025, Sections 5.3–5.6). Static CVaR
is solved on the augmented state (s, Σr) (paper Section 3.2) with the Rockafellar–Uryasev representation

    CVaR_α(R) = max_b { b − E[(b − R)^+] / α },

where, for a fixed ``b``, minimising ``E[(b − R)^+]`` is an ordinary expected-cost MDP on the augmented state, solved
exactly by dynamic programming; the maximising ``b`` is the VaR of the resulting policy. The return distribution
of that policy is then enumerated exactly and its CVaR, VaR and mean are reported (not the DP value).

Run ``python -m sb3_cvar.exact`` for the table of optimal values on the paper's settings.
"""

from __future__ import annotations

import argparse
import itertools
import math
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from statistics import NormalDist
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy

import sb3_cvar.envs  # noqa: F401  (registers the environments)
from sb3_cvar.common.risk import check_alpha, distribution_cvar, distribution_var
from sb3_cvar.envs.autonomous_vehicle import MOVES as AV_MOVES
from sb3_cvar.envs.autonomous_vehicle import AutonomousVehicleEnv
from sb3_cvar.envs.betting import BettingEnv
from sb3_cvar.envs.guarded_maze_discrete import MOVES as MAZE_MOVES
from sb3_cvar.envs.guarded_maze_discrete import GuardedMazeDiscreteEnv

__all__ = [
    "ExactPolicy",
    "OptimalCVaR",
    "ReturnDistribution",
    "distribution_cvar",
    "distribution_var",
    "optimal_cvar",
    "return_distribution",
]

#: Returns (and wealths) closer than this are the same value: float sums along different paths may differ in the
#: last bits, so merge keys are rounded.
_DIGITS = 9
_TOL = 1e-9

# (state, accumulated return G): a node of the augmented MDP.
Node = tuple[Hashable, float]
# (probability, reward, next state, done): one outcome of an action.
Outcome = tuple[float, float, Any, bool]


def _key(x: float) -> float:
    return round(float(x), _DIGITS) + 0.0  # + 0.0 turns -0.0 into 0.0


@dataclass(frozen=True)
class ReturnDistribution:
    """
    The exact distribution of an episode return: sorted distinct ``values`` with their ``probs``.

    :param values: Distinct returns, ascending.
    :param probs: Their probabilities (summing to 1).
    """

    values: np.ndarray
    probs: np.ndarray

    @classmethod
    def from_atoms(cls, atoms: dict[float, list[float]]) -> ReturnDistribution:
        """
        Build from ``{rounded return: [probability, return]}``, dropping zero-probability atoms.

        :param atoms: Probability mass and a representative value per merged return.
        :return: The distribution.
        """
        items = sorted((value, mass) for mass, value in atoms.values() if mass > 0.0)
        return cls(np.array([v for v, _ in items]), np.array([p for _, p in items]))

    @property
    def mean(self) -> float:
        """Expected return."""
        return float(np.dot(self.values, self.probs))

    def var(self, alpha: float) -> float:
        """
        :param alpha: Level in ``(0, 1]``.
        :return: The lower ``alpha``-quantile (see :func:`distribution_var`).
        """
        return distribution_var(self.values, self.probs, alpha)

    def cvar(self, alpha: float) -> float:
        """
        :param alpha: Level in ``(0, 1]``.
        :return: The CVaR (see :func:`distribution_cvar`).
        """
        return distribution_cvar(self.values, self.probs, alpha)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """
        :param n: Number of draws.
        :param rng: Random generator.
        :return: ``n`` i.i.d. returns.
        """
        return rng.choice(self.values, size=n, p=self.probs / self.probs.sum())


class ExactPolicy:
    """
    A deterministic policy of the augmented MDP, callable on the observations the registered env emits.

    The observation does not always carry the whole augmented state (the autonomous vehicle's does not include the
    step count), so calls are answered from a table of the observations this policy can actually meet, built by
    enumerating its outcome tree; an observation outside the table is decoded to the nearest augmented state.

    :param act: ``act(state, G)``: the action in augmented state ``(state, G)``.
    :param table: Observation bytes -> action, for every observation reachable under the policy.
    :param decode: Observation -> an augmented state ``(state, G)``, for observations outside the table.
    """

    def __init__(self, act: Callable[[Hashable, float], int], table: dict[bytes, int], decode: Callable) -> None:
        self.act = act
        self.table = table
        self.decode = decode

    def __call__(self, obs: Any) -> int:
        obs = np.asarray(obs, dtype=np.float32).ravel()
        action = self.table.get(obs.tobytes())
        if action is None:
            action = self.act(*self.decode(obs))
        return int(action)


@dataclass(frozen=True)
class OptimalCVaR:
    """
    An optimal static-CVaR policy and the statistics of its return.

    :param env_id: The environment.
    :param alpha: The CVaR level.
    :param cvar: ``CVaR_alpha`` of the optimal policy's return (the optimal value).
    :param var: ``VaR_alpha`` of that return (the paper's "optimal" minimum cap).
    :param mean: Its expected return.
    :param policy: The policy, callable on observations (ties between CVaR-optimal actions go to the higher mean).
    :param distribution: Its exact return distribution (``None`` where it is not finite).
    :param b: The maximising Rockafellar–Uryasev threshold.
    """

    env_id: str
    alpha: float
    cvar: float
    var: float
    mean: float
    policy: Callable[[Any], int] = field(repr=False)
    distribution: ReturnDistribution | None = field(default=None, repr=False)
    b: float = math.nan


# --------------------------------------------------------------------------------------------------------------------
# Finite models of the environments (the exact transition probabilities, read from the env's parameters)
# --------------------------------------------------------------------------------------------------------------------


class _Model:
    """Exact transitions of a finite env on its core state; the augmented state is (state, G)."""

    n_actions: int
    initial: Hashable

    def __init__(self, return_scale: float | None) -> None:
        # ``None``: the observation has no Σr feature (the betting game, whose wealth already is the return).
        self.return_scale = return_scale

    def outcomes(self, state: Any, action: int) -> list[Outcome]:
        raise NotImplementedError

    def core_obs(self, state: Any) -> np.ndarray:
        raise NotImplementedError

    def decode(self, obs: np.ndarray) -> Node:
        raise NotImplementedError

    def state_key(self, state: Any) -> Hashable:
        return state

    def action_mask(self, state: Any) -> np.ndarray:
        """The env's ``action_masks()`` in ``state`` (all actions allowed unless the env masks some)."""
        return np.ones(self.n_actions, dtype=bool)

    def obs(self, state: Any, ret: float) -> np.ndarray:
        """The observation the registered env emits in augmented state ``(state, ret)``."""
        obs = self.core_obs(state)
        if self.return_scale is None:
            return obs
        # The same arithmetic as CumulativeReturnObservation, so the float32 bytes match the env's exactly.
        return np.append(obs, ret * self.return_scale).astype(np.float32)


class _BettingModel(_Model):
    def __init__(self, env: BettingEnv, return_scale: float | None) -> None:
        super().__init__(return_scale)
        self.env = env
        self.n_actions = env.n_bet_levels
        self.initial = (0, env.initial_wealth)

    def state_key(self, state: Any) -> Hashable:
        t, wealth = state
        return t, _key(wealth)

    def outcomes(self, state: Any, action: int) -> list[Outcome]:
        t, wealth = state
        env = self.env
        bet = env.bet_size(wealth, action)
        result: list[Outcome] = []
        for prob, reward in ((env.win_prob, bet), (1.0 - env.win_prob, -bet)):
            new_wealth = wealth + reward
            done = t + 1 >= env.n_rounds or new_wealth <= 0.0 or (env.end_at_max_wealth and new_wealth >= env.max_wealth)
            result.append((prob, float(reward), (t + 1, new_wealth), done))
        if bet == 0.0:  # both outcomes are the same transition
            result = [(1.0, 0.0, result[0][2], result[0][3])]
        return result

    def core_obs(self, state: Any) -> np.ndarray:
        t, wealth = state
        return np.array([wealth / self.env.max_wealth, t / self.env.n_rounds], dtype=np.float32)

    def decode(self, obs: np.ndarray) -> Node:
        t = round(float(obs[1]) * self.env.n_rounds)
        wealth = float(obs[0]) * self.env.max_wealth
        return (t, wealth), wealth - self.env.initial_wealth


class _AutonomousVehicleModel(_Model):
    def __init__(self, env: AutonomousVehicleEnv, return_scale: float | None) -> None:
        super().__init__(return_scale)
        self.env = env
        self.n_actions = len(AV_MOVES)
        self.initial = (*env.start, 0)
        # Per road type: the distinct costs with their merged probabilities (a lane's 7 / 7 / 8 is 7 w.p. 0.7).
        self.cost_dist: list[list[tuple[float, float]]] = []
        for costs in env.road_costs:
            merged: dict[float, float] = {}
            for cost, prob in zip(costs, env.cost_probs, strict=False):
                if prob > 0:
                    merged[float(cost)] = merged.get(float(cost), 0.0) + float(prob)
            self.cost_dist.append(sorted((p, c) for c, p in merged.items()))

    def outcomes(self, state: Any, action: int) -> list[Outcome]:
        x, y, k = state
        env = self.env
        road = env.road_type(x, y, action)
        if road is None:  # off the grid: stay, no cost, the step counts
            return [(1.0, 0.0, (x, y, k + 1), k + 1 >= env.max_steps)]
        dx, dy = AV_MOVES[action]
        reached = (x + dx, y + dy) == env.goal
        bonus = env.goal_reward if reached else 0.0
        done = reached or k + 1 >= env.max_steps
        return [(p, -c + bonus, (x + dx, y + dy, k + 1), done) for p, c in self.cost_dist[road]]

    def action_mask(self, state: Any) -> np.ndarray:
        x, y, _ = state
        return np.array([self.env.road_type(x, y, action) is not None for action in range(self.n_actions)])

    def core_obs(self, state: Any) -> np.ndarray:
        x, y, _ = state
        return np.array([x / max(1, self.env.width - 1), y / max(1, self.env.height - 1)], dtype=np.float32)

    def decode(self, obs: np.ndarray) -> Node:
        # The step count is not observed: assume the fewest steps that reach (x, y), i.e. the most time left.
        x = round(float(obs[0]) * max(1, self.env.width - 1))
        y = round(float(obs[1]) * max(1, self.env.height - 1))
        k = min(abs(x - self.env.start[0]) + abs(y - self.env.start[1]), self.env.max_steps - 1)
        ret = float(obs[-1]) / (self.return_scale or 1.0)
        return (x, y, k), float(round(ret))


def _model(env_id: str, env_kwargs: dict[str, Any]) -> tuple[_Model | None, gym.Env]:
    env = gym.make(env_id, **env_kwargs)
    core = env.unwrapped
    try:
        return_scale: float | None = float(env.get_wrapper_attr("return_scale"))
    except AttributeError:
        return_scale = None
    if isinstance(core, BettingEnv):
        return _BettingModel(core, return_scale), env
    if isinstance(core, AutonomousVehicleEnv):
        return _AutonomousVehicleModel(core, return_scale), env
    return None, env


# --------------------------------------------------------------------------------------------------------------------
# Exact enumeration of a policy's outcome tree
# --------------------------------------------------------------------------------------------------------------------

ProbsFn = Callable[[list[Node]], np.ndarray]


def _enumerate(model: _Model, probs_fn: ProbsFn, max_layers: int = 10_000) -> ReturnDistribution:
    """Push probability mass layer by layer (every step advances the time in the state), merging equal nodes."""
    frontier: dict[Hashable, list] = {(model.state_key(model.initial), 0.0): [1.0, model.initial, 0.0]}
    atoms: dict[float, list[float]] = {}
    for _ in range(max_layers):
        if not frontier:
            return ReturnDistribution.from_atoms(atoms)
        entries = list(frontier.values())
        action_probs = probs_fn([(state, ret) for _, state, ret in entries])
        frontier = {}
        for (mass, state, ret), row in zip(entries, action_probs, strict=False):
            for action in np.flatnonzero(row > 0.0):
                for prob, reward, nxt, done in model.outcomes(state, int(action)):
                    p = mass * float(row[action]) * prob
                    if p == 0.0:
                        continue
                    new_ret = ret + reward
                    if done:
                        atom = atoms.setdefault(_key(new_ret), [0.0, new_ret])
                    else:
                        atom = frontier.setdefault((model.state_key(nxt), _key(new_ret)), [0.0, nxt, new_ret])
                    atom[0] += p
    raise RuntimeError("the outcome tree did not terminate")


def _policy_probs_fn(model: _Model, policy: Any, n_actions: int, deterministic: bool) -> ProbsFn:
    """Turn a callable policy or an SB3 model into ``nodes -> action probabilities``."""
    if hasattr(policy, "policy") and hasattr(policy.policy, "get_distribution"):
        sb3_policy = policy.policy

        masked = isinstance(sb3_policy, MaskableActorCriticPolicy)

        def sb3_probs(nodes: list[Node]) -> np.ndarray:
            obs = np.stack([model.obs(state, ret) for state, ret in nodes])
            # A masked policy (MaskableCappedPPO, ...) acts on the env's action masks, as in training.
            masks = {"action_masks": np.stack([model.action_mask(state) for state, _ in nodes])} if masked else {}
            with th.no_grad():
                tensor = sb3_policy.obs_to_tensor(obs)[0]
                distribution = sb3_policy.get_distribution(tensor, **masks).distribution
                probs = distribution.probs.cpu().numpy().astype(np.float64)
            if deterministic:  # SB3's deterministic action for a Categorical is its mode
                return np.eye(n_actions)[probs.argmax(axis=1)]
            return probs / probs.sum(axis=1, keepdims=True)

        return sb3_probs

    def callable_probs(nodes: list[Node]) -> np.ndarray:
        rows = np.zeros((len(nodes), n_actions))
        for i, (state, ret) in enumerate(nodes):
            out = np.asarray(policy(model.obs(state, ret)))
            if out.ndim == 0 or out.size == 1:  # an action
                rows[i, int(out.ravel()[0])] = 1.0
            else:  # a probability vector over the actions
                rows[i] = out / out.sum()
        if deterministic:
            rows = np.eye(n_actions)[rows.argmax(axis=1)]
        return rows

    return callable_probs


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
    model, env = _model(env_id, env_kwargs)
    env.close()
    if model is None:
        raise NotImplementedError(f"{env_id} has no finite outcome set; exact return distributions need one")
    return _enumerate(model, _policy_probs_fn(model, policy, model.n_actions, deterministic))


# --------------------------------------------------------------------------------------------------------------------
# Rockafellar–Uryasev dynamic programmes
# --------------------------------------------------------------------------------------------------------------------


def _choose(q_short: np.ndarray, q_mean: np.ndarray, preferred: Sequence[int]) -> np.ndarray:
    """
    Per threshold (column), the action minimising the expected shortfall ``E[(b - R)^+]``; ties go to the higher
    expected return, then to the first action of ``preferred`` (so that free "stay" moves are not chosen for nothing).

    :param q_short: ``(n_actions, n_b)`` expected shortfalls.
    :param q_mean: ``(n_actions, n_b)`` expected returns under the continuation policy.
    :param preferred: Action indices in order of preference.
    :return: ``(n_b,)`` chosen actions.
    """
    best = q_short.min(axis=0)
    ok = q_short <= best + _TOL * (1.0 + np.abs(best))
    mean = np.where(ok, q_mean, -np.inf)
    ok &= mean >= mean.max(axis=0) - _TOL * (1.0 + np.abs(mean.max(axis=0)))
    order = np.asarray(preferred)
    return order[np.argmax(ok[order], axis=0)]


def _reachable_layers(model: _BettingModel) -> tuple[list[dict[Hashable, Hashable]], dict[float, float]]:
    """Every state reachable in each round under some policy, and every achievable final return (the candidate b's)."""
    w0 = model.env.initial_wealth
    layers: list[dict[Hashable, Hashable]] = [{model.state_key(model.initial): model.initial}]
    finals: dict[float, float] = {}
    while layers[-1]:
        nxt: dict[Hashable, Hashable] = {}
        for state in layers[-1].values():
            for action in range(model.n_actions):
                for _, _, child, done in model.outcomes(state, action):
                    if done:
                        finals[_key(child[1] - w0)] = child[1] - w0
                    else:
                        nxt.setdefault(model.state_key(child), child)
        layers.append(nxt)
    return layers, finals


def _solve_betting(model: _BettingModel, alpha: float) -> tuple[float, Callable[[Hashable, float], int]]:
    """
    DP over (t, wealth); the state determines Σr = wealth − initial wealth, so no return dimension is needed.

    Pass 1 computes ``min E[(b − R)^+]`` for every candidate ``b`` at once (one vector per state) to find the best
    ``b``; pass 2 redoes the DP for that ``b`` alone, breaking ties between shortfall-optimal actions.
    """
    w0 = model.env.initial_wealth
    layers, finals = _reachable_layers(model)
    # Never betting returns 0 surely, so the optimum is >= 0; the objective at b is <= b, so b* >= 0.
    bs = np.array(sorted(v for v in finals.values() if v >= -_TOL))
    shortfall: dict[Hashable, np.ndarray] = {}
    for layer in reversed(layers[:-1]):
        for skey, state in layer.items():
            best = None
            for action in range(model.n_actions):
                q = np.zeros(bs.size)
                for prob, _, child, done in model.outcomes(state, action):
                    if done:
                        q += prob * np.maximum(bs - (child[1] - w0), 0.0)
                    else:
                        q += prob * shortfall[model.state_key(child)]
                best = q if best is None else np.minimum(best, q)
            shortfall[skey] = best  # type: ignore[assignment]
    objective = bs - shortfall[model.state_key(model.initial)] / alpha
    b = float(bs[int(np.flatnonzero(objective >= objective.max() - _TOL * (1 + abs(objective.max())))[-1])])

    choice: dict[Hashable, int] = {}
    value: dict[Hashable, tuple[float, float]] = {}  # (shortfall, mean final return) under the chosen actions
    for layer in reversed(layers[:-1]):
        for skey, state in layer.items():
            q_short, q_mean = np.zeros((model.n_actions, 1)), np.zeros((model.n_actions, 1))
            for action in range(model.n_actions):
                for prob, _, child, done in model.outcomes(state, action):
                    short, mean = (max(b - (child[1] - w0), 0.0), child[1] - w0) if done else value[model.state_key(child)]
                    q_short[action] += prob * short
                    q_mean[action] += prob * mean
            pick = int(_choose(q_short, q_mean, range(model.n_actions))[0])
            choice[skey], value[skey] = pick, (float(q_short[pick, 0]), float(q_mean[pick, 0]))

    def act(state: Any, ret: float) -> int:
        key = model.state_key(state)
        if key not in choice:  # off the reachable grid (a decoded observation): the nearest wealth in that round
            t, wealth = state
            key = min((k for k in choice if k[0] == t), key=lambda k: abs(k[1] - wealth))  # type: ignore[index]
        return choice[key]

    return b, act


def _solve_autonomous_vehicle(model: _AutonomousVehicleModel, alpha: float) -> tuple[float, Callable[[Hashable, float], int]]:
    """
    DP over (x, y, steps used) with the shortfall stored as a function of ``β = b − Σr`` on the integer grid.

    ``E[(b − R)^+]`` from augmented state (s, G) depends on ``b`` and ``G`` only through ``β = b − G``, so one array
    over β per core state replaces the (x, y, steps, cost) table: the whole DP costs a few thousand array operations.
    """
    env = model.env
    rewards = np.concatenate([env.road_costs.ravel(), [env.goal_reward]])
    if not np.allclose(rewards, np.round(rewards)):
        raise NotImplementedError("the exact autonomous-vehicle solver needs integer road costs and goal reward")
    worst = int(env.max_steps * np.abs(env.road_costs).max())
    top = int(abs(env.goal_reward))
    # β ranges over b − G with b and G achievable returns; children need one more reward of room on either side.
    lo, hi = -worst - 2 * top - worst - 1, 2 * top + 2 * worst + 1
    betas = np.arange(lo, hi + 1, dtype=np.float64)
    n = betas.size
    index = np.arange(n)
    cells = [(x, y) for x in range(env.width) for y in range(env.height) if (x, y) != env.goal]
    shortfall: dict[Hashable, np.ndarray] = {}
    mean: dict[Hashable, np.ndarray] = {}
    choice: dict[Hashable, np.ndarray] = {}

    def child_values(state: Any, reward: float) -> tuple[np.ndarray, np.ndarray]:
        # W(s', β − r): below the grid no return falls short (0); above it W grows with slope 1 and the mean is flat.
        shifted = index - round(reward)
        clipped = np.clip(shifted, 0, n - 1)
        return shortfall[state][clipped] + np.maximum(shifted - (n - 1), 0), mean[state][clipped]

    for k in reversed(range(env.max_steps)):
        for x, y in cells:
            # Prefer real moves over free off-grid stays when they tie (staying only wastes time).
            preferred = sorted(range(model.n_actions), key=lambda a: env.road_type(x, y, a) is None)
            q_short = np.zeros((model.n_actions, n))
            q_mean = np.zeros((model.n_actions, n))
            for action in range(model.n_actions):
                for prob, reward, child, done in model.outcomes((x, y, k), action):
                    if done:
                        q_short[action] += prob * np.maximum(betas - reward, 0.0)
                        q_mean[action] += prob * reward
                    else:
                        w, m = child_values(child, reward)
                        q_short[action] += prob * w
                        q_mean[action] += prob * (reward + m)
            chosen = _choose(q_short, q_mean, preferred)
            choice[(x, y, k)], shortfall[(x, y, k)], mean[(x, y, k)] = chosen, q_short[chosen, index], q_mean[chosen, index]
    root = model.initial
    # Achievable returns are integers in [-worst, top] and the objective is linear between integers.
    feasible = (betas >= -worst) & (betas <= top)
    objective = np.where(feasible, betas - shortfall[root] / alpha, -np.inf)
    j = int(np.flatnonzero(objective >= objective.max() - _TOL * (1 + abs(objective.max())))[-1])
    b = float(betas[j])

    def act(state: Any, ret: float) -> int:
        beta = round(b - ret) - lo
        return int(choice[state][min(max(beta, 0), n - 1)])

    return b, act


def _maze_closed_form(env: GuardedMazeDiscreteEnv, env_id: str, alpha: float) -> OptimalCVaR:
    """See :func:`optimal_cvar` for the argument."""
    route_long, route_short = _maze_routes(env)
    n_long, n_short = len(route_long) - 1, len(route_short) - 1
    if env.max_steps < n_long:
        raise NotImplementedError(f"the closed form needs max_steps >= {n_long} (the guard-avoiding route)")
    if env.step_penalty < 0 or env.goal_reward < 0:
        raise NotImplementedError("the closed form needs a non-negative step penalty and goal reward")

    def path_return(n_steps: int) -> float:
        return env.goal_reward + sum(env.step_reward(t) for t in range(1, n_steps + 1))

    long_return, short_base = path_return(n_long), path_return(n_short)
    if sum(env.step_reward(t) for t in range(1, env.max_steps + 1)) > long_return:
        raise NotImplementedError("the closed form assumes that never reaching the goal is worse than the long route")
    z = NormalDist().inv_cdf(alpha) if alpha < 1.0 else math.inf
    tail = -NormalDist().pdf(z) / alpha if alpha < 1.0 else 0.0  # CVaR_alpha of N(0, 1)
    short_cvar = short_base + env.guard_std * tail
    if long_return >= short_cvar:
        route, value, var, mean = route_long, long_return, long_return, long_return
    else:
        route, value, mean = route_short, short_cvar, short_base
        var = short_base + env.guard_std * z if alpha < 1.0 else short_base
    moves = {cell: MAZE_MOVES.index((nxt[0] - cell[0], nxt[1] - cell[1])) for cell, nxt in itertools.pairwise(route)}
    n_cols = env.n_cols

    def policy(obs: Any) -> int:
        cell = int(np.argmax(np.asarray(obs)[: env.n_rows * n_cols]))
        return moves.get(divmod(cell, n_cols), 0)

    return OptimalCVaR(env_id, alpha, float(value), float(var), float(mean), policy, None, float(var))


def _maze_routes(env: GuardedMazeDiscreteEnv) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """Shortest start-goal paths (breadth-first): one avoiding every guard cell, one unrestricted."""

    def bfs(avoid: frozenset) -> list[tuple[int, int]]:
        parent: dict[tuple[int, int], tuple[int, int] | None] = {env.start: None}
        queue = [env.start]
        for cell in queue:
            if cell == env.goal:
                break
            for dr, dc in MAZE_MOVES:
                nxt = (cell[0] + dr, cell[1] + dc)
                if env.is_free(*nxt) and nxt not in avoid and nxt not in parent:
                    parent[nxt] = cell
                    queue.append(nxt)
        if env.goal not in parent:
            raise NotImplementedError("the goal is unreachable")
        path, cell = [], env.goal
        while cell is not None:
            path.append(cell)
            cell = parent[cell]  # type: ignore[assignment]
        return path[::-1]

    return bfs(env.guards), bfs(frozenset())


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
    model, env = _model(env_id, env_kwargs)
    env.close()
    if isinstance(env.unwrapped, GuardedMazeDiscreteEnv):
        return _maze_closed_form(env.unwrapped, env_id, alpha)
    if isinstance(model, _BettingModel):
        b, act = _solve_betting(model, alpha)
    elif isinstance(model, _AutonomousVehicleModel):
        b, act = _solve_autonomous_vehicle(model, alpha)
    else:
        raise NotImplementedError(f"no exact solver for {env_id}")

    table: dict[bytes, int] = {}

    def probs(nodes: list[Node]) -> np.ndarray:
        # The optimal policy's own outcome tree, recording the action taken at each observation met on the way.
        rows = np.zeros((len(nodes), model.n_actions))
        for i, (state, ret) in enumerate(nodes):
            action = act(state, ret)
            rows[i, action] = 1.0
            table.setdefault(model.obs(state, ret).tobytes(), action)
        return rows

    dist = _enumerate(model, probs)
    policy = ExactPolicy(act, table, model.decode)
    return OptimalCVaR(env_id, alpha, dist.cvar(alpha), dist.var(alpha), dist.mean, policy, dist, b)


#: The table printed by ``python -m sb3_cvar.exact``: (env id, alpha, env keywords).
PAPER_SETTINGS: tuple[tuple[str, float, dict[str, Any]], ...] = (
    ("CappedBetting-v0", 0.2, {"win_prob": 0.8}),
    ("CappedBetting-v0", 0.2, {"win_prob": 0.88}),
    ("CappedAutonomousVehicle-v0", 0.05, {}),
    ("CappedAutonomousVehicle-v0", 0.2, {}),
    ("CappedGuardedMazeDiscrete-v0", 0.2, {}),
)


def main(argv: Sequence[str] | None = None) -> None:
    """Print the optimal static-CVaR values of the paper's finite benchmarks as a Markdown table."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.parse_args(argv)
    print("| environment | keywords | α | optimal CVaR_α | VaR_α | mean |")
    print("|---|---|---|---|---|---|")
    for env_id, alpha, kwargs in PAPER_SETTINGS:
        result = optimal_cvar(env_id, alpha, **kwargs)
        keywords = ", ".join(f"{k}={v}" for k, v in kwargs.items()) or "defaults"
        print(f"| {env_id} | {keywords} | {alpha:g} | {result.cvar:.4f} | {result.var:.4f} | {result.mean:.4f} |")


if __name__ == "__main__":
    main()
