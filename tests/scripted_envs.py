"""Small deterministic environments whose episode returns are known in advance, for testing the bookkeeping."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

#: Four env copies' scripts with episodes of different lengths (with 6 steps per rollout, many straddle rollouts),
#: shared by the CVaR-PPO selection tests.
MIXED_SCRIPTS = [
    [[1.0, 2.0, -4.0], [3.0, 3.0, 3.0, 3.0, 3.0], [-1.0]],
    [[-2.0, 5.0], [0.5] * 7, [-6.0, -6.0]],
    [[4.0, -1.0, -1.0, 6.0, -9.0, 2.0], [2.0, 2.0], [0.0]],
    [[-3.0], [1.0, 1.0, 1.0], [8.0, -20.0]],
]


class ScriptedRewardEnv(gym.Env):
    """
    Plays a fixed list of episodes, in order and then cyclically, whatever the actions.

    Episode ``i`` pays the rewards ``episodes[i % len(episodes)]`` and terminates after its last one. The
    observation is ``[step within the episode / 10, index of the episode in the script / 10]`` so that values
    differ between steps.

    :param episodes: Reward sequence of each scripted episode.
    :param n_actions: Size of the (ignored) discrete action space.
    """

    metadata = {"render_modes": ["rgb_array"]}  # noqa: RUF012

    def __init__(self, episodes: list[list[float]], n_actions: int = 2, render_mode: str | None = None) -> None:
        self.episodes = [list(map(float, episode)) for episode in episodes]
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Discrete(n_actions)
        self.render_mode = render_mode
        self.episode_index = -1
        self.t = 0

    def _obs(self) -> np.ndarray:
        return np.array([self.t / 10, (self.episode_index % len(self.episodes)) / 10], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.episode_index += 1
        self.t = 0
        return self._obs(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        rewards = self.episodes[self.episode_index % len(self.episodes)]
        reward = rewards[self.t]
        self.t += 1
        return self._obs(), reward, self.t >= len(rewards), False, {}



class MaskedScriptedEnv(ScriptedRewardEnv):
    """
    A :class:`ScriptedRewardEnv` with three actions and sb3-contrib's ``action_masks()``: action 0 and 2 are always
    allowed, action 1 only at even steps within an episode (so masks vary from step to step).

    :param episodes: Reward sequence of each scripted episode.
    """

    def __init__(self, episodes: list[list[float]]) -> None:
        super().__init__(episodes, n_actions=3)

    def action_masks(self) -> np.ndarray:
        return np.array([True, self.t % 2 == 0, True])


def expected_masks(observations: np.ndarray) -> np.ndarray:
    """:return: The action masks of :class:`MaskedScriptedEnv` at these observations (``t = 10 * obs[..., 0]``)."""
    t = np.rint(10 * observations[..., 0]).astype(int)
    return np.stack([np.ones_like(t), t % 2 == 0, np.ones_like(t)], axis=-1).astype(np.float32)


def reward_stream(episodes: list[list[float]], n_steps: int) -> list[tuple[int, int, float]]:
    """
    The first ``n_steps`` transitions a :class:`ScriptedRewardEnv` produces, computed independently of SB3.

    :return: ``(episode number, step within episode, reward)`` per transition.
    """
    stream = []
    episode = 0
    while len(stream) < n_steps:
        rewards = episodes[episode % len(episodes)]
        stream.extend((episode, t, float(r)) for t, r in enumerate(rewards))
        episode += 1
    return stream[:n_steps]
