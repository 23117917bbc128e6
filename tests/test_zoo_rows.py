"""RL Zoo rows of this package's algorithms: ``cap_eta: lin_<x>`` (``sb3_cvar.zoo.rows``); other keys go to the constructor."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest
import rl_zoo3.train  # noqa: F401  (applies the zoo hook)
from rl_zoo3.exp_manager import ExperimentManager
from stable_baselines3.common.callbacks import BaseCallback

from sb3_cvar.common.capping import LinearCapStep
from sb3_cvar.common.schedules import HoldThenLinearSchedule
from sb3_cvar.zoo.rows import convert_row


def test_lin_cap_steps_become_linear_cap_steps_and_numbers_stay() -> None:
    row = {"cap_eta": "lin_0.5", "cap_eta_down": 0.25, "learning_rate": "lin_1e-3"}
    converted = convert_row(row, "capped_ppo")
    assert converted == {"cap_eta": LinearCapStep(0.5), "cap_eta_down": 0.25, "learning_rate": "lin_1e-3"}
    assert converted["cap_eta"](0.5) == 0.25
    assert row["cap_eta"] == "lin_0.5"  # the row itself is not modified


@pytest.mark.parametrize("value", ["lin_2.0", "lin_x", "exp_0.5", "0.5"])
def test_a_bad_cap_step_string_names_the_key_and_the_range(value: str) -> None:
    with pytest.raises(ValueError, match=r"cap_eta must be a number in \(0, 1\] or lin_<initial>"):
        convert_row({"cap_eta": value}, "capped_ppo")


def _manager(algo: str, params: dict, folder: Path) -> ExperimentManager:
    args = argparse.Namespace(algo=algo, env="CappedBetting-v0", seed=0)
    hyperparams = {"n_envs": 1, "n_steps": 64, "batch_size": 64, "n_epochs": 1, "policy_kwargs": "dict(net_arch=[8])"}
    hyperparams.update(params)
    return ExperimentManager(
        args, algo, "CappedBetting-v0", str(folder), n_timesteps=64, eval_freq=-1, hyperparams=hyperparams, seed=0,
        verbose=0, vec_env_type="dummy", device="cpu",
    )  # fmt: skip


def test_the_zoo_builds_a_linear_cap_step_from_a_row(tmp_path: Path) -> None:
    model, _ = _manager("capped_ppo", {"cap_eta": "lin_0.5", "cap_eta_down": "lin_0.25"}, tmp_path).setup_experiment()
    assert model.cap_eta == LinearCapStep(0.5) and model.cap_eta_down == LinearCapStep(0.25)
    model.env.close()


def test_a_held_then_linear_learning_rate_from_a_row(tmp_path: Path) -> None:
    assert convert_row({"learning_rate": "lin_1e-3_after_0.6"}, "capped_ppo") == {
        "learning_rate": HoldThenLinearSchedule(1e-3, 0.6)}  # fmt: skip
    model, _ = _manager("capped_ppo", {"learning_rate": "lin_1e-3_after_0.6"}, tmp_path).setup_experiment()
    # Held at 1e-3 until 60% of training (progress remaining 0.4), then linear to 0 at the end.
    rates = [model.lr_schedule(progress) for progress in (1.0, 0.7, 0.4, 0.2, 0.0)]
    assert rates == pytest.approx([1e-3, 1e-3, 1e-3, 5e-4, 0.0])
    used = []  # the optimiser's rate in each update (SB3 sets it at the progress after the update's rollout)

    class Rates(BaseCallback):
        def _on_step(self) -> bool:
            return True

        def _on_rollout_start(self) -> None:
            used.append(self.model.policy.optimizer.param_groups[0]["lr"])

    model.learn(320, callback=Rates())  # five updates, at progress remaining 0.8, 0.6, 0.4, 0.2 and 0
    used.append(model.policy.optimizer.param_groups[0]["lr"])
    assert used[1:] == pytest.approx([1e-3, 1e-3, 1e-3, 5e-4, 0.0])
    model.env.close()
    # The zoo's own lin_ is still the zoo's (its linear schedule).
    model, _ = _manager("capped_ppo", {"learning_rate": "lin_1e-3"}, tmp_path / "lin").setup_experiment()
    assert model.lr_schedule(0.5) == pytest.approx(5e-4)
    model.env.close()


@pytest.mark.parametrize("value", ["lin_1e-3_after_1.0", "lin_0_after_0.5", "exp_1e-3_after_0.5", "lin_1e-3_after_x"])
def test_a_bad_held_learning_rate_names_the_key_and_the_range(value: str) -> None:
    with pytest.raises(ValueError, match=r"learning_rate must be a number, lin_<initial> or lin_<initial>_after_"):
        convert_row({"learning_rate": value}, "capped_ppo")


def test_the_zoo_refuses_a_key_the_constructor_does_not_take(tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="unexpected keyword argument 'reward_scale'"):
        _manager("cvar_ppo", {"reward_scale": 0.5}, tmp_path).setup_experiment()


def test_other_algorithms_rows_are_left_to_the_zoo(tmp_path: Path) -> None:
    # ppo is the zoo's: a key of ours in its row is not converted (SB3's PPO then refuses it as unknown).
    with pytest.raises(TypeError, match="cap_eta"):
        _manager("ppo", {"cap_eta": "lin_0.5"}, tmp_path).setup_experiment()
