"""The exact capped-return solver (:func:`sb3_cvar.exact.capped_optimum`): Return Capping's objective
``max E[min(R, C)]`` at a fixed cap, against brute force, its own distribution and the paper's fixed-point result."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from sb3_cvar.exact import (
    CappedOptimum,
    ExactPolicy,
    ReturnDistribution,
    capped_optimum,
    optimal_cvar,
    return_distribution,
)

BET, AV = "CappedBetting-v0", "CappedAutonomousVehicle-v0"
ALPHA = 0.2


def test_capped_mean_is_the_mean_of_the_returns_capped_at_c() -> None:
    dist = ReturnDistribution(np.array([-1.0, 2.0, 5.0]), np.array([0.2, 0.3, 0.5]))
    # -1 * 0.2 + 2 * 0.3 + min(5, 3) * 0.5 = 1.9; a cap above every return gives the mean, one below all gives it.
    assert dist.capped_mean(3.0) == pytest.approx(1.9)
    assert dist.capped_mean(10.0) == pytest.approx(dist.mean) == pytest.approx(2.9)
    assert dist.capped_mean(-4.0) == pytest.approx(-4.0)


# ---------------------------------------------------------------------------------------------------------------
# The paper's result: at C = VaR_α(π*) the capped optimum is CVaR-optimal
# ---------------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def at_optimal_var() -> dict[float, tuple[Any, CappedOptimum]]:
    """Per win probability: the exact CVaR optimum of the paper's betting game and the capped optimum at its VaR."""
    found = {}
    for win_prob in (0.8, 0.88):
        optimum = optimal_cvar(BET, ALPHA, win_prob=win_prob)
        found[win_prob] = optimum, capped_optimum(BET, optimum.var, win_prob=win_prob)
    return found


@pytest.mark.parametrize("win_prob", [0.8, 0.88])
def test_capped_optimum_at_the_optimal_var_is_cvar_optimal(at_optimal_var, win_prob: float) -> None:
    optimum, capped = at_optimal_var[win_prob]
    assert capped.cap == optimum.var
    assert capped.distribution.cvar(ALPHA) == pytest.approx(optimum.cvar, abs=1e-9)
    # π* itself is capped-optimal there (Rockafellar–Uryasev: b − E(b − R)^+/α is maximal at (VaR(π*), π*)).
    assert capped.capped_value == pytest.approx(optimum.distribution.capped_mean(optimum.var), abs=1e-9)
    assert capped.capped_value == pytest.approx(capped.distribution.capped_mean(capped.cap), abs=1e-9)


# ---------------------------------------------------------------------------------------------------------------
# The DP's value is the capped mean of the policy it returns, and that policy works through return_distribution
# ---------------------------------------------------------------------------------------------------------------

SMALL_BET = {"win_prob": 0.7, "n_rounds": 3, "n_bet_levels": 5}
SMALL_AV = {
    "width": 2,
    "height": 2,
    "goal_reward": 14.0,
    "max_steps": 3,
    "horizontal_roads": [[0], [2]],
    "vertical_roads": [[1, 3]],
}


@pytest.mark.parametrize(
    ("env_id", "kwargs", "cap"),
    [
        *((BET, SMALL_BET, cap) for cap in (-30.0, -16.0, 0.0, 3.5, 10.0, 24.0, 57.0, 240.0, 1e6)),
        *((AV, SMALL_AV, cap) for cap in (-100.0, -7.0, 0.0, 2.5, 3.0, 6.25, 9.9, 14.0, 100.0)),
    ],
)
def test_capped_value_is_the_capped_mean_of_its_distribution(env_id: str, kwargs: dict, cap: float) -> None:
    result = capped_optimum(env_id, cap, **kwargs)
    dist = result.distribution
    assert dist.probs.sum() == pytest.approx(1.0)
    assert result.capped_value == pytest.approx(dist.capped_mean(cap), rel=1e-12, abs=1e-9)
    assert isinstance(result.policy, ExactPolicy)
    again = return_distribution(env_id, result.policy, **kwargs)
    np.testing.assert_allclose(again.values, dist.values)
    np.testing.assert_allclose(again.probs, dist.probs)


def test_optimal_var_cap_with_the_optimal_cvar_threshold_gives_its_policy() -> None:
    """At ``cap = b`` (optimal_cvar's threshold) the two solvers run the same backward induction."""
    optimum = optimal_cvar(BET, ALPHA, **SMALL_BET)
    capped = capped_optimum(BET, optimum.b, **SMALL_BET)
    np.testing.assert_array_equal(capped.distribution.values, optimum.distribution.values)
    np.testing.assert_array_equal(capped.distribution.probs, optimum.distribution.probs)


# ---------------------------------------------------------------------------------------------------------------
# Brute force: every deterministic policy of a tiny betting game; expectimax over the AV's full history tree
# ---------------------------------------------------------------------------------------------------------------


def betting_spec(win_prob: float, levels: int, rounds: int, max_wealth: float, end_at_max: bool) -> Callable:
    """The betting game's transitions written out from the env's docstring (start wealth 16)."""

    def step(state: tuple[int, float], action: int) -> list[tuple[float, tuple[int, float], bool]]:
        t, wealth = state
        bet = min(wealth * action / (levels - 1), max_wealth - wealth)
        out = []
        for prob, new in ((win_prob, wealth + bet), (1 - win_prob, wealth - bet)):
            done = t + 1 == rounds or new <= 0 or (end_at_max and new >= max_wealth)
            out.append((prob, (t + 1, new), done))
        return out

    return step


def all_policy_distributions(step: Callable, levels: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The final-return distribution of every deterministic policy on the reachable (round, wealth) states."""
    start = (0, 16.0)
    states, frontier = [start], [start]
    while frontier:
        nxt = []
        for state in frontier:
            for action in range(levels):
                for _, child, done in step(state, action):
                    if not done and child not in states:
                        states.append(child)
                        nxt.append(child)
        frontier = nxt
    dists = []
    for actions in itertools.product(range(levels), repeat=len(states)):
        policy = dict(zip(states, actions, strict=True))
        atoms: dict[float, float] = {}
        stack = [(start, 1.0)]
        while stack:
            state, mass = stack.pop()
            for prob, child, done in step(state, policy[state]):
                if mass * prob == 0.0:
                    continue
                if done:
                    atoms[child[1] - 16.0] = atoms.get(child[1] - 16.0, 0.0) + mass * prob
                else:
                    stack.append((child, mass * prob))
        values = np.array(sorted(atoms))
        dists.append((values, np.array([atoms[v] for v in values])))
    return dists


@pytest.mark.parametrize(
    ("win_prob", "levels", "rounds", "max_wealth", "end_at_max"),
    [(0.8, 3, 2, 256.0, False), (0.6, 3, 2, 30.0, True), (0.88, 2, 3, 256.0, False), (0.7, 3, 2, 28.0, False)],
)
def test_capped_optimum_matches_brute_force_over_all_policies(win_prob, levels, rounds, max_wealth, end_at_max) -> None:
    dists = all_policy_distributions(betting_spec(win_prob, levels, rounds, max_wealth, end_at_max), levels)
    kwargs = {
        "win_prob": win_prob,
        "n_bet_levels": levels,
        "n_rounds": rounds,
        "max_wealth": max_wealth,
        "end_at_max_wealth": end_at_max,
    }
    for cap in (-20.0, 0.0, 3.0, 8.0, 12.5, 16.0, 30.0, 48.0, 1000.0):
        result = capped_optimum(BET, cap, **kwargs)
        scores = np.array([ReturnDistribution(v, p).capped_mean(cap) for v, p in dists])
        assert result.capped_value == pytest.approx(scores.max(), abs=1e-9), cap
        # Ties go to the higher mean: the solver's policy has the largest mean among the capped-optimal ones.
        best_mean = max(float(v @ p) for (v, p), s in zip(dists, scores, strict=True) if s >= scores.max() - 1e-9)
        assert result.distribution.mean == pytest.approx(best_mean, abs=1e-9), cap


def av_capped_expectimax(cap: float, goal_reward: float, max_steps: int) -> float:
    """max E[min(R, cap)] over history-dependent policies of the 2 × 2 AV, by expectimax over its whole tree."""
    moves = ((0, 1), (1, 0), (0, -1), (-1, 0))
    costs = ((1, 2, 18), (2, 4, 13), (4, 5, 11), (7, 7, 8))  # the env's default road costs, w.p. 0.4 / 0.3 / 0.3

    def value(x: int, y: int, k: int, ret: float) -> float:
        best = -math.inf
        for dx, dy in moves:
            nx, ny = x + dx, y + dy
            if not (0 <= nx < 2 and 0 <= ny < 2):  # off the grid: stay, no cost
                outcomes, (nx, ny), goal = [(1.0, 0.0)], (x, y), False
            else:
                kind = SMALL_AV["horizontal_roads"][y][0] if dy == 0 else SMALL_AV["vertical_roads"][0][x]
                goal = (nx, ny) == (1, 1)
                outcomes = [(p, -c + goal_reward * goal) for p, c in zip((0.4, 0.3, 0.3), costs[kind], strict=True)]
            total = 0.0
            for p, reward in outcomes:
                if goal or k + 1 == max_steps:
                    total += p * min(ret + reward, cap)
                else:
                    total += p * value(nx, ny, k + 1, ret + reward)
            best = max(best, total)
        return best

    return value(0, 0, 0, 0.0)


@pytest.mark.parametrize("cap", [-40.0, -3.5, 0.0, 0.5, 2.25, 3.0, 6.7, 9.0, 13.999, 30.0])
def test_autonomous_vehicle_capped_optimum_matches_expectimax(cap: float) -> None:
    """Fractional caps too: the DP then runs on the grid β ∈ frac(cap) + ℤ."""
    result = capped_optimum(AV, cap, **SMALL_AV)
    expected = av_capped_expectimax(cap, SMALL_AV["goal_reward"], SMALL_AV["max_steps"])
    assert result.capped_value == pytest.approx(expected, abs=1e-9)


# ---------------------------------------------------------------------------------------------------------------
# Input checks
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cap", [math.nan, math.inf, -math.inf, np.float64("nan"), "10", None, True, [10.0], np.array(1.0)])
def test_a_cap_that_is_not_a_finite_number_is_refused(cap: Any) -> None:
    with pytest.raises(ValueError, match=r"cap must be a finite real number \(any value in \(-inf, inf\)\), got "):
        capped_optimum(BET, cap)


@pytest.mark.parametrize("cap", [np.float32(3.5), np.int64(3), 3])
def test_numpy_and_integer_caps_are_accepted(cap: Any) -> None:
    result = capped_optimum(BET, cap, **SMALL_BET)
    assert type(result.cap) is float
    assert result.capped_value == pytest.approx(capped_optimum(BET, float(cap), **SMALL_BET).capped_value)


def test_envs_without_a_finite_model_are_refused() -> None:
    with pytest.raises(NotImplementedError, match="supported: CappedBetting-v0, CappedAutonomousVehicle-v0"):
        capped_optimum("CappedGuardedMazeDiscrete-v0", 0.0)


def test_env_keyword_checks_still_apply() -> None:
    with pytest.raises(ValueError, match=r"max_episode_steps=2 would truncate"):
        capped_optimum(BET, 10.0, max_episode_steps=2)
    with pytest.raises(ValueError, match=r"win_prob must be in \[0, 1\]"):
        capped_optimum(BET, 10.0, win_prob=1.5)


def test_the_result_is_frozen() -> None:
    result = capped_optimum(BET, 10.0, **SMALL_BET)
    with pytest.raises(AttributeError):
        result.cap = 5.0  # type: ignore[misc]
