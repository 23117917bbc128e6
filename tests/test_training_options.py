"""The training options of sb3_cvar.common.training: each does what it says, and the defaults are SB3's PPO."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from scripted_envs import ScriptedRewardEnv
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_cvar import CappedPPO, CVaRPPO, MaskableCappedPPO, MaskableCVaRPPO
from sb3_cvar.common.training import generalized_advantages

TINY = {"policy_kwargs": {"net_arch": [16]}, "device": "cpu", "seed": 0, "n_steps": 64, "batch_size": 32, "n_epochs": 3}
SCRIPTS = [[[1.0, 2.0, -4.0], [3.0, 3.0, 3.0, 3.0], [-1.0]], [[-2.0, 5.0], [0.5] * 5]]


def scripted_env() -> DummyVecEnv:
    return DummyVecEnv([lambda script=script: ScriptedRewardEnv(script) for script in SCRIPTS])


def parameters(model: object) -> list[th.Tensor]:
    return [p.detach().clone() for p in model.policy.parameters()]  # type: ignore[attr-defined]


@pytest.mark.parametrize("cls", [CappedPPO, CVaRPPO])
def test_own_update_with_default_options_equals_sb3_update(cls: type, monkeypatch: pytest.MonkeyPatch) -> None:
    # The update written in sb3_cvar.common.training, forced on with SB3's settings, must train exactly as SB3's.
    sb3 = cls("MlpPolicy", make_vec_env("CappedGuardedMazeDiscrete-v0", n_envs=2, seed=0), **TINY).learn(256)
    own = cls("MlpPolicy", make_vec_env("CappedGuardedMazeDiscrete-v0", n_envs=2, seed=0), **TINY)
    monkeypatch.setattr(own, "_uses_sb3_train", lambda: False)
    calls = []
    original = own._train_with_options
    monkeypatch.setattr(own, "_train_with_options", lambda: (calls.append(1), original())[1])
    own.learn(256)
    assert len(calls) == 2  # 256 steps = two rollouts of 2 x 64
    for mine, theirs in zip(parameters(own), parameters(sb3), strict=True):
        assert th.equal(mine, theirs)


def test_masked_own_update_with_default_options_equals_sb3_contrib_update(monkeypatch: pytest.MonkeyPatch) -> None:
    kwargs = {**TINY, "min_cap": -256.0}
    contrib = MaskableCappedPPO("MlpPolicy", make_vec_env("CappedAutonomousVehicle-v0", n_envs=2, seed=0), **kwargs)
    contrib.learn(256)
    own = MaskableCappedPPO("MlpPolicy", make_vec_env("CappedAutonomousVehicle-v0", n_envs=2, seed=0), **kwargs)
    monkeypatch.setattr(own, "_uses_sb3_train", lambda: False)
    own.learn(256)
    for mine, theirs in zip(parameters(own), parameters(contrib), strict=True):
        assert th.equal(mine, theirs)


def test_generalized_advantages_match_sb3_rollout_buffer() -> None:
    rng = np.random.default_rng(0)
    n_steps, n_envs = 7, 3
    buffer = RolloutBuffer(n_steps, ScriptedRewardEnv([[1.0]]).observation_space, ScriptedRewardEnv([[1.0]]).action_space,
                           gamma=0.9, gae_lambda=0.8, n_envs=n_envs)  # fmt: skip
    rewards = rng.normal(size=(n_steps, n_envs)).astype(np.float32)
    values = rng.normal(size=(n_steps, n_envs)).astype(np.float32)
    starts = rng.random((n_steps, n_envs)) < 0.3
    last_values, dones = rng.normal(size=n_envs).astype(np.float32), np.array([True, False, False])
    buffer.rewards, buffer.values, buffer.episode_starts = rewards.copy(), values.copy(), starts.astype(np.float32)
    buffer.compute_returns_and_advantage(th.as_tensor(last_values), dones)
    advantages, returns = generalized_advantages(rewards, values, starts, last_values, dones, 0.9, 0.8)
    np.testing.assert_allclose(advantages, buffer.advantages, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(returns, buffer.returns, rtol=1e-5, atol=1e-6)


def test_reward_scale_scales_learning_rewards_only() -> None:
    raw = CappedPPO("MlpPolicy", scripted_env(), min_cap=-5.0, cap_eta=0.5, **TINY)
    scaled = CappedPPO("MlpPolicy", scripted_env(), min_cap=-5.0, cap_eta=0.5, reward_scale=0.25, **TINY)
    raw.learn(64)
    scaled.learn(64)
    # The first rollout is collected by identical policies: the same adjusted rewards, times the scale.
    np.testing.assert_allclose(scaled.rollout_buffer.rewards, 0.25 * raw.rollout_buffer.rewards, rtol=1e-6)
    assert scaled.cap == raw.cap and scaled.last_var == raw.last_var  # raw return units
    assert [ep["r"] for ep in scaled.ep_info_buffer] == [ep["r"] for ep in raw.ep_info_buffer]  # the Monitor's
    assert scaled.logger.name_to_value["rollout/cvar"] == raw.logger.name_to_value["rollout/cvar"]


def test_reward_scale_applies_to_cvar_ppo_too() -> None:
    raw = CVaRPPO("MlpPolicy", scripted_env(), **TINY).learn(64)
    scaled = CVaRPPO("MlpPolicy", scripted_env(), reward_scale=1 / 256, **TINY).learn(64)
    np.testing.assert_allclose(scaled.rollout_buffer.rewards, raw.rollout_buffer.rewards / 256, rtol=1e-6)


def test_rollout_normalization_standardises_over_the_whole_rollout() -> None:
    model = CappedPPO("MlpPolicy", scripted_env(), min_cap=-5.0, advantage_normalization="rollout", **TINY).learn(64)
    advantages = model.rollout_buffer.advantages
    assert advantages.size == 128
    assert abs(advantages.mean()) < 1e-5
    assert abs(advantages.std() - 1.0) < 1e-4


def test_recompute_uses_the_current_critic() -> None:
    model = CappedPPO("MlpPolicy", scripted_env(), min_cap=-5.0, recompute_advantages=True, **TINY).learn(64)
    buffer = model.rollout_buffer
    stored = buffer.values.copy()
    model._recompute_advantages()  # with the critic after the update
    with th.no_grad():
        fresh = model.policy.predict_values(buffer.to_torch(buffer.observations)).numpy()
    np.testing.assert_allclose(buffer.values, fresh, rtol=1e-5, atol=1e-6)
    assert not np.allclose(stored, fresh)  # the critic moved in the last epoch
    np.testing.assert_allclose(buffer.returns, buffer.advantages + buffer.values, rtol=1e-5, atol=1e-5)


def test_recompute_before_any_update_reproduces_collection_advantages() -> None:
    model = CappedPPO("MlpPolicy", scripted_env(), min_cap=-5.0, **TINY)
    model.learn(64)  # collect and train once; then collect again without training
    model._setup_learn(64, None, reset_num_timesteps=False)
    from stable_baselines3.common.callbacks import BaseCallback

    class Noop(BaseCallback):
        def _on_step(self) -> bool:
            return True

    callback = Noop()
    callback.init_callback(model)
    model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
    collected = model.rollout_buffer.swap_and_flatten(model.rollout_buffer.advantages.copy())
    from sb3_cvar.common.buffers import flatten_rollout

    flatten_rollout(model.rollout_buffer)
    model._recompute_advantages()
    np.testing.assert_allclose(model.rollout_buffer.advantages, collected, rtol=1e-4, atol=1e-5)


def test_replacement_sampling_draws_from_the_selected_transitions_only() -> None:
    model = CVaRPPO("MlpPolicy", scripted_env(), minibatch_sampling="replacement", cvar_alpha=0.5, **TINY).learn(64)
    buffer = model.rollout_buffer
    selected = set(buffer.selected_indices().tolist())
    batches = list(model._minibatches())
    assert len(batches) == max(1, len(selected) // model.batch_size)
    flat_obs = buffer.observations
    for batch in batches:
        for row in batch.observations.numpy():
            matches = np.flatnonzero((flat_obs == row).all(axis=1))
            assert selected & set(matches.tolist())


def test_huber_value_loss_is_logged_smaller_than_mse_on_large_errors() -> None:
    # Raw returns of this script reach 12, so the critic's first errors are far beyond δ = 1: Huber < MSE / 2.
    mse = CappedPPO("MlpPolicy", scripted_env(), min_cap=-5.0, cap_eta=1.0, initial_cap=20.0, **TINY).learn(64)
    huber = CappedPPO("MlpPolicy", scripted_env(), min_cap=-5.0, cap_eta=1.0, initial_cap=20.0, value_loss="huber",
                      **TINY).learn(64)  # fmt: skip
    assert huber.logger.name_to_value["train/value_loss"] < mse.logger.name_to_value["train/value_loss"] / 2


def test_options_survive_save_and_load(tmp_path: object) -> None:
    options = {"reward_scale": 0.5, "advantage_normalization": "none", "recompute_advantages": True,
               "advantage_std_floor": 2.0, "value_loss": "huber", "minibatch_sampling": "replacement"}  # fmt: skip
    model = MaskableCVaRPPO("MlpPolicy", make_vec_env("CappedAutonomousVehicle-v0", n_envs=1, seed=0), **TINY, **options)
    model.save(tmp_path / "m.zip")  # type: ignore[operator]
    loaded = MaskableCVaRPPO.load(tmp_path / "m.zip")  # type: ignore[operator]
    assert {name: getattr(loaded, name) for name in options} == options


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"reward_scale": 0.0}, "reward_scale must be a positive finite number"),
        ({"reward_scale": float("inf")}, "reward_scale must be a positive finite number"),
        ({"reward_scale": "big"}, "reward_scale must be a positive finite number"),
        ({"advantage_normalization": "batch"}, "advantage_normalization must be one of"),
        ({"advantage_std_floor": -1.0}, "advantage_std_floor must be a non-negative finite number"),
        ({"recompute_advantages": "yes"}, "recompute_advantages must be True or False"),
        ({"value_loss": "l1"}, "value_loss must be one of"),
        ({"minibatch_sampling": "bootstrap"}, "minibatch_sampling must be one of"),
    ],
)
def test_bad_training_options_are_refused_at_construction(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        CappedPPO("MlpPolicy", scripted_env(), **TINY, **kwargs)


def test_std_floor_keeps_pure_noise_advantages_small() -> None:
    # Every episode of this script returns 10, so with the cap far below, every capped return is the cap: the
    # advantages are only critic noise. Standardised, they reach unit size; with a floor they stay as small as they are.
    script = [[[5.0, 5.0]]]
    env = lambda: DummyVecEnv([lambda: ScriptedRewardEnv(script[0])])  # noqa: E731
    kwargs = {**TINY, "min_cap": -5.0, "cap_eta": 0.01, "advantage_normalization": "rollout", "n_epochs": 1}
    plain = CappedPPO("MlpPolicy", env(), **kwargs).learn(64)
    floored = CappedPPO("MlpPolicy", env(), advantage_std_floor=1.0, **kwargs).learn(64)
    assert abs(plain.rollout_buffer.advantages.std() - 1.0) < 1e-3
    raw_std = floored.rollout_buffer.advantages.std()
    assert 0 < raw_std < 0.2  # divided by the floor 1.0, not by their own tiny std


def test_std_floor_is_in_raw_units() -> None:
    model = CappedPPO("MlpPolicy", scripted_env(), min_cap=-5.0, reward_scale=0.5, advantage_std_floor=4.0, **TINY)
    assert model._advantage_scale(th.tensor([0.0, 0.1])) == 2.0
    assert model._advantage_scale(th.tensor([0.0, 10.0])) == pytest.approx(float(th.tensor([0.0, 10.0]).std()))


class RolloutSizes(BaseCallback):
    """Records (env steps before the rollout, transitions collected, rollout buffer size) per rollout."""

    def __init__(self) -> None:
        super().__init__()
        self.sizes: list[tuple[int, int, int]] = []
        self._start = 0

    def _on_rollout_start(self) -> None:
        self._start = self.model.num_timesteps

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        buffer = self.model.rollout_buffer
        self.sizes.append((self._start, self.model.num_timesteps - self._start, buffer.buffer_size * buffer.n_envs))


SCHEDULE_KWARGS = {**TINY, "n_steps": 8, "batch_size": 8, "n_epochs": 1, "n_steps_schedule": {32: 16, 96: 4}}
# Two env copies: 8 steps each (16) until 32 env steps, then 16 each (32) until 96, then 4 each (8).
SCHEDULED_SIZES = [(0, 16, 16), (16, 16, 16), (32, 32, 32), (64, 32, 32), (96, 8, 8), (104, 8, 8)]


@pytest.mark.parametrize(
    ("cls", "env_id", "extra"),
    [
        (CappedPPO, "CappedBetting-v0", {}),
        (CVaRPPO, "CappedBetting-v0", {}),
        (MaskableCappedPPO, "CappedAutonomousVehicle-v0", {"min_cap": -256.0}),
    ],
)
def test_n_steps_schedule_sets_each_rollouts_size(cls: type, env_id: str, extra: dict) -> None:
    model = cls("MlpPolicy", make_vec_env(env_id, n_envs=2, seed=0), **SCHEDULE_KWARGS, **extra)
    sizes = RolloutSizes()
    model.learn(112, callback=sizes)
    assert sizes.sizes == SCHEDULED_SIZES
    assert model.n_steps == 4 and model.num_timesteps == 112
    # A new learn() counts env steps from 0 again, so it starts from the constructor's n_steps.
    again = RolloutSizes()
    model.learn(32, callback=again)
    assert again.sizes == SCHEDULED_SIZES[:2]


def test_n_steps_schedule_survives_save_and_load_and_resumes(tmp_path: object) -> None:
    model = CappedPPO("MlpPolicy", make_vec_env("CappedBetting-v0", n_envs=2, seed=0), **SCHEDULE_KWARGS)
    model.learn(64)
    model.save(tmp_path / "m.zip")  # type: ignore[operator]
    loaded = CappedPPO.load(tmp_path / "m.zip", env=make_vec_env("CappedBetting-v0", n_envs=2, seed=1))  # type: ignore[operator]
    assert loaded.n_steps_schedule == {32: 16, 96: 4} and loaded.n_steps == 16
    assert loaded.rollout_buffer.buffer_size == 16
    sizes = RolloutSizes()
    loaded.learn(48, callback=sizes, reset_num_timesteps=False)  # to 112 env steps in all
    assert sizes.sizes == SCHEDULED_SIZES[3:]
    # A schedule given to load() is checked as the constructor's is.
    with pytest.raises(ValueError, match="n_steps_schedule must be"):
        CappedPPO.load(tmp_path / "m.zip", n_steps_schedule={10: 0})  # type: ignore[operator]


def test_without_a_schedule_every_rollout_has_the_constructors_size() -> None:
    model = CappedPPO(
        "MlpPolicy", make_vec_env("CappedBetting-v0", n_envs=2, seed=0), **{**SCHEDULE_KWARGS, "n_steps_schedule": None}
    )
    sizes = RolloutSizes()
    model.learn(48, callback=sizes)
    assert sizes.sizes == [(0, 16, 16), (16, 16, 16), (32, 16, 16)]


@pytest.mark.parametrize(
    "schedule",
    [{}, [(0, 8)], "500000:2000", {-1: 8}, {10: 0}, {10: 2.5}, {10.5: 8}, {True: 8}, {10: None}, {float("nan"): 8}],
)
def test_bad_n_steps_schedule_is_refused_at_construction(schedule: object) -> None:
    with pytest.raises(ValueError, match=r"n_steps_schedule must be None or a non-empty mapping \{env steps"):
        CappedPPO("MlpPolicy", scripted_env(), **{**TINY, "n_steps_schedule": schedule})


def test_n_steps_schedule_accepts_whole_floats_and_needs_two_transitions_per_rollout() -> None:
    model = CappedPPO("MlpPolicy", scripted_env(), **{**TINY, "n_steps_schedule": {5e5: 2000.0, 0: 64}})
    assert model.n_steps_schedule == {0: 64, 500000: 2000}
    one_env = DummyVecEnv([lambda: ScriptedRewardEnv(SCRIPTS[0])])
    with pytest.raises(ValueError, match="n_steps_schedule: every n_steps times the 1 env copies must be > 1"):
        CappedPPO("MlpPolicy", one_env, **{**TINY, "n_steps_schedule": {100: 1}})


def record_updates(model: object) -> list[tuple[int, float]]:
    """:return: A list that gets (env steps, ent_coef) after each of ``model``'s updates."""
    updates: list[tuple[int, float]] = []
    train = model.train  # type: ignore[attr-defined]

    def recording_train() -> None:
        train()
        updates.append((model.num_timesteps, model.ent_coef))  # type: ignore[attr-defined]

    model.train = recording_train  # type: ignore[attr-defined]
    return updates


ENT_KWARGS = {**TINY, "n_steps": 8, "batch_size": 8, "n_epochs": 1, "ent_coef": 0.25}
# Two env copies, 16 env steps per update: updates at 16, 32, 48, 64 env steps.
ENT_SCHEDULE = {32: -0.5, 64: 0.125}
ENT_UPDATES = [(16, 0.25), (32, -0.5), (48, -0.5), (64, 0.125)]


@pytest.mark.parametrize(
    ("cls", "env_id", "extra"),
    [
        (CappedPPO, "CappedBetting-v0", {}),
        (CappedPPO, "CappedBetting-v0", {"reward_scale": 0.5}),  # the update written here, not SB3's
        (CVaRPPO, "CappedBetting-v0", {}),
        (MaskableCappedPPO, "CappedAutonomousVehicle-v0", {"min_cap": -256.0}),
    ],
)
def test_ent_coef_schedule_sets_each_updates_coefficient(cls: type, env_id: str, extra: dict) -> None:
    model = cls("MlpPolicy", make_vec_env(env_id, n_envs=2, seed=0), **ENT_KWARGS, ent_coef_schedule=ENT_SCHEDULE, **extra)
    updates = record_updates(model)
    model.learn(64)
    assert updates == ENT_UPDATES
    # A new learn() counts env steps from 0 again, so it starts from the constructor's ent_coef.
    updates.clear()
    model.learn(32)
    assert updates == ENT_UPDATES[:2]


@pytest.mark.parametrize("extra", [{}, {"reward_scale": 0.5}])
def test_scheduled_ent_coef_trains_as_the_same_constant_coefficient(extra: dict) -> None:
    def trained(**kwargs: object) -> list[th.Tensor]:
        model = CappedPPO("MlpPolicy", make_vec_env("CappedBetting-v0", n_envs=2, seed=0), **{**ENT_KWARGS, **extra, **kwargs})
        model.learn(48)
        return parameters(model)

    scheduled = trained(ent_coef=0.0, ent_coef_schedule={0: -0.5})
    constant = trained(ent_coef=-0.5)
    unscheduled = trained(ent_coef=0.0)
    assert all(th.equal(a, b) for a, b in zip(scheduled, constant, strict=True))
    assert not all(th.equal(a, b) for a, b in zip(scheduled, unscheduled, strict=True))


def test_ent_coef_schedule_survives_save_and_load_and_resumes(tmp_path: object) -> None:
    model = CappedPPO(
        "MlpPolicy", make_vec_env("CappedBetting-v0", n_envs=2, seed=0), **ENT_KWARGS, ent_coef_schedule=ENT_SCHEDULE
    )
    model.learn(32)
    model.save(tmp_path / "m.zip")  # type: ignore[operator]
    loaded = CappedPPO.load(tmp_path / "m.zip", env=make_vec_env("CappedBetting-v0", n_envs=2, seed=1))  # type: ignore[operator]
    assert loaded.ent_coef_schedule == ENT_SCHEDULE and loaded.ent_coef == -0.5
    updates = record_updates(loaded)
    loaded.learn(32, reset_num_timesteps=False)
    assert updates == ENT_UPDATES[2:]
    # A fresh learn() after loading goes back to the constructor's coefficient before the first entry.
    updates.clear()
    loaded.learn(16)
    assert updates == ENT_UPDATES[:1]
    with pytest.raises(ValueError, match="ent_coef_schedule must be"):
        CappedPPO.load(tmp_path / "m.zip", ent_coef_schedule={10: "high"})  # type: ignore[operator]


@pytest.mark.parametrize(
    "schedule",
    [{}, [(0, 0.1)], {-1: 0.1}, {10: "0.1"}, {10: float("nan")}, {10: float("inf")}, {10: True}, {10.5: 0.1}, {10: None}],
)
def test_bad_ent_coef_schedule_is_refused_at_construction(schedule: object) -> None:
    with pytest.raises(ValueError, match=r"ent_coef_schedule must be None or a non-empty mapping \{env steps"):
        CappedPPO("MlpPolicy", scripted_env(), **{**TINY, "ent_coef_schedule": schedule})


# One env copy, 4 one-step episodes per rollout, all with the same return, so each rollout's batch CVaR is that return:
# -50, -10, -50, 5 (then cyclically).
CVAR_SCRIPT = [[-50.0]] * 4 + [[-10.0]] * 4 + [[-50.0]] * 4 + [[5.0]] * 4
CVAR_KWARGS = {**TINY, "n_steps": 4, "batch_size": 4, "n_epochs": 1, "ent_coef": 0.25, "cvar_alpha": 0.5}


def cvar_env() -> DummyVecEnv:
    return DummyVecEnv([lambda: ScriptedRewardEnv(CVAR_SCRIPT)])


@pytest.mark.parametrize("cls", [CappedPPO, CVaRPPO])
def test_ent_coef_cvar_schedule_switches_once_a_batch_cvar_reaches_a_level_and_stays(cls: type) -> None:
    model = cls("MlpPolicy", cvar_env(), **CVAR_KWARGS, ent_coef_cvar_schedule={-20: -0.5, 0: 0.125})
    updates = record_updates(model)
    model.learn(16)
    # -50: below every level (the constructor's 0.25); -10 reaches -20; -50 again keeps it; 5 reaches 0.
    assert updates == [(4, 0.25), (8, -0.5), (12, -0.5), (16, 0.125)]
    assert model.ent_coef_cvar_level == 0.0 and model.last_batch_cvar == 5.0
    # A new learn() (num_timesteps reset) starts with no level reached (its first batch, at -50, reaches none).
    updates.clear()
    model.learn(4)
    assert updates == [(4, 0.25)] and model.ent_coef_cvar_level is None


def test_ent_coef_cvar_schedule_overrides_the_step_schedule_once_reached() -> None:
    model = CappedPPO("MlpPolicy", cvar_env(), **CVAR_KWARGS, ent_coef_schedule={0: 0.5, 12: 0.0625},
                      ent_coef_cvar_schedule={-20: -0.5})  # fmt: skip
    updates = record_updates(model)
    model.learn(8)
    assert updates == [(4, 0.5), (8, -0.5)]
    # Without a level reached, the step schedule decides (here: a script that never gets above -50).
    low = CappedPPO("MlpPolicy", DummyVecEnv([lambda: ScriptedRewardEnv([[-50.0]])]), **CVAR_KWARGS,
                    ent_coef_schedule={0: 0.5, 12: 0.0625}, ent_coef_cvar_schedule={-20: -0.5})  # fmt: skip
    low_updates = record_updates(low)
    low.learn(16)
    assert low_updates == [(4, 0.5), (8, 0.5), (12, 0.0625), (16, 0.0625)] and low.ent_coef_cvar_level is None


def test_a_rollout_without_finished_episodes_reaches_no_level() -> None:
    # Episodes of 6 steps, rollouts of 4: the first rollout ends none (batch CVaR NaN), the second ends one (-60).
    model = CappedPPO("MlpPolicy", DummyVecEnv([lambda: ScriptedRewardEnv([[-10.0] * 6])]), **CVAR_KWARGS,
                      ent_coef_cvar_schedule={-1000: -0.5})  # fmt: skip
    updates = record_updates(model)
    with pytest.warns(RuntimeWarning, match="no episode finished"):
        model.learn(8)
    assert updates == [(4, 0.25), (8, -0.5)]


def test_ent_coef_cvar_level_survives_save_and_load(tmp_path: object) -> None:
    model = CappedPPO("MlpPolicy", cvar_env(), **CVAR_KWARGS, ent_coef_cvar_schedule={-20: -0.5})
    model.learn(8)
    model.save(tmp_path / "m.zip")  # type: ignore[operator]
    loaded = CappedPPO.load(tmp_path / "m.zip", env=cvar_env())  # type: ignore[operator]
    assert loaded.ent_coef_cvar_schedule == {-20.0: -0.5} and loaded.ent_coef_cvar_level == -20.0
    updates = record_updates(loaded)
    loaded.learn(4, reset_num_timesteps=False)  # the loaded env starts the script again: a batch at -50
    assert updates == [(12, -0.5)]
    with pytest.raises(ValueError, match="ent_coef_cvar_schedule must be"):
        CappedPPO.load(tmp_path / "m.zip", ent_coef_cvar_schedule={-20: "low"})  # type: ignore[operator]


@pytest.mark.parametrize(
    "schedule", [{}, [(-20, 0.1)], {"x": 0.1}, {float("nan"): 0.1}, {-20: float("inf")}, {-20: True}, {True: 0.1}, {-20: None}]
)
def test_bad_ent_coef_cvar_schedule_is_refused_at_construction(schedule: object) -> None:
    with pytest.raises(ValueError, match=r"ent_coef_cvar_schedule must be None or a non-empty mapping \{batch CVaR level"):
        CappedPPO("MlpPolicy", scripted_env(), **{**TINY, "ent_coef_cvar_schedule": schedule})


def test_ent_coef_cvar_start_delays_a_level_reached_before_it() -> None:
    model = CappedPPO("MlpPolicy", cvar_env(), **CVAR_KWARGS, ent_coef_cvar_schedule={-20: -0.5}, ent_coef_cvar_start=12)
    updates = record_updates(model)
    model.learn(16)
    # The batch at 8 env steps (-10) reaches -20, but its coefficient applies only from 12 (whose own batch is -50).
    assert updates == [(4, 0.25), (8, 0.25), (12, -0.5), (16, -0.5)]
    assert CappedPPO("MlpPolicy", cvar_env(), **CVAR_KWARGS, ent_coef_cvar_start=7e5).ent_coef_cvar_start == 700_000


@pytest.mark.parametrize("start", [-1, 10.5, "12", None, True, float("nan")])
def test_bad_ent_coef_cvar_start_is_refused_at_construction(start: object) -> None:
    with pytest.raises(ValueError, match=r"ent_coef_cvar_start must be a whole number of env steps >= 0"):
        CappedPPO("MlpPolicy", scripted_env(), **{**TINY, "ent_coef_cvar_start": start})
