"""The autonomous vehicle (``CappedAutonomousVehicle-v0``): its finite model, the exact optimal-CVaR and capped-return
programmes."""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable
from typing import Any

import numpy as np

from sb3_cvar.envs.autonomous_vehicle import MOVES as AV_MOVES
from sb3_cvar.envs.autonomous_vehicle import AutonomousVehicleEnv
from sb3_cvar.exact.model import TOL, FiniteModel, Node, Outcome, choose_actions

__all__ = ["AutonomousVehicleModel", "solve_autonomous_vehicle", "solve_capped_autonomous_vehicle"]


class AutonomousVehicleModel(FiniteModel):
    """
    The autonomous vehicle on (x, y, steps used): each road type's random cost, the goal bonus, the step limit.

    :param env: The unwrapped env (its parameters give the transitions).
    :param return_scale: The Σr feature's scale, ``None`` if the observation has none.
    """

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


def solve_autonomous_vehicle(model: AutonomousVehicleModel, alpha: float) -> tuple[float, Callable[[Hashable, float], int]]:
    """
    DP over (x, y, steps used) with the shortfall stored as a function of ``β = b − Σr`` on the integer grid.

    ``E[(b − R)^+]`` from augmented state (s, G) depends on ``b`` and ``G`` only through ``β = b − G``, so one array
    over β per core state replaces the (x, y, steps, cost) table: the whole DP costs a few thousand array operations.

    :param model: The autonomous vehicle's model.
    :param alpha: CVaR level in ``(0, 1]``.
    :return: The maximising threshold ``b`` and the optimal action ``act(state, G)``.
    """
    tables = _ShortfallTables(model, 0.0)
    # Achievable returns are integers in [-worst, top] and the objective is linear between integers.
    feasible = (tables.betas >= -tables.worst) & (tables.betas <= tables.top)
    objective = np.where(feasible, tables.betas - tables.shortfall[model.initial] / alpha, -np.inf)
    j = int(np.flatnonzero(objective >= objective.max() - TOL * (1 + abs(objective.max())))[-1])
    b = float(tables.betas[j])
    return b, tables.act(b)


def solve_capped_autonomous_vehicle(
    model: AutonomousVehicleModel, cap: float
) -> tuple[float, Callable[[Hashable, float], int]]:
    """
    ``max E[min(R, cap)]`` over policies, by :func:`solve_autonomous_vehicle`'s DP on the grid ``β ∈ frac(cap) + ℤ``.

    ``min(R, C) = C − (C − R)^+``, so maximising the capped return is minimising the shortfall below ``C``. Returns
    and Σr are integers, so every β met from the cap lies on that shifted grid. A cap outside ``±(worst + top)``
    (``worst`` = steps × the largest road cost, ``top`` = the goal reward's size: bounds of every return) is solved at
    the nearest bound, the same objective up to a constant (``min(R, C) = C`` below it, ``= R`` above it).

    :param model: The autonomous vehicle's model.
    :param cap: The (finite) cap ``C``.
    :return: The optimal ``E[min(R, cap)]`` and the optimal action ``act(state, G)``.
    """
    worst, top = _return_bounds(model.env)
    inside = min(max(cap, float(-worst - top)), float(worst + top))
    tables = _ShortfallTables(model, inside - math.floor(inside))
    shortfall = float(tables.shortfall[model.initial][tables.index(inside, 0.0)])
    return inside - shortfall + min(cap - inside, 0.0), tables.act(inside)


def _return_bounds(env: AutonomousVehicleEnv) -> tuple[int, int]:
    """
    :param env: The env (integer road costs and goal reward).
    :return: ``(worst, top)``: steps × the largest road cost and the goal reward's size (integers).
    :raises NotImplementedError: For non-integer road costs or goal reward.
    """
    rewards = np.concatenate([env.road_costs.ravel(), [env.goal_reward]])
    if not np.allclose(rewards, np.round(rewards)):
        raise NotImplementedError("the exact autonomous-vehicle solver needs integer road costs and goal reward")
    return int(env.max_steps * np.abs(env.road_costs).max()), int(abs(env.goal_reward))


class _ShortfallTables:
    """
    Backward induction of ``min E[(β − R)^+]`` for every β of the grid ``offset + ℤ`` (within the bounds needed)
    at once, per core state; ties between shortfall-optimal actions go to the higher expected return, then to
    real moves over free off-grid stays (:func:`~sb3_cvar.exact.model.choose_actions`).

    :param model: The autonomous vehicle's model.
    :param offset: The grid's fractional part, in ``[0, 1)``.
    """

    def __init__(self, model: AutonomousVehicleModel, offset: float) -> None:
        env = model.env
        self.worst, self.top = worst, top = _return_bounds(env)
        # β ranges over b − G with b and G achievable returns; children need one more reward of room on either side.
        self.lo = lo = -worst - 2 * top - worst - 1
        hi = 2 * top + 2 * worst + 1
        self.offset = offset
        self.betas = betas = np.arange(lo, hi + 1, dtype=np.float64) + offset
        self.n = n = betas.size
        index = np.arange(n)
        cells = [(x, y) for x in range(env.width) for y in range(env.height) if (x, y) != env.goal]
        self.shortfall: dict[Hashable, np.ndarray] = {}
        self.choice: dict[Hashable, np.ndarray] = {}
        shortfall, choice = self.shortfall, self.choice
        mean: dict[Hashable, np.ndarray] = {}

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
                chosen = choose_actions(q_short, q_mean, preferred)
                choice[(x, y, k)] = chosen
                shortfall[(x, y, k)], mean[(x, y, k)] = q_short[chosen, index], q_mean[chosen, index]

    def index(self, b: float, ret: float) -> int:
        """
        :param b: The threshold (on the grid: ``b − offset`` an integer).
        :param ret: The return so far (an integer, up to float noise).
        :return: The grid index of ``β = b − ret``, clipped to the grid.
        """
        return min(max(round(b - self.offset - ret) - self.lo, 0), self.n - 1)

    def act(self, b: float) -> Callable[[Hashable, float], int]:
        """
        :param b: The threshold (on the grid).
        :return: ``act(state, G)``: the action minimising ``E[(b − R)^+]`` in augmented state ``(state, G)``.
        """

        def act(state: Any, ret: float) -> int:
            return int(self.choice[state][self.index(b, ret)])

        return act
