"""MaskableCappedPPO: Return Capping with sb3-contrib's invalid-action masking."""

from __future__ import annotations

import numpy as np
import pytest
from scripted_envs import MaskedScriptedEnv, reward_stream
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv
from zoo_cli import SMALL, run, train_args

from sb3_cvar import CappedPPO, MaskableCappedPPO

TINY = {"policy_kwargs": {"net_arch": [8]}, "n_epochs": 1, "device": "cpu", "seed": 0}


class NeverOneEnv(MaskedScriptedEnv):
    """A scripted env with three actions of which only action 0 and 2 are ever allowed."""

    def action_masks(self) -> np.ndarray:
        return np.array([True, False, True])


class RecordActionsAndRewards(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.actions: list[np.ndarray] = []
        self.rewards: list[np.ndarray] = []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self.actions.append(self.model.rollout_buffer.actions.copy())
        self.rewards.append(self.model.rollout_buffer.rewards.copy())


SCRIPTS = [[[-5.0, 1.0, 9.0], [-8.0], [6.0, -1.0]], [[1.0, 1.0], [-6.0, 2.0, 2.0, 2.0]]]


def test_masked_actions_are_never_taken_and_rewards_are_capped() -> None:
    cap = 2.0
    env = DummyVecEnv([lambda script=script: NeverOneEnv(script) for script in SCRIPTS])
    recorder = RecordActionsAndRewards()
    model = MaskableCappedPPO("MlpPolicy", env, cvar_alpha=0.2, min_cap=cap, n_steps=8, batch_size=16, **TINY)
    model.learn(6 * 8 * len(SCRIPTS), callback=recorder)
    actions = np.concatenate(recorder.actions)
    assert set(np.unique(actions)) <= {0.0, 2.0} and len(np.unique(actions)) == 2
    rewards = np.concatenate(recorder.rewards)
    for env_index, script in enumerate(SCRIPTS):
        running = 0.0
        for step, (_, t, reward) in enumerate(reward_stream(script, len(rewards))):
            previous = 0.0 if t == 0 else running
            running = previous + reward
            assert rewards[step, env_index] == pytest.approx(min(running, cap) - min(previous, cap), abs=1e-5)


def test_same_arguments_logging_and_persistence_as_capped_ppo(tmp_path) -> None:
    env = make_vec_env("CappedAutonomousVehicle-v0", n_envs=2, seed=0)
    model = MaskableCappedPPO("MlpPolicy", env, cvar_alpha=0.05, cap_eta=0.6, min_cap=-60.0, n_steps=64, batch_size=64, **TINY)
    model.learn(256)
    model.save(tmp_path / "masked")
    loaded = MaskableCappedPPO.load(tmp_path / "masked", env=env, device="cpu")
    assert (loaded.cap, loaded.min_cap, loaded.cvar_alpha) == (model.cap, -60.0, 0.05)
    loaded.learn(128, reset_num_timesteps=False)
    with pytest.raises(ValueError, match=r"cap_eta must be a schedule or in \(0, 1\]"):
        MaskableCappedPPO("MlpPolicy", env, cap_eta=0.0)
    assert issubclass(MaskableCappedPPO, CappedPPO.__mro__[1])  # the same Return Capping mixin


@pytest.mark.slow
def test_rl_zoo_trains_maskable_capped_ppo(tmp_path) -> None:
    run(train_args("maskable_capped_ppo", "CappedAutonomousVehicle-v0", 256, SMALL), tmp_path)
    assert list((tmp_path / "logs" / "maskable_capped_ppo").glob("*/CappedAutonomousVehicle-v0.zip"))
