"""ExactCVaRCallback: the exact CVaR (and VaR, mean, capped objective) of the current policy at rollout ends."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecFrameStack, VecNormalize

from sb3_cvar import CappedPPO, CVaRPPO
from sb3_cvar.callbacks import EXACT_COLUMNS, ExactCVaRCallback
from sb3_cvar.exact import return_distribution

TINY: dict[str, Any] = dict(n_steps=32, batch_size=32, n_epochs=1, policy_kwargs={"net_arch": [8]}, device="cpu")
#: A two-round betting game with two bets, nothing or all-in: small enough to enumerate by hand.
TWO_ROUNDS = {"n_rounds": 2, "n_bet_levels": 2}


class RecordingWriter(KVWriter):
    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, Any], step: int = 0) -> None:
        self.rows.append(dict(key_values))


class SaveAtRolloutEnd(BaseCallback):
    """Saves the model (the policy just evaluated, and its cap) at every rollout end, after the callbacks before it."""

    def __init__(self, folder: Path) -> None:
        super().__init__()
        self.folder, self.paths = folder, []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        path = self.folder / f"model_{len(self.paths)}.zip"
        self.model.save(path)
        self.paths.append(path)


def _read_csv(path: Path) -> tuple[list[str], list[dict[str, float]]]:
    with open(path, newline="") as file:
        reader = csv.DictReader(file)
        rows = [{key: float(value) for key, value in row.items()} for row in reader]
        return list(reader.fieldnames or []), rows


def _recording_logger(model: Any) -> RecordingWriter:
    writer = RecordingWriter()
    model.set_logger(Logger(folder=None, output_formats=[writer]))
    return writer


def _fix_policy(model: Any, probs: list[float]) -> None:
    """Make the policy take action ``i`` with probability ``probs[i]`` in every state, and keep it so in training."""
    action_net = model.policy.action_net
    with th.no_grad():
        action_net.weight.zero_()
        action_net.bias.copy_(th.log(th.tensor(probs)))
    action_net.requires_grad_(False)  # no gradient, so the optimiser leaves these parameters alone


def _two_round_distribution(q: float, win: float = 0.8) -> dict[float, float]:
    """Returns of the two-round, two-bet game (wealth 16) when every bet is all-in with probability ``q``, by hand."""
    lose = 1 - win
    return {
        -16.0: q * lose + (1 - q) * q * lose + q * win * q * lose,  # lost an all-in bet in round 1 or in round 2
        0.0: (1 - q) ** 2,  # never bet
        16.0: (1 - q) * q * win + q * win * (1 - q),  # one all-in bet, won
        48.0: (q * win) ** 2,  # two all-in bets, both won
    }


def _cvar_of(atoms: dict[float, float], alpha: float) -> float:
    """The mean of the worst ``alpha`` of the probability mass, taken atom by atom from the bottom."""
    left, total = alpha, 0.0
    for value in sorted(atoms):
        mass = min(atoms[value], left)
        total, left = total + mass * value, left - mass
        if left <= 0:
            break
    return total / alpha


def test_logged_values_are_the_hand_computed_ones_for_a_fixed_stochastic_policy(tmp_path: Path) -> None:
    q, alpha = 0.6, 0.3
    env = make_vec_env("CappedBetting-v0", n_envs=2, seed=0, env_kwargs=TWO_ROUNDS)
    model = CappedPPO("MlpPolicy", env, seed=0, cvar_alpha=alpha, min_cap=-8.0, cap_eta=1.0, **TINY)
    _fix_policy(model, [1 - q, q])
    writer = _recording_logger(model)
    callback = ExactCVaRCallback(capped_optimum=True, log_path=tmp_path)
    model.learn(192, callback=callback)  # 3 rollouts of 2 x 32 steps

    atoms = _two_round_distribution(q)
    assert sum(atoms.values()) == pytest.approx(1.0)
    # By hand: the worst 0.3 is 0.2256 at -16 and 0.0744 at 0; VaR_0.3 = 0; the greedy policy is all-in twice.
    assert _cvar_of(atoms, alpha) == pytest.approx(-16 * 0.2256 / 0.3)
    mean = sum(p * r for r, p in atoms.items())
    columns, rows = _read_csv(tmp_path / "exact_cvar.csv")
    assert columns == [*EXACT_COLUMNS, "capped_optimum"]
    assert [row["timesteps"] for row in rows] == [64, 128, 192]
    logged = [row for row in writer.rows if "exact/cvar" in row]
    assert len(logged) == len(rows) == 3
    caps = {row["cap"] for row in rows}
    assert len(caps) > 1, "the cap should move between rollouts, so capped_objective is checked at several caps"
    for row, values in zip(rows, logged, strict=True):
        cap = row["cap"]
        capped = sum(p * min(r, cap) for r, p in atoms.items())
        expected = {"cvar": _cvar_of(atoms, alpha), "cvar_greedy": -16.0, "var": 0.0, "mean": mean, "capped_objective": capped}
        for name, value in expected.items():
            assert row[name] == pytest.approx(value, abs=1e-5), name
            assert values[f"exact/{name}"] == pytest.approx(value, abs=1e-5), name
        # The best capped policy at this cap, by hand: the deterministic policies give three distributions: never
        # bet (0), one all-in bet (-16 or 16, w.p. 0.2 and 0.8), all-in twice (-16 or 48, w.p. 0.36 and 0.64).
        best = max(min(0.0, cap), 0.36 * -16 + 0.64 * min(48.0, cap), 0.2 * -16 + 0.8 * min(16.0, cap))
        assert row["capped_optimum"] == pytest.approx(best, abs=1e-9)
        assert values["exact/capped_optimum"] == row["capped_optimum"]


def test_logged_values_are_return_distribution_of_the_saved_model(tmp_path: Path) -> None:
    # An ordinary (unfixed) policy that learns between the evaluations: each row against the model saved right after
    # it was evaluated, loaded back and enumerated directly, and the capped objective summed over the outcomes here.
    env = make_vec_env("CappedBetting-v0", n_envs=2, seed=1)
    model = CappedPPO("MlpPolicy", env, seed=1, cvar_alpha=0.2, min_cap=0.0, learning_rate=3e-3, **TINY)
    writer = _recording_logger(model)
    exact = ExactCVaRCallback(log_path=tmp_path / "exact.csv")
    saver = SaveAtRolloutEnd(tmp_path)
    model.learn(256, callback=CallbackList([exact, saver]))

    _, rows = _read_csv(tmp_path / "exact.csv")
    logged = [row for row in writer.rows if "exact/cvar" in row]
    assert len(rows) == len(logged) == len(saver.paths) == 4
    assert len({row["cvar"] for row in rows}) > 1, "the policy should change between the evaluations"
    for row, values, path in zip(rows, logged, saver.paths, strict=True):
        saved = CappedPPO.load(path, device="cpu")
        returns = return_distribution("CappedBetting-v0", saved)
        greedy = return_distribution("CappedBetting-v0", saved, deterministic=True)
        capped = sum(p * min(r, saved.cap) for r, p in zip(returns.values, returns.probs, strict=True))
        expected = {
            "cvar": returns.cvar(0.2),
            "cvar_greedy": greedy.cvar(0.2),
            "mean": returns.mean,
            "var": returns.var(0.2),
            "capped_objective": capped,
        }
        assert row["cap"] == saved.cap
        for name, value in expected.items():
            assert row[name] == pytest.approx(value, rel=1e-12, abs=1e-12), name
            assert values[f"exact/{name}"] == row[name], name
        assert values["exact/cvar"] == pytest.approx(returns.cvar(0.2))


def test_training_is_the_same_with_and_without_the_callback(tmp_path: Path) -> None:
    def train(callback: ExactCVaRCallback | None) -> tuple[np.ndarray, list[float]]:
        env = make_vec_env("CappedBetting-v0", n_envs=2, seed=3)
        model = CappedPPO("MlpPolicy", env, seed=3, cvar_alpha=0.2, min_cap=0.0, **TINY)
        caps = []
        for _ in range(3):
            model.learn(128, callback=callback, reset_num_timesteps=False)  # 2 rollouts
            caps.append(model.cap)
        params = np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])
        return params, caps

    plain_params, plain_caps = train(None)
    callback = ExactCVaRCallback(capped_optimum=True, log_path=tmp_path)
    params, caps = train(callback)
    assert len(callback.evaluations) == 6
    assert caps == plain_caps
    np.testing.assert_array_equal(params, plain_params)


def test_every_evaluates_every_nth_rollout_and_alpha_overrides_the_models(tmp_path: Path) -> None:
    env = make_vec_env("CappedBetting-v0", n_envs=2, seed=0, env_kwargs=TWO_ROUNDS)
    model = CappedPPO("MlpPolicy", env, seed=0, cvar_alpha=0.2, min_cap=0.0, **TINY)
    _fix_policy(model, [0.4, 0.6])
    callback = ExactCVaRCallback(every=2, alpha=0.5, greedy=False, log_path=tmp_path / "sub" / "e.csv")
    model.learn(320, callback=callback)  # 5 rollouts: evaluated after the 2nd and the 4th
    columns, rows = _read_csv(tmp_path / "sub" / "e.csv")
    assert columns == list(EXACT_COLUMNS)
    assert [row["timesteps"] for row in rows] == [128, 256]
    assert all(math.isnan(row["cvar_greedy"]) for row in rows)
    assert callback.alpha == 0.5
    atoms = _two_round_distribution(0.6)
    for row in rows:  # at 0.5, not the model's 0.2: the worst half is 0.2256 at -16 and 0.16 at 0, then 16
        assert row["cvar"] == pytest.approx(_cvar_of(atoms, 0.5), abs=1e-5)
        assert row["var"] == 16.0


def test_an_uncapped_model_logs_no_capped_objective(tmp_path: Path) -> None:
    env = make_vec_env("CappedBetting-v0", n_envs=2, seed=0, env_kwargs=TWO_ROUNDS)
    model = CVaRPPO("MlpPolicy", env, seed=0, cvar_alpha=0.3, **TINY)
    _fix_policy(model, [0.4, 0.6])
    writer = _recording_logger(model)
    model.learn(128, callback=ExactCVaRCallback(capped_optimum=True, log_path=tmp_path))
    _, rows = _read_csv(tmp_path / "exact_cvar.csv")
    assert len(rows) == 2
    assert all(math.isnan(row[name]) for row in rows for name in ("cap", "capped_objective", "capped_optimum"))
    assert rows[0]["cvar"] == pytest.approx(_cvar_of(_two_round_distribution(0.6), 0.3), abs=1e-5)
    assert not any(key.startswith("exact/capped") for row in writer.rows for key in row)


def test_env_kwargs_and_time_limit_come_from_the_training_env(tmp_path: Path) -> None:
    env = make_vec_env("CappedBetting-v0", n_envs=1, env_kwargs={"win_prob": 0.88, **TWO_ROUNDS})
    model = CappedPPO("MlpPolicy", env, seed=0, cvar_alpha=0.3, min_cap=0.0, **TINY)
    _fix_policy(model, [0.4, 0.6])
    callback = ExactCVaRCallback(log_path=tmp_path)
    model.learn(32, callback=callback)
    assert callback.env_id == "CappedBetting-v0"
    assert callback.env_kwargs == {"win_prob": 0.88, **TWO_ROUNDS}
    atoms = _two_round_distribution(0.6, win=0.88)
    assert callback.evaluations[0]["mean"] == pytest.approx(sum(p * r for r, p in atoms.items()), abs=1e-4)
    # A time limit passed to gym.make is passed on, and the exact model refuses one that cuts episodes short.
    short = DummyVecEnv([lambda: gym.make("CappedBetting-v0", max_episode_steps=3)])
    with pytest.raises(ValueError, match=r"max_episode_steps=3 would truncate CappedBetting-v0"):
        CappedPPO("MlpPolicy", short, min_cap=0.0, **TINY).learn(32, callback=ExactCVaRCallback(log_path=tmp_path))


def test_default_file_is_beside_the_monitor_files_and_rl_zoo_yaml_builds_it(tmp_path: Path) -> None:
    from rl_zoo3.utils import get_callback_list

    (callback,) = get_callback_list({"callback": [{"sb3_cvar.callbacks.ExactCVaRCallback": {"every": 2, "greedy": False}}]})
    assert isinstance(callback, ExactCVaRCallback) and callback.every == 2 and not callback.greedy
    env = make_vec_env("CappedBetting-v0", n_envs=2, seed=0, monitor_dir=str(tmp_path / "run"))
    model = CappedPPO("MlpPolicy", env, seed=0, min_cap=0.0, **TINY)
    model.learn(128, callback=callback)
    _, rows = _read_csv(tmp_path / "run" / "exact_cvar.csv")
    assert [row["timesteps"] for row in rows] == [128]


def test_no_monitor_and_no_log_path_only_logs() -> None:
    model = CappedPPO("MlpPolicy", DummyVecEnv([lambda: gym.make("CappedBetting-v0")]), min_cap=0.0, **TINY)
    callback = ExactCVaRCallback()
    with pytest.warns(UserWarning, match="ExactCVaRCallback: no log_path and no Monitor file"):
        model.learn(32, callback=callback)
    assert callback.log_path is None and len(callback.evaluations) == 1


def test_a_subprocess_env_is_read_without_asking_its_workers_for_the_monitor_file(tmp_path: Path) -> None:
    # A SubprocVecEnv worker asked for the Monitor's results_writer would pickle an open file and die: no folder then.
    env = make_vec_env(
        "CappedBetting-v0",
        n_envs=2,
        vec_env_cls=SubprocVecEnv,
        vec_env_kwargs={"start_method": "fork"},
        monitor_dir=str(tmp_path),
    )
    try:
        model = CappedPPO("MlpPolicy", env, seed=0, min_cap=0.0, **TINY)
        callback = ExactCVaRCallback()
        with pytest.warns(UserWarning, match="ExactCVaRCallback: no log_path and no Monitor file"):
            model.learn(128, callback=callback)
        assert callback.env_id == "CappedBetting-v0" and len(callback.evaluations) == 2
    finally:
        env.close()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"every": 0}, r"every must be an integer >= 1, got 0"),
        ({"every": 2.5}, r"every must be an integer >= 1, got 2.5"),
        ({"every": True}, r"every must be an integer >= 1, got True"),
        ({"alpha": 0.0}, r"alpha must be in \(0, 1\], got 0.0"),
        ({"alpha": 1.5}, r"alpha must be in \(0, 1\], got 1.5"),
        ({"alpha": "0.2"}, r"alpha must be a number in \(0, 1\], got '0.2'"),
        ({"greedy": "yes"}, r"greedy must be True or False, got 'yes'"),
        ({"capped_optimum": 1}, r"capped_optimum must be True or False, got 1"),
        ({"log_path": 3}, r"log_path must be a file or folder path, or None, got 3"),
        ({"env_id": 3}, r"env_id must be a registered env id"),
        ({"env_kwargs": [1]}, r"env_kwargs must be a dict"),
        ({"env_id": "NoSuchEnv-v0"}, r"cannot make the env 'NoSuchEnv-v0'"),
        (
            {"env_id": "CappedGuardedMazeDiscrete-v0"},
            r"CappedGuardedMazeDiscrete-v0 has no finite model.*supported: CappedBetting-v0, CappedAutonomousVehicle-v0",
        ),
    ],
)
def test_bad_arguments_fail_at_construction_naming_the_parameter(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ExactCVaRCallback(**kwargs)


def _learn(model: Any, callback: ExactCVaRCallback) -> None:
    model.learn(32, callback=callback)


def test_an_env_without_a_finite_model_fails_when_training_starts() -> None:
    model = CappedPPO("MlpPolicy", make_vec_env("CappedGuardedMazeDiscrete-v0", n_envs=1), min_cap=0.0, **TINY)
    message = r"ExactCVaRCallback: CappedGuardedMazeDiscrete-v0 has no finite model.*supported: CappedBetting-v0, Capped"
    with pytest.raises(ValueError, match=message):
        _learn(model, ExactCVaRCallback())
    assert model.num_timesteps == 0


def test_training_envs_it_cannot_read_fail_when_training_starts(tmp_path: Path) -> None:
    class Unregistered(gym.Wrapper):
        @property
        def spec(self) -> None:  # type: ignore[override]
            return None

    unregistered = DummyVecEnv([lambda: Unregistered(gym.make("CappedBetting-v0"))])
    with pytest.raises(ValueError, match=r"needs a training env made from a registered id.*or env_id="):
        _learn(CappedPPO("MlpPolicy", unregistered, min_cap=0.0, **TINY), ExactCVaRCallback(log_path=tmp_path))
    # ... which env_id= then names.
    callback = ExactCVaRCallback(env_id="CappedBetting-v0", log_path=tmp_path)
    _learn(CappedPPO("MlpPolicy", unregistered, min_cap=0.0, **TINY), callback)
    assert len(callback.evaluations) == 1

    normalized = VecNormalize(make_vec_env("CappedBetting-v0", n_envs=1), norm_reward=False)
    with pytest.raises(ValueError, match=r"VecNormalize normalises observations.*norm_obs=False"):
        _learn(CappedPPO("MlpPolicy", normalized, min_cap=0.0, **TINY), ExactCVaRCallback(log_path=tmp_path))
    stacked = VecFrameStack(make_vec_env("CappedBetting-v0", n_envs=1), 2)
    with pytest.raises(ValueError, match=r"observation space .* is not CappedBetting-v0's own"):
        _learn(CappedPPO("MlpPolicy", stacked, min_cap=0.0, **TINY), ExactCVaRCallback(log_path=tmp_path))
    with pytest.raises(ValueError, match=r"ExactCVaRCallback: PPO has no cvar_alpha; pass alpha"):
        _learn(PPO("MlpPolicy", make_vec_env("CappedBetting-v0", n_envs=1), **TINY), ExactCVaRCallback(log_path=tmp_path))
    plain = ExactCVaRCallback(alpha=0.2, log_path=tmp_path / "ppo.csv")
    _learn(PPO("MlpPolicy", make_vec_env("CappedBetting-v0", n_envs=1), **TINY), plain)
    assert len(plain.evaluations) == 1
