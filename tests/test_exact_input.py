"""The exact solver refuses what it cannot honour (issue 10, item 5): gym.make keywords it does not model,
actions out of range and invalid probability vectors."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from sb3_cvar.exact import optimal_cvar, return_distribution

BET = "CappedBetting-v0"
AV = "CappedAutonomousVehicle-v0"


def test_max_episode_steps_shorter_than_the_horizon_is_refused() -> None:
    message = r"max_episode_steps=2 would truncate CappedBetting-v0's episodes.*n_rounds=2"
    with pytest.raises(ValueError, match=message):
        return_distribution(BET, lambda o: 4, max_episode_steps=2)  # used to give the 6-round mean, 61.23
    with pytest.raises(ValueError, match=r"max_episode_steps=2.*max_steps=2"):
        optimal_cvar(AV, 0.2, max_episode_steps=2)
    with pytest.raises(ValueError, match="max_episode_steps=3"):
        optimal_cvar("CappedGuardedMazeDiscrete-v0", 0.2, max_episode_steps=3)


def test_the_suggested_horizon_matches_monte_carlo() -> None:
    exact = return_distribution(BET, lambda o: 4, n_rounds=2).mean
    env = gym.make(BET, max_episode_steps=2)
    rng_returns = []
    for seed in range(4000):
        env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            _, reward, terminated, truncated, _ = env.step(4)
            total += float(reward)
            done = terminated or truncated
        rng_returns.append(total)
    assert abs(np.mean(rng_returns) - exact) < 4 * np.std(rng_returns) / np.sqrt(len(rng_returns))


def test_a_time_limit_that_cannot_bind_is_accepted() -> None:
    assert return_distribution(BET, lambda o: 4, max_episode_steps=6).mean == pytest.approx(
        return_distribution(BET, lambda o: 4).mean
    )


@pytest.mark.parametrize("action", [-1, 9, 2.5, np.nan, "a", True])
def test_actions_out_of_range_are_refused(action: Any) -> None:
    with pytest.raises(ValueError, match=r"an action must be an integer in 0\.\.8"):
        return_distribution(BET, lambda o: action)


def test_integer_valued_actions_are_accepted() -> None:
    expected = return_distribution(BET, lambda o: 8).mean
    for action in (np.int64(8), 8.0, np.array([8])):
        assert return_distribution(BET, lambda o, a=action: a).mean == pytest.approx(expected)
    assert expected != return_distribution(BET, lambda o: 0).mean


@pytest.mark.parametrize(
    ("probs", "problem"),
    [
        (np.zeros(9), "sums to 0"),
        (np.full(9, -1 / 9), "has negative entries"),
        (np.r_[np.full(8, 0.1), np.nan], "has non-finite entries"),
        (np.full(8, 1 / 8), r"has shape \(8,\), not \(9,\)"),
        (np.full(10, 0.1), r"has shape \(10,\), not \(9,\)"),
        (np.r_[-0.5, 1.5, np.zeros(7)], "has negative entries"),
    ],
)
def test_invalid_probability_vectors_are_refused(probs: np.ndarray, problem: str) -> None:
    with pytest.raises(ValueError, match=f"which {problem}"):
        return_distribution(BET, lambda o: probs)


def test_valid_probability_vectors() -> None:
    uniform = return_distribution(BET, lambda o: np.ones(9))  # normalised
    assert uniform.mean == pytest.approx(return_distribution(BET, lambda o: np.full((1, 9), 1 / 9)).mean)
    assert uniform.probs.sum() == pytest.approx(1.0)
    one_hot = np.eye(9)[3]
    assert return_distribution(BET, lambda o: one_hot).mean == pytest.approx(return_distribution(BET, lambda o: 3).mean)
