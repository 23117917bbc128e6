"""Exact static-CVaR solvers agree with brute force, Monte Carlo and the paper's reference values."""

from __future__ import annotations

import itertools
import math
from statistics import NormalDist

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from stable_baselines3 import PPO

import sb3_cvar  # noqa: F401  (registers the environments)
from sb3_cvar.common.risk import cvar
from sb3_cvar.exact import distribution_cvar, distribution_var, optimal_cvar, return_distribution

BET, AV, MAZE = "CappedBetting-v0", "CappedAutonomousVehicle-v0", "CappedGuardedMazeDiscrete-v0"


# ---------------------------------------------------------------------------------------------------------------
# Brute force: every deterministic history-dependent policy, with transitions written out from the spec
# ---------------------------------------------------------------------------------------------------------------


def achievable_distributions(node, actions, step) -> list[tuple]:
    """All return distributions (sorted tuples of (return, prob)) of deterministic history-dependent policies."""
    found = set()
    for action in actions(node):
        per_outcome = []
        for prob, reward, child, done in step(node, action):
            if done:
                per_outcome.append([((reward, prob),)])
            else:
                per_outcome.append(
                    [tuple((reward + r, prob * p) for r, p in d) for d in achievable_distributions(child, actions, step)]
                )
        for combo in itertools.product(*per_outcome):
            merged: dict[float, float] = {}
            for atoms in combo:
                for r, p in atoms:
                    merged[round(r, 9)] = merged.get(round(r, 9), 0.0) + p
            found.add(tuple(sorted((r, round(p, 12)) for r, p in merged.items())))
    return list(found)


def best_cvar(dists, alpha) -> float:
    return max(distribution_cvar([r for r, _ in d], [p for _, p in d], alpha) for d in dists)


def betting_step(win_prob, levels, rounds):
    def step(node, action):
        t, wealth = node
        bet = wealth * action / (levels - 1)
        out = []
        for prob, sign in ((win_prob, 1), (1 - win_prob, -1)):
            new = wealth + sign * bet
            out.append((prob, sign * bet, (t + 1, new), t + 1 == rounds or new <= 0))
        return out

    return step


@pytest.mark.parametrize(("win_prob", "levels", "rounds"), [(0.8, 3, 2), (0.6, 3, 3), (0.8, 5, 2), (0.88, 3, 3)])
@pytest.mark.parametrize("alpha", [0.1, 0.2, 0.5])
def test_betting_optimum_matches_brute_force(win_prob, levels, rounds, alpha):
    dists = achievable_distributions((0, 16.0), lambda node: range(levels), betting_step(win_prob, levels, rounds))
    result = optimal_cvar(BET, alpha, win_prob=win_prob, n_bet_levels=levels, n_rounds=rounds)
    assert result.cvar == pytest.approx(best_cvar(dists, alpha), abs=1e-9)


ROADS = {"horizontal_roads": [[0], [2]], "vertical_roads": [[1, 3]]}
COSTS = ((1, 2, 18), (2, 4, 13), (4, 5, 11), (7, 7, 8))


def av_step(goal_reward, max_steps):
    moves = ((0, 1), (1, 0), (0, -1), (-1, 0))

    def road(x, y, a):
        dx, dy = moves[a]
        nx, ny = x + dx, y + dy
        if not (0 <= nx < 2 and 0 <= ny < 2):
            return None
        return ROADS["horizontal_roads"][y][0] if dy == 0 else ROADS["vertical_roads"][0][x]

    def step(node, action):
        x, y, k = node
        kind = road(x, y, action)
        if kind is None:
            return [(1.0, 0.0, (x, y, k + 1), k + 1 == max_steps)]
        nx, ny = x + moves[action][0], y + moves[action][1]
        goal = (nx, ny) == (1, 1)
        return [
            (p, -c + goal_reward * goal, (nx, ny, k + 1), goal or k + 1 == max_steps)
            for p, c in zip((0.4, 0.3, 0.3), COSTS[kind], strict=False)
        ]

    return step


@pytest.mark.parametrize(
    ("goal_reward", "max_steps", "alpha"),
    [*itertools.product([10.0, 25.0], [2], [0.05, 0.2, 0.6]), (14.0, 3, 0.2)],
)
def test_autonomous_vehicle_optimum_matches_brute_force(goal_reward, max_steps, alpha):
    step = av_step(goal_reward, max_steps)
    if max_steps == 3:
        # Three steps of four actions is too many policies; the first step's off-grid stays are equivalent to a
        # 2-step problem, so enumerate only real first moves and still allow anything afterwards.
        dists = []
        for first in (0, 1):
            dists += achievable_distributions((0, 0, 0), lambda n, f=first: [f] if n[2] == 0 else range(4), step)
    else:
        dists = achievable_distributions((0, 0, 0), lambda node: range(4), step)
    result = optimal_cvar(AV, alpha, width=2, height=2, goal_reward=goal_reward, max_steps=max_steps, **ROADS)
    if max_steps == 3:
        assert result.cvar >= best_cvar(dists, alpha) - 1e-9
    else:
        assert result.cvar == pytest.approx(best_cvar(dists, alpha), abs=1e-9)


# ---------------------------------------------------------------------------------------------------------------
# The paper's values and the exact distributions of scripted policies
# ---------------------------------------------------------------------------------------------------------------


def test_betting_all_in_and_never_bet():
    all_in = return_distribution(BET, lambda obs: 8)
    assert all_in.cvar(0.2) == pytest.approx(-16.0)
    assert all_in.values[0] == -16.0 and all_in.probs[0] == pytest.approx(1 - 0.8**4)  # 4 wins reach the 256 ceiling
    never = return_distribution(BET, lambda obs: 0)
    np.testing.assert_array_equal(never.values, [0.0])
    assert never.cvar(0.2) == 0.0


def test_autonomous_vehicle_optimum_is_the_all_lane_route():
    result = optimal_cvar(AV, 0.05)
    lane = return_distribution(AV, lambda obs: 0 if obs[1] < 1.0 else 1)
    assert result.var == 27.0
    assert result.cvar == pytest.approx(lane.cvar(0.05))


@pytest.mark.parametrize(("env_id", "alpha", "kwargs"), [(BET, 0.2, {}), (BET, 0.2, {"win_prob": 0.88}), (AV, 0.2, {})])
def test_optimal_policy_reproduces_its_value_from_observations(env_id, alpha, kwargs):
    result = optimal_cvar(env_id, alpha, **kwargs)
    dist = return_distribution(env_id, result.policy, **kwargs)
    assert dist.cvar(alpha) == pytest.approx(result.cvar, abs=1e-9)
    assert dist.var(alpha) == pytest.approx(result.var) and dist.mean == pytest.approx(result.mean)
    # The optimum beats the simple reference policies.
    assert result.cvar >= return_distribution(env_id, lambda obs: 0, **kwargs).cvar(alpha) - 1e-9


def monte_carlo(env_id, policy, n, **kwargs) -> np.ndarray:
    env = gym.make(env_id, **kwargs)
    returns = np.empty(n)
    for i in range(n):
        obs, _ = env.reset(seed=i)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(policy(obs))
            total += float(reward)
            done = terminated or truncated
        returns[i] = total
    return returns


def assert_same_distribution(sample: np.ndarray, dist) -> None:
    n = sample.size
    assert sample.mean() == pytest.approx(dist.mean, abs=5 * sample.std() / np.sqrt(n) + 1e-9)
    assert set(np.round(sample, 6)) <= set(np.round(dist.values, 6))
    for value, prob in zip(dist.values, dist.probs, strict=False):  # each atom's frequency within 5 standard errors
        assert np.mean(np.isclose(sample, value)) == pytest.approx(prob, abs=5 * math.sqrt(prob * (1 - prob) / n) + 1e-3)


def test_monte_carlo_of_a_return_dependent_policy_matches_return_distribution():
    # Bet half while behind or even, a quarter while ahead: uses wealth, i.e. the running return.
    policy = lambda obs: 4 if obs[0] * 256 <= 16 else 2  # noqa: E731
    assert_same_distribution(monte_carlo(BET, policy, 2000), return_distribution(BET, policy))
    # AV: take the highway while the running return is above -10, else the lanes.
    av_policy = lambda obs: (1 if obs[0] < 1 else 0) if obs[2] * 256 > -10 and obs[1] == 0 else (0 if obs[1] < 1 else 1)  # noqa: E731
    assert_same_distribution(monte_carlo(AV, av_policy, 1500), return_distribution(AV, av_policy))


def test_return_distribution_of_an_untrained_ppo_model_matches_its_monte_carlo():
    env = gym.make(BET, n_rounds=3)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, policy_kwargs={"net_arch": [8]}, seed=0, device="cpu")
    dist = return_distribution(BET, model, n_rounds=3)
    model.set_random_seed(1)
    sample = monte_carlo(BET, lambda obs: int(model.predict(obs, deterministic=False)[0]), 1000, n_rounds=3)
    assert sample.mean() == pytest.approx(dist.mean, abs=5 * sample.std() / np.sqrt(sample.size))
    # Kolmogorov–Smirnov distance to the exact CDF below the 1% critical value.
    exact_cdf = np.cumsum(dist.probs)
    empirical_cdf = np.searchsorted(np.sort(sample), dist.values + 1e-9, side="right") / sample.size
    assert np.max(np.abs(empirical_cdf - exact_cdf)) < 1.63 / np.sqrt(sample.size)
    greedy = return_distribution(BET, model, deterministic=True, n_rounds=3)
    sample = monte_carlo(BET, lambda obs: int(model.predict(obs, deterministic=True)[0]), 300, n_rounds=3)
    assert sample.mean() == pytest.approx(greedy.mean, abs=5 * sample.std() / np.sqrt(sample.size) + 1e-9)


def test_return_distribution_of_a_masked_model_uses_the_envs_action_masks():
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_cvar import MaskableCappedPPO
    from sb3_cvar.callbacks import evaluate_returns

    kwargs = {"max_steps": 8}
    env = make_vec_env(AV, n_envs=8, seed=3, env_kwargs=kwargs)
    model = MaskableCappedPPO("MlpPolicy", env, n_steps=64, batch_size=64, policy_kwargs={"net_arch": [8]}, seed=0)
    dist = return_distribution(AV, model, **kwargs)
    sample, _ = evaluate_returns(model, env, 2000)  # the env's own masks, step by step
    exact_cdf = np.cumsum(dist.probs)
    empirical_cdf = np.searchsorted(np.sort(sample), dist.values + 1e-9, side="right") / sample.size
    assert np.max(np.abs(empirical_cdf - exact_cdf)) < 1.63 / np.sqrt(sample.size)
    # The same network without masks waits off the grid (return 0 in some episodes): a different distribution.
    unmasked = return_distribution(AV, lambda obs: _unmasked_probs(model, obs), **kwargs)
    assert abs(unmasked.mean - dist.mean) > 0.5


def _unmasked_probs(model, obs: np.ndarray) -> np.ndarray:
    tensor = model.policy.obs_to_tensor(obs)[0]
    return model.policy.get_distribution(tensor).distribution.probs.detach().numpy()[0]


# ---------------------------------------------------------------------------------------------------------------
# The discrete guarded maze: closed form against Monte Carlo
# ---------------------------------------------------------------------------------------------------------------


def test_maze_closed_form_is_the_long_route_at_alpha_02():
    result = optimal_cvar(MAZE, 0.2)
    assert (result.cvar, result.var, result.mean) == (-4.0, -4.0, -4.0)
    sample = monte_carlo(MAZE, result.policy, 20)
    np.testing.assert_array_equal(sample, -4.0)


def test_maze_closed_form_short_route_matches_monte_carlo():
    alpha = 0.9  # 4 - 30 phi(z_0.9) / 0.9 = -1.85 > -4: the short route wins
    result = optimal_cvar(MAZE, alpha)
    z = NormalDist().inv_cdf(alpha)
    assert result.cvar == pytest.approx(4 - 30 * NormalDist().pdf(z) / alpha)
    assert result.var == pytest.approx(4 + 30 * z) and result.mean == 4.0
    sample = monte_carlo(MAZE, result.policy, 4000)
    assert cvar(sample, alpha) == pytest.approx(result.cvar, abs=1.5)
    # A policy that enters the guard cell three times does worse (extra zero-mean noise lowers CVaR).
    detour = [0, 0, 0, 0, 2, 0, 2, 0, 3]
    env = gym.make(MAZE)
    loops = []
    for seed in range(4000):
        env.reset(seed=seed)
        loops.append(sum(float(env.step(a)[1]) for a in detour))
    assert cvar(loops, alpha) < result.cvar


# ---------------------------------------------------------------------------------------------------------------
# Identities of the distribution risk measures
# ---------------------------------------------------------------------------------------------------------------

atoms = st.lists(st.tuples(st.integers(-50, 50), st.integers(1, 20)), min_size=1, max_size=8)


@settings(max_examples=200, deadline=None)
@given(atoms=atoms, alpha=st.floats(0.01, 1.0))
def test_distribution_cvar_is_the_rockafellar_uryasev_maximum(atoms, alpha):
    values = np.array([v for v, _ in atoms], dtype=float)
    probs = np.array([w for _, w in atoms], dtype=float)
    probs /= probs.sum()
    ru = max(b - np.dot(probs, np.maximum(b - values, 0.0)) / alpha for b in values)
    assert distribution_cvar(values, probs, alpha) == pytest.approx(ru, abs=1e-9)
    assert distribution_cvar(values, probs, alpha) <= distribution_var(values, probs, alpha) + 1e-9


@settings(max_examples=200, deadline=None)
@given(sample=st.lists(st.integers(-100, 100), min_size=1, max_size=30), k=st.integers(1, 30))
def test_distribution_cvar_matches_the_sample_estimator_on_equal_weights(sample, k):
    alpha = min(k, len(sample)) / len(sample)  # alpha * n an integer: both definitions coincide
    probs = np.full(len(sample), 1 / len(sample))
    assert distribution_cvar(sample, probs, alpha) == pytest.approx(cvar(sample, alpha), abs=1e-9)
