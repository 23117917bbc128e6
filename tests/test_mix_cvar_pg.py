"""MIX (Luo et al. 2024): the mixture formula, the frozen risk-neutral policy, save/load, bad input, RL Zoo."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv
from zoo_cli import run, train_args

import sb3_cvar  # noqa: F401  (registers CappedBetting-v0)
from sb3_cvar import MixCVaRPG, cvar
from sb3_cvar.callbacks import evaluate_returns


class TinyEnv(gym.Env):
    """Four-step episodes; the reward depends on the action, so returns differ. Observation: ``[t / 4, 1]``.

    :param n_actions: Size of the Discrete action space.
    :param obs_dim: Observation size (to build a mismatching env).
    :param continuous: Use a Box action space instead.
    """

    def __init__(self, n_actions: int = 3, obs_dim: int = 2, continuous: bool = False) -> None:
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(obs_dim,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,)) if continuous else spaces.Discrete(n_actions)
        self.t = 0

    def _obs(self) -> np.ndarray:
        obs = np.ones(self.observation_space.shape, dtype=np.float32)
        obs[0] = self.t / 4
        return obs

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        reward = float(np.sum(action)) - 1.0 + 0.1 * self.t
        return self._obs(), reward, self.t >= 4, False, {}


def tiny_env(**kwargs: Any) -> DummyVecEnv:
    return DummyVecEnv([lambda: TinyEnv(**kwargs)])


@pytest.fixture
def risk_neutral_zip(tmp_path: Path) -> Path:
    """A small PPO, trained a little so that its policy is not uniform."""
    ppo = PPO("MlpPolicy", tiny_env(), n_steps=32, batch_size=16, n_epochs=2, learning_rate=3e-3, seed=3,
              policy_kwargs=dict(net_arch=[8]))
    ppo.learn(64)
    path = tmp_path / "risk_neutral.zip"
    ppo.save(path)
    return path


def mix_model(path: Path, env: DummyVecEnv | None = None, **kwargs: Any) -> MixCVaRPG:
    settings: dict[str, Any] = dict(n_steps=32, batch_size=8, n_epochs=2, learning_rate=1e-2, cvar_alpha=0.5, seed=0,
                                    policy_kwargs=dict(net_arch=[16], weight_net_arch=[8]))
    settings.update(kwargs)
    return MixCVaRPG("MlpPolicy", env or tiny_env(), risk_neutral_model=str(path), **settings)


OBS = th.as_tensor(np.stack([[t / 4, 1.0] for t in range(4)] + [[0.3, -0.7]]).astype(np.float32))


def test_action_probabilities_equal_the_mixture_formula(risk_neutral_zip: Path) -> None:
    model = mix_model(risk_neutral_zip)
    policy = model.policy
    with th.no_grad():
        policy.weight_net[-1].bias.fill_(0.8)  # so that w(s) is far from 1/2
        # Each part computed on its own: π_θ as a plain ActorCriticPolicy, π_rn straight from the PPO zip.
        p_theta = ActorCriticPolicy.get_distribution(policy, OBS).distribution.probs
        p_rn = PPO.load(risk_neutral_zip, device="cpu").policy.get_distribution(OBS).distribution.probs
        w = th.sigmoid(policy.weight_net(OBS)).squeeze(-1)
        expected = w[:, None] * p_theta + (1 - w[:, None]) * p_rn
        mixture = policy.get_distribution(OBS).distribution.probs
        _, log_prob, _ = policy.evaluate_actions(OBS, th.tensor([0, 1, 2, 1, 0]))
    assert not th.allclose(p_theta, p_rn, atol=1e-3)  # the mixture is not trivially one of its parts
    assert th.all((w > 0.6) & (w < 0.8))
    th.testing.assert_close(mixture, expected)
    th.testing.assert_close(policy.mixture_weight(OBS), w)
    th.testing.assert_close(log_prob, th.log(expected[th.arange(5), th.tensor([0, 1, 2, 1, 0])]))


def test_component_log_probs_are_sb3s_distributions_to_the_last_bit(risk_neutral_zip: Path) -> None:
    """The rollout's shortcut (no distribution objects) gives exactly what SB3's and torch's distributions give."""
    policy = mix_model(risk_neutral_zip).policy
    with th.no_grad():
        log_p_theta, log_p_rn = policy.component_log_probs(OBS)
        assert th.equal(log_p_theta, ActorCriticPolicy.get_distribution(policy, OBS).distribution.logits)
        assert th.equal(log_p_rn, policy.risk_neutral_policy.get_distribution(OBS).distribution.logits)
        actions, values, log_prob = policy(OBS)
        assert th.equal(log_prob, policy.get_distribution(OBS).log_prob(actions))
    assert values.shape == (5, 1)  # stand-ins: CVaR-PG reads no values and never trains the value head


def test_a_risk_neutral_policy_with_its_own_distribution_is_asked_through_it(risk_neutral_zip: Path) -> None:
    policy = mix_model(risk_neutral_zip).policy
    calls = []

    class Overriding(type(policy.risk_neutral_policy)):  # type: ignore[misc]
        def get_distribution(self, obs: th.Tensor) -> Any:
            calls.append(len(obs))
            return super().get_distribution(obs)

    policy.risk_neutral_policy.__class__ = Overriding
    with th.no_grad():
        policy.component_log_probs(OBS)
    assert calls == [5]


def test_risk_neutral_weights_never_change_during_learn(risk_neutral_zip: Path) -> None:
    model = mix_model(risk_neutral_zip)
    original = PPO.load(risk_neutral_zip, device="cpu").policy.state_dict()
    trainable = {name: value.clone() for name, value in model.policy.state_dict().items() if "risk_neutral" not in name}
    optimised = {id(parameter) for group in model.policy.optimizer.param_groups for parameter in group["params"]}
    assert not optimised & {id(parameter) for parameter in model.policy.risk_neutral_policy.parameters()}

    model.learn(96)

    for name, value in model.policy.risk_neutral_policy.state_dict().items():
        assert th.equal(value, original[name]), name
    state = model.policy.state_dict()
    changed = [name for name, value in trainable.items() if not th.equal(state[name], value)]
    assert any(name.startswith("weight_net") for name in changed) and any(name.startswith("action_net") for name in changed)


def test_save_load_keeps_the_whole_mixture(risk_neutral_zip: Path, tmp_path: Path) -> None:
    model = mix_model(risk_neutral_zip, cvar_alpha=0.3)
    model.learn(32)
    model.save(tmp_path / "mix.zip")
    risk_neutral_zip.unlink()  # a loaded model must not need the original zip
    loaded = MixCVaRPG.load(tmp_path / "mix.zip", env=tiny_env())
    assert loaded.cvar_alpha == 0.3
    for name, value in model.policy.state_dict().items():
        assert th.equal(loaded.policy.state_dict()[name], value), name
    with th.no_grad():
        probs = loaded.policy.get_distribution(OBS).distribution.probs
        th.testing.assert_close(probs, model.policy.get_distribution(OBS).distribution.probs)
    obs = OBS.numpy()
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    before = {name: value.clone() for name, value in loaded.policy.risk_neutral_policy.state_dict().items()}
    loaded.learn(32, reset_num_timesteps=False)  # still frozen after loading
    assert all(th.equal(value, before[name]) for name, value in loaded.policy.risk_neutral_policy.state_dict().items())


def test_missing_risk_neutral_model_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match=r"risk_neutral_model is required: the path of the SB3 PPO \.zip"):
        MixCVaRPG("MlpPolicy", tiny_env())


def test_unreadable_risk_neutral_model_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="risk_neutral_model: no such file"):
        MixCVaRPG("MlpPolicy", tiny_env(), risk_neutral_model=str(tmp_path / "missing.zip"))
    (tmp_path / "junk.zip").write_text("not a zip")
    with pytest.raises(ValueError, match=r"risk_neutral_model: .* is not a readable SB3 model"):
        MixCVaRPG("MlpPolicy", tiny_env(), risk_neutral_model=str(tmp_path / "junk.zip"))


@pytest.mark.parametrize(
    ("env_kwargs", "message"),
    [(dict(n_actions=4), "has action space Discrete\\(3\\), but the env's action space is Discrete\\(4\\)"),
     (dict(obs_dim=3), "has observation space Box.*but the env's observation space is Box")],
)
def test_space_mismatch_names_risk_neutral_model(risk_neutral_zip: Path, env_kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=f"risk_neutral_model .*risk_neutral.zip' {message}"):
        mix_model(risk_neutral_zip, env=tiny_env(**env_kwargs))


def test_continuous_actions_are_refused(risk_neutral_zip: Path) -> None:
    with pytest.raises(ValueError, match="MixCVaRPG supports Discrete action spaces only"):
        mix_model(risk_neutral_zip, env=tiny_env(continuous=True))


def test_cvar_pg_checks_apply(risk_neutral_zip: Path) -> None:
    with pytest.raises(ValueError, match=r"cvar_alpha must be in \(0, 1\]"):
        mix_model(risk_neutral_zip, cvar_alpha=0.0)


def _betting_cvar(model: MixCVaRPG, n_episodes: int = 1000, seed: int = 123) -> float:
    """CVaR_0.2 of ``n_episodes`` stochastic-policy episodes of the betting game (fixed env seeds)."""
    returns, _ = evaluate_returns(model, make_vec_env("CappedBetting-v0", n_envs=20, seed=seed), n_episodes)
    return cvar(returns, 0.2)


@pytest.mark.slow
def test_learns_the_betting_games_never_lose_behaviour_better_than_chance(tmp_path: Path) -> None:
    """
    30k steps of MIX on the betting game with an untrained (near-uniform) PPO as π_rn (budget: about 20 s on one
    core, under 60 s on a loaded one): CVaR_0.2 over 1000 evaluation episodes must beat the untrained mixture's
    (same seed) by a clear margin; a uniformly random bettor scores about -15, never betting 0.
    """
    betting = make_vec_env("CappedBetting-v0", n_envs=4, seed=0)
    PPO("MlpPolicy", betting, seed=0, policy_kwargs=dict(net_arch=[32])).save(tmp_path / "rn.zip")
    settings: dict[str, Any] = dict(n_steps=250, batch_size=256, n_epochs=5, learning_rate=3e-3, max_grad_norm=1.0,
                                    cvar_alpha=0.2, seed=0, policy_kwargs=dict(net_arch=[32]))
    untrained = MixCVaRPG("MlpPolicy", betting, risk_neutral_model=str(tmp_path / "rn.zip"), **settings)
    trained = MixCVaRPG("MlpPolicy", make_vec_env("CappedBetting-v0", n_envs=4, seed=0),
                        risk_neutral_model=str(tmp_path / "rn.zip"), **settings).learn(30_000)
    before, after = _betting_cvar(untrained), _betting_cvar(trained)
    assert before < -12
    assert after > before + 4, (before, after)


@pytest.mark.slow
def test_rl_zoo_trains_mix_cvar_pg(tmp_path: Path) -> None:
    # mix_cvar_pg.yml has a `default:` row, so only the risk-neutral model and small sizes come from -params.
    ppo = PPO("MlpPolicy", make_vec_env("CappedBetting-v0", n_envs=1), n_steps=64, batch_size=32, n_epochs=1,
              policy_kwargs=dict(net_arch=[8]))
    ppo.save(tmp_path / "rn.zip")
    params = [f"risk_neutral_model:'{tmp_path / 'rn.zip'}'", "n_envs:2", "n_steps:500", "batch_size:50", "n_epochs:1",
              "policy_kwargs:dict(net_arch=[16])"]  # fmt: skip
    run(train_args("mix_cvar_pg", "CappedBetting-v0", 2000, params, "--seed", "0"), tmp_path)
    saved = list((tmp_path / "logs" / "mix_cvar_pg").glob("CappedBetting-v0_*/CappedBetting-v0.zip"))
    assert len(saved) == 1
    model = MixCVaRPG.load(saved[0])
    for name, value in ppo.policy.state_dict().items():
        assert th.equal(model.policy.risk_neutral_policy.state_dict()[name], value), name
