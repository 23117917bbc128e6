"""The betting game (``CappedBetting-v0``): its finite model and the exact optimal-CVaR and capped-return programmes."""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Any

import numpy as np

from sb3_cvar.envs.betting import BettingEnv
from sb3_cvar.exact.model import TOL, FiniteModel, Node, Outcome, choose_actions, round_key

__all__ = ["BettingModel", "solve_betting", "solve_capped_betting"]


class BettingModel(FiniteModel):
    """
    The betting game on (round, wealth): each bet wins with ``win_prob``; the wealth already is the return.

    :param env: The unwrapped env (its parameters give the transitions).
    :param return_scale: The Σr feature's scale, ``None`` if the observation has none.
    """

    def __init__(self, env: BettingEnv, return_scale: float | None) -> None:
        super().__init__(return_scale)
        self.env = env
        self.n_actions = env.n_bet_levels
        self.initial = (0, env.initial_wealth)

    def state_key(self, state: Any) -> Hashable:
        t, wealth = state
        return t, round_key(wealth)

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


def _reachable_layers(model: BettingModel) -> tuple[list[dict[Hashable, Hashable]], dict[float, float]]:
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
                        finals[round_key(child[1] - w0)] = child[1] - w0
                    else:
                        nxt.setdefault(model.state_key(child), child)
        layers.append(nxt)
    return layers, finals


def solve_betting(model: BettingModel, alpha: float) -> tuple[float, Callable[[Hashable, float], int]]:
    """
    DP over (t, wealth); the state determines Σr = wealth − initial wealth, so no return dimension is needed.

    Pass 1 computes ``min E[(b − R)^+]`` for every candidate ``b`` at once (one vector per state) to find the best
    ``b``; pass 2 redoes the DP for that ``b`` alone, breaking ties between shortfall-optimal actions.

    :param model: The betting game's model.
    :param alpha: CVaR level in ``(0, 1]``.
    :return: The maximising threshold ``b`` and the optimal action ``act(state, G)``.
    """
    w0 = model.env.initial_wealth
    layers, finals = _reachable_layers(model)
    # Never betting returns 0 surely, so the optimum is >= 0; the objective at b is <= b, so b* >= 0.
    bs = np.array(sorted(v for v in finals.values() if v >= -TOL))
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
    b = float(bs[int(np.flatnonzero(objective >= objective.max() - TOL * (1 + abs(objective.max())))[-1])])

    choice, _ = _threshold_policy(model, layers, b)
    return b, _table_act(model, choice)


def solve_capped_betting(model: BettingModel, cap: float) -> tuple[float, Callable[[Hashable, float], int]]:
    """
    ``max E[min(R, cap)]`` over policies, by the same backward induction as :func:`solve_betting`'s pass 2.

    ``min(R, C) = C − (C − R)^+``, so maximising the capped return is minimising the shortfall below ``C``. A cap
    outside the range of returns, ``[−initial_wealth, max_wealth − initial_wealth]``, is solved at the nearest end
    of that range (the same objective up to a constant: ``min(R, C) = C`` below it, ``= R`` above it).

    :param model: The betting game's model.
    :param cap: The (finite) cap ``C``.
    :return: The optimal ``E[min(R, cap)]`` and the optimal action ``act(state, G)``.
    """
    w0 = model.env.initial_wealth
    inside = min(max(cap, -w0), model.env.max_wealth - w0)
    layers, _ = _reachable_layers(model)
    choice, (shortfall, _) = _threshold_policy(model, layers, inside)
    return inside - shortfall + min(cap - inside, 0.0), _table_act(model, choice)


def _threshold_policy(
    model: BettingModel, layers: list[dict[Hashable, Hashable]], b: float
) -> tuple[dict[Hashable, int], tuple[float, float]]:
    """
    Backward induction of ``min E[(b − R)^+]`` for one threshold ``b``, over the reachable states of every round.

    Ties between shortfall-optimal actions go to the higher expected return, then to the smaller bet
    (:func:`~sb3_cvar.exact.model.choose_actions` with the actions in index order).

    :param model: The betting game's model.
    :param layers: The reachable states per round (from :func:`_reachable_layers`).
    :param b: The threshold.
    :return: The chosen action per state key, and the initial state's (shortfall, expected return) under them.
    """
    w0 = model.env.initial_wealth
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
            pick = int(choose_actions(q_short, q_mean, range(model.n_actions))[0])
            choice[skey], value[skey] = pick, (float(q_short[pick, 0]), float(q_mean[pick, 0]))
    return choice, value[model.state_key(model.initial)]


def _table_act(model: BettingModel, choice: dict[Hashable, int]) -> Callable[[Hashable, float], int]:
    """
    :param model: The betting game's model.
    :param choice: The action per reachable state key.
    :return: ``act(state, G)``: the table's action, for a state off the reachable grid (a decoded observation) the
        action of the nearest wealth in that round.
    """

    def act(state: Any, ret: float) -> int:
        key = model.state_key(state)
        if key not in choice:
            t, wealth = state
            key = min((k for k in choice if k[0] == t), key=lambda k: abs(k[1] - wealth))  # type: ignore[index]
        return choice[key]

    return act
