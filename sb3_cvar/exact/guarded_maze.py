"""The discrete Guarded Maze (``CappedGuardedMazeDiscrete-v0``): its optimal CVaR in closed form (Gaussian guard noise).

The argument that no policy does better is in :func:`sb3_cvar.exact.optimal_cvar`'s docstring.
"""

from __future__ import annotations

import itertools
import math
from statistics import NormalDist
from typing import Any

import numpy as np

from sb3_cvar.envs.guarded_maze_discrete import MOVES as MAZE_MOVES
from sb3_cvar.envs.guarded_maze_discrete import GuardedMazeDiscreteEnv
from sb3_cvar.exact.solution import OptimalCVaR

__all__ = ["maze_closed_form", "maze_routes"]


def maze_closed_form(env: GuardedMazeDiscreteEnv, env_id: str, alpha: float) -> OptimalCVaR:
    """
    The optimal CVaR of the discrete Guarded Maze: the better of its two routes (see
    :func:`sb3_cvar.exact.optimal_cvar` for the argument).

    :param env: The unwrapped env.
    :param env_id: Its id (recorded in the result).
    :param alpha: CVaR level in ``(0, 1]``.
    :return: The optimal value and the route-following policy (no finite distribution).
    """
    route_long, route_short = maze_routes(env)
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


def maze_routes(env: GuardedMazeDiscreteEnv) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """
    Shortest start-goal paths (breadth-first): one avoiding every guard cell, one unrestricted.

    :param env: The unwrapped env.
    :return: ``(guard-avoiding route, shortest route)``, each a list of cells from start to goal.
    """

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
