"""Misuse and faults that used to fail silently, hang or crash deep inside SB3 (issue 10): each is now a clear
error or warning at the point of misuse."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import ClipReward, NormalizeReward, TransformReward
from scripted_envs import ScriptedRewardEnv
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_cvar import (
    CappedPPO,
    CVaRPG,
    CVaRPPO,
    MaskableCappedPPO,
    MaskableCVaRPG,
    MaskableCVaRPPO,
    MixCVaRPG,
)
from sb3_cvar.callbacks import CVaREvalCallback
from sb3_cvar.common.wrappers import DEFAULT_EPISODE_STEP_LIMIT, EpisodeStepLimitError

AV = "CappedAutonomousVehicle-v0"


def av_venv(n_envs: int = 2, **kwargs: Any) -> Any:
    return make_vec_env(AV, n_envs=n_envs, seed=0, **kwargs)


class Endless(gym.Env):
    """Reward ``1 + a``; never terminates nor truncates."""

    observation_space = gym.spaces.Box(-1, 1, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return np.zeros(2, np.float32), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        return np.zeros(2, np.float32), 1.0 + float(action), False, False, {}


@pytest.fixture(scope="module")
def ppo_zip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("zips") / "ppo.zip"
    PPO("MlpPolicy", av_venv(), n_steps=16, batch_size=16, seed=0).save(path)
    return path


def make_algo(name: str, env: Any, ppo_zip: Path) -> Any:
    small = {"n_steps": 16, "batch_size": 16, "seed": 0}
    if name == "CappedPPO":
        return CappedPPO("MlpPolicy", env, min_cap=-256.0, **small)
    if name == "MaskableCappedPPO":
        return MaskableCappedPPO("MlpPolicy", env, min_cap=-256.0, **small)
    if name == "MixCVaRPG":
        return MixCVaRPG("MlpPolicy", env, risk_neutral_model=str(ppo_zip), **small)
    classes = {"CVaRPPO": CVaRPPO, "MaskableCVaRPPO": MaskableCVaRPPO, "CVaRPG": CVaRPG, "MaskableCVaRPG": MaskableCVaRPG}
    return classes[name]("MlpPolicy", env, **small)


ALGOS = ["CappedPPO", "MaskableCappedPPO", "CVaRPPO", "MaskableCVaRPPO", "CVaRPG", "MaskableCVaRPG", "MixCVaRPG"]


# ------------------------------------------------------------------------------------------------------------------
# 1. norm_reward refusal on every path that installs an env; Gymnasium reward wrappers warned about
# ------------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ALGOS)
def test_set_env_refuses_norm_reward(name: str, ppo_zip: Path) -> None:
    model = make_algo(name, av_venv(), ppo_zip)
    before = model.env
    with pytest.raises(ValueError, match="norm_reward=True"):
        model.set_env(VecNormalize(av_venv()))  # norm_reward=True by default
    assert model.env is before and model._vec_normalize_env is None  # the refused env was not installed
    model.set_env(VecNormalize(av_venv(), norm_reward=False))  # raw rewards are fine
    assert model._vec_normalize_env is not None


@pytest.mark.parametrize("name", ALGOS)
def test_load_refuses_norm_reward(name: str, ppo_zip: Path, tmp_path: Path) -> None:
    model = make_algo(name, av_venv(), ppo_zip)
    model.save(tmp_path / "model.zip")
    with pytest.raises(ValueError, match="norm_reward=True"):
        type(model).load(tmp_path / "model.zip", env=VecNormalize(av_venv()))


@pytest.mark.parametrize(
    "wrapper",
    [NormalizeReward, lambda env: TransformReward(env, lambda r: 2 * r), lambda env: ClipReward(env, -1.0, 1.0)],
    ids=["NormalizeReward", "TransformReward", "ClipReward"],
)
def test_gymnasium_reward_wrappers_warn(wrapper: Any, ppo_zip: Path) -> None:
    name = wrapper.__name__ if isinstance(wrapper, type) else None
    with pytest.warns(UserWarning, match="env's own") as record:
        CappedPPO("MlpPolicy", av_venv(wrapper_class=wrapper), min_cap=-256.0, n_steps=16, batch_size=16)
    if name is not None:
        assert name in str(record[0].message)
    model = CVaRPPO("MlpPolicy", av_venv(), n_steps=16, batch_size=16)
    with pytest.warns(UserWarning, match="reward_scale"):
        model.set_env(av_venv(wrapper_class=wrapper))
    with pytest.warns(UserWarning, match="env's own"):
        CVaRPG("MlpPolicy", wrapper(gym.make(AV)), n_steps=16, batch_size=16)


def test_unwrapped_env_does_not_warn() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = CappedPPO("MlpPolicy", av_venv(), min_cap=-256.0, n_steps=16, batch_size=16)
        model.set_env(DummyVecEnv([lambda: gym.make(AV)] * 2))


# ------------------------------------------------------------------------------------------------------------------
# 2. CappedPPO says when no episode ends in a rollout, and when VaR rests on fewer than 1/alpha episodes
# ------------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("algo_class", [CappedPPO, MaskableCappedPPO])
def test_capped_ppo_warns_when_no_episode_ends(algo_class: type) -> None:
    env = Endless()
    if algo_class is MaskableCappedPPO:
        env.action_masks = lambda: np.ones(2, dtype=bool)  # type: ignore[attr-defined]
    model = algo_class("MlpPolicy", env, n_steps=16, batch_size=16, seed=0)
    with pytest.warns(RuntimeWarning, match="no episode finished in this rollout.*TimeLimit"):
        model.learn(32)
    assert model.cap == 0.0 and np.isnan(model.last_var)


def test_capped_ppo_warns_when_var_rests_on_few_episodes() -> None:
    # 8 steps of 4-step episodes: 2 per rollout, fewer than 1 / 0.2 = 5.
    model = CappedPPO("MlpPolicy", ScriptedRewardEnv([[1, 1, 1, 1]]), cvar_alpha=0.2, n_steps=8, batch_size=8)
    with pytest.warns(RuntimeWarning, match=r"rests on 2 finished episode\(s\), fewer than 1/cvar_alpha = 5"):
        model.learn(8)
    # 16 one-step episodes per rollout: enough, no warning.
    model = CappedPPO("MlpPolicy", ScriptedRewardEnv([[1.0], [2.0]]), cvar_alpha=0.2, n_steps=16, batch_size=16)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.learn(32)
    assert model.last_var == 1.0


# ------------------------------------------------------------------------------------------------------------------
# 3. min_cap estimation and CVaREvalCallback stop with a message on endless episodes
# ------------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("algo_class", [CappedPPO, MaskableCappedPPO])
def test_min_cap_estimate_stops_on_endless_episodes(algo_class: type) -> None:
    env = Endless()
    if algo_class is MaskableCappedPPO:
        env.action_masks = lambda: np.ones(2, dtype=bool)  # type: ignore[attr-defined]
    model = algo_class("MlpPolicy", env, min_cap="random", n_steps=16, batch_size=16, min_cap_episode_step_limit=500)
    message = r"ran for 500 steps without ending.*TimeLimit.*min_cap_episode_step_limit"
    with pytest.raises(EpisodeStepLimitError, match=message):
        model.learn(32)


def test_min_cap_estimate_default_step_limit() -> None:
    model = CappedPPO("MlpPolicy", Endless(), min_cap="random", n_steps=16, batch_size=16)
    assert model.min_cap_episode_step_limit == DEFAULT_EPISODE_STEP_LIMIT
    with pytest.raises(RuntimeError, match=f"ran for {DEFAULT_EPISODE_STEP_LIMIT} steps"):
        model.learn(32)  # the reproduction: this used to hang


@pytest.mark.parametrize("bad", [0, -3, 2.5, "many", True])
def test_episode_step_limits_are_validated(bad: Any) -> None:
    with pytest.raises(ValueError, match="min_cap_episode_step_limit must be an integer >= 1 or None"):
        CappedPPO("MlpPolicy", Endless(), min_cap="random", min_cap_episode_step_limit=bad)
    with pytest.raises(ValueError, match="episode_step_limit must be an integer >= 1 or None"):
        CVaREvalCallback(Endless(), episode_step_limit=bad)


def test_min_cap_step_limit_none_and_load(tmp_path: Path) -> None:
    env = gym.wrappers.TimeLimit(Endless(), 5)
    model = CappedPPO("MlpPolicy", env, min_cap="random", min_cap_episodes=4, min_cap_episode_step_limit=None, n_steps=16)
    model.learn(16)
    assert 5.0 <= model.min_cap <= 10.0  # CVaR of 5-step returns of 1 + a, a in {0, 1}
    model.save(tmp_path / "m.zip")
    loaded = CappedPPO.load(tmp_path / "m.zip", min_cap="random", min_cap_episode_step_limit=3, env=Endless())
    assert loaded.min_cap_episode_step_limit == 3
    with pytest.raises(EpisodeStepLimitError, match="ran for 3 steps"):
        loaded.learn(16)


def test_cvar_eval_callback_stops_on_endless_episodes(tmp_path: Path) -> None:
    model = CappedPPO("MlpPolicy", gym.wrappers.TimeLimit(Endless(), 4), n_steps=16, batch_size=16)
    callback = CVaREvalCallback(Endless(), eval_freq=16, n_eval_episodes=2, log_path=tmp_path, episode_step_limit=200)
    message = r"CVaREvalCallback at num_timesteps=16.*ran for 200 steps.*episode_step_limit"
    with pytest.raises(EpisodeStepLimitError, match=message):
        model.learn(32, callback=callback)


def test_cvar_eval_callback_accepts_one_alpha(tmp_path: Path) -> None:
    callback = CVaREvalCallback(gym.wrappers.TimeLimit(Endless(), 3), alphas=0.2, n_eval_episodes=5, log_path=tmp_path)
    assert callback.alphas == (0.2,)
    model = CappedPPO("MlpPolicy", gym.wrappers.TimeLimit(Endless(), 3), n_steps=16, batch_size=16)
    model.learn(16, callback=callback)
    assert len(callback.evaluations_cvar) == 1 and len(callback.evaluations_cvar[0]) == 1
    assert np.load(tmp_path / "cvar_evaluations.npz")["alphas"].tolist() == [0.2]


# ------------------------------------------------------------------------------------------------------------------
# 4. Loading the wrong kind of .zip: a warm start where it makes sense, else a ValueError at load time
# ------------------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def zips(tmp_path_factory: pytest.TempPathFactory, ppo_zip: Path) -> dict[str, Path]:
    from sb3_contrib import MaskablePPO
    from stable_baselines3 import A2C

    folder = tmp_path_factory.mktemp("kinds")
    small = {"n_steps": 16, "batch_size": 16, "seed": 0}
    models = {
        "MaskablePPO": MaskablePPO("MlpPolicy", av_venv(), **small),
        "A2C": A2C("MlpPolicy", av_venv(), n_steps=16),
        **{name: make_algo(name, av_venv(), ppo_zip) for name in ALGOS},
    }
    paths = {"PPO": ppo_zip}
    for name, model in models.items():
        model.save(folder / f"{name}.zip")
        paths[name] = folder / f"{name}.zip"
    data = ppo_zip.read_bytes()
    (folder / "truncated.zip").write_bytes(data[: len(data) // 2])
    (folder / "garbage.zip").write_bytes(b"not a zip at all")
    paths["truncated"], paths["garbage"] = folder / "truncated.zip", folder / "garbage.zip"
    return paths


@pytest.mark.parametrize(
    ("loader", "kind", "message"),
    [
        (CVaRPG, "PPO", r"holds a PPO model; CVaRPG loads CVaRPG models; load it with stable_baselines3\.PPO\.load"),
        (CappedPPO, "CVaRPG", r"holds a CVaRPG model; CappedPPO loads CappedPPO models \(a warm start from PPO, CVaRPPO\)"),
        (CappedPPO, "MixCVaRPG", r"holds a MixCVaRPG model.*sb3_cvar\.MixCVaRPG\.load"),
        (CappedPPO, "MaskablePPO", r"holds a MaskablePPO model.*warm-start MaskableCappedPPO from it"),
        (CVaRPPO, "MaskableCVaRPPO", r"holds a MaskableCVaRPPO model.*sb3_cvar\.MaskableCVaRPPO\.load"),
        (MaskableCappedPPO, "PPO", r"holds a PPO model.*warm-start CappedPPO from it with sb3_cvar\.CappedPPO\.load"),
        (MaskableCVaRPG, "CVaRPG", r"holds a CVaRPG model; MaskableCVaRPG loads MaskableCVaRPG models"),
        (MixCVaRPG, "CVaRPG", r"holds a CVaRPG model; MixCVaRPG loads MixCVaRPG models"),
        (CVaRPG, "MixCVaRPG", r"holds a MixCVaRPG model; CVaRPG loads CVaRPG models"),
        (CVaRPPO, "A2C", r"none of PPO, MaskablePPO or sb3-cvar's algorithms \(policy ActorCriticPolicy\)"),
    ],
)
def test_loading_the_wrong_kind_of_zip_is_refused(loader: type, kind: str, message: str, zips: dict[str, Path]) -> None:
    with pytest.raises(ValueError, match=message) as error:
        loader.load(zips[kind], env=av_venv())
    assert str(zips[kind]) in str(error.value)


@pytest.mark.parametrize(
    ("loader", "kind"),
    [
        (CVaRPPO, "PPO"),
        (CVaRPPO, "CappedPPO"),
        (CappedPPO, "CVaRPPO"),
        (MaskableCappedPPO, "MaskablePPO"),
        (MaskableCappedPPO, "MaskableCVaRPPO"),  # the continuous maze's two-stage recipe (README)
        (MaskableCVaRPPO, "MaskablePPO"),
        (MaskableCVaRPPO, "MaskableCappedPPO"),
    ],
)
def test_warm_start_from_another_ppo_kind(loader: type, kind: str, zips: dict[str, Path], tmp_path: Path) -> None:
    from stable_baselines3.common.save_util import load_from_zip_file

    model = loader.load(zips[kind], env=av_venv())
    _, params, _ = load_from_zip_file(zips[kind])
    for name, tensor in model.policy.state_dict().items():
        assert np.array_equal(tensor.numpy(), params["policy"][name].numpy())  # policy and value function kept
    model.learn(32)
    if "CVaRPPO" in loader.__name__:
        assert hasattr(model.rollout_buffer, "set_mask")
    model.save(tmp_path / "again.zip")
    loader.load(tmp_path / "again.zip", env=av_venv())  # now its own kind: a resume


@pytest.mark.parametrize("loader", [CappedPPO, CVaRPPO, CVaRPG, MixCVaRPG])
@pytest.mark.parametrize("broken", ["truncated", "garbage"])
def test_truncated_or_corrupt_zip_names_the_file(loader: type, broken: str, zips: dict[str, Path]) -> None:
    with pytest.raises(ValueError, match="truncated or corrupt") as error:
        loader.load(zips[broken], env=av_venv())
    assert f"{loader.__name__}.load: " in str(error.value) and str(zips[broken]) in str(error.value)


def test_load_validates_cvar_alpha(zips: dict[str, Path]) -> None:
    with pytest.raises(ValueError, match="cvar_alpha"):
        CVaRPPO.load(zips["CVaRPPO"], env=av_venv(), cvar_alpha=1.5)
    assert CVaRPPO.load(zips["PPO"], env=av_venv(), cvar_alpha=0.1).cvar_alpha == 0.1


# ------------------------------------------------------------------------------------------------------------------
# Smaller items
# ------------------------------------------------------------------------------------------------------------------


class NaNAt(gym.Env):
    """Observation ``[t, 0]``, turned NaN at step ``bad_step`` (0: at reset); reward ``inf`` at ``inf_step``."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, bad_step: int | None = None, inf_step: int | None = None) -> None:
        self.bad_step, self.inf_step, self.t = bad_step, inf_step, 0

    def _obs(self) -> np.ndarray:
        return np.array([np.nan if self.t == self.bad_step else self.t, 0.0], np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        reward = np.inf if self.t == self.inf_step else 1.0
        return self._obs(), reward, self.t >= 100, False, {}


@pytest.mark.parametrize("algo_class", [CappedPPO, CVaRPPO, CVaRPG])
def test_nan_observation_names_the_env_copy_and_step(algo_class: type) -> None:
    env = DummyVecEnv([NaNAt, lambda: NaNAt(bad_step=21)])
    model = algo_class("MlpPolicy", env, n_steps=16, batch_size=16)
    message = r"env 1 returned a non-finite observation at its step 21 \(step 5 of the current rollout, both counted from 1\)"
    with pytest.raises(ValueError, match=message):
        model.learn(64)
    with pytest.raises(ValueError, match="env 0 returned a non-finite observation at reset"):
        algo_class("MlpPolicy", NaNAt(bad_step=0), n_steps=16, batch_size=16).learn(16)


def test_non_finite_reward_counts_both_steps_from_one() -> None:
    model = CappedPPO("MlpPolicy", NaNAt(inf_step=19), n_steps=16, batch_size=16)
    with pytest.raises(ValueError, match=r"env 0 returned a non-finite reward inf at its step 19 \(step 3 of the current"):
        model.learn(64)


@pytest.mark.parametrize("scale", ["a", None, [1.0], np.nan, 0.0, -1.0])
def test_cumulative_return_observation_rejects_bad_scales(scale: Any) -> None:
    from sb3_cvar import CumulativeReturnObservation

    with pytest.raises(ValueError, match="return_scale must be a finite number > 0"):
        CumulativeReturnObservation(gym.make("CartPole-v1"), return_scale=scale)
    with pytest.raises(ValueError, match="return_bound must be a number > 0 or None"):
        CumulativeReturnObservation(gym.make("CartPole-v1"), return_bound="big")


@pytest.mark.parametrize(
    ("value", "off"),
    [("1", True), ("true", True), ("YES", True), (" on ", True), ("0", False), ("false", False), ("", False), ("no", False)],
)
def test_zoo_hook_switch_takes_only_true_values(value: str, off: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    import sb3_cvar_zoo_hook

    monkeypatch.setenv("SB3_CVAR_NO_ZOO_HOOK", value)
    assert sb3_cvar_zoo_hook._switched_off() is off
    monkeypatch.delenv("SB3_CVAR_NO_ZOO_HOOK")
    assert sb3_cvar_zoo_hook._switched_off() is False


def test_zoo_ppo_mask_without_a_row_names_algo_env_and_files() -> None:
    from sb3_cvar.zoo import check_default_config

    with pytest.raises(ValueError, match=r"--algo ppo_mask has no hyperparameters for --env CartPole-v1.*rows for Capped"):
        check_default_config("ppo_mask", "CartPole-v1")
    check_default_config("ppo_mask", "CappedAutonomousVehicle-v0")  # has a row


@pytest.mark.parametrize("algo", ["capped_ppo", "maskable_capped_ppo", "cvar_ppo", "cvar_pg"])
def test_zoo_default_row_warns(algo: str) -> None:
    from sb3_cvar.zoo import check_default_config

    with pytest.warns(UserWarning, match="no row for CartPole-v1.*CumulativeReturnObservation") as record:
        check_default_config(algo, "CartPole-v1")
    assert ("min_cap" in str(record[0].message)) == ("capped" in algo)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_default_config(algo, "CappedBetting-v0" if "maskable" not in algo else "CappedAutonomousVehicle-v0")
        check_default_config("ppo", "CartPole-v1")  # the zoo's own ppo.yml: nothing to say
