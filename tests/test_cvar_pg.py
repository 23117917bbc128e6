"""CVaR-PG (Tamar et al. 2015; Mead et al. 2025, Equation 6): gradient, episode selection, bad input, RL Zoo."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
import yaml
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
from zoo_cli import run, train_args

import sb3_cvar  # noqa: F401  (registers CappedBetting-v0)
from sb3_cvar import CVaRPG, MaskableCVaRPG, cvar
from sb3_cvar.callbacks import evaluate_returns
from sb3_cvar.common.episodes import EpisodeReturns
from sb3_cvar.cvar_pg import CVaRPGRolloutBuffer, cvar_pg_episode_weights, equation_6_loss
from sb3_cvar.zoo import HYPERPARAMS_DIR


class VaryingReturnEnv(gym.Env):
    """
    Episodes of cyclically varying lengths and rewards that depend on the action, so returns differ and
    episodes straddle rollout boundaries. Observation: ``[t / 5, episode index mod 7 / 7]``.

    :param lengths: Episode lengths, played cyclically.
    :param offset: Shifts the cycle (so that env copies differ).
    """

    def __init__(self, lengths: tuple[int, ...] = (3, 5, 2, 4), offset: int = 0) -> None:
        self.lengths = lengths
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Discrete(3)
        self.episode = offset - 1
        self.t = 0

    def _obs(self) -> np.ndarray:
        return np.array([self.t / 5, (self.episode % 7) / 7], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.episode += 1
        self.t = 0
        return self._obs(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        reward = 0.9 * float(action) - 1.0 + 0.37 * (self.episode % 3) + 0.11 * self.t
        self.t += 1
        return self._obs(), reward, self.t >= self.lengths[self.episode % len(self.lengths)], False, {}


class MaskedVaryingReturnEnv(VaryingReturnEnv):
    """:class:`VaryingReturnEnv` with sb3-contrib's ``action_masks()``: action 2 (the best-paid) only at even steps."""

    def action_masks(self) -> np.ndarray:
        return np.array([True, True, self.t % 2 == 0])


class NaNRewardEnv(VaryingReturnEnv):
    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        obs, _, terminated, truncated, info = super().step(action)
        return obs, float("nan"), terminated, truncated, info


def make_env(n_envs: int = 2, masked: bool = False) -> DummyVecEnv:
    env_class = MaskedVaryingReturnEnv if masked else VaryingReturnEnv
    return DummyVecEnv([lambda i=i: env_class(offset=i) for i in range(n_envs)])


def _tiny_sgd_model(env: DummyVecEnv, alpha: float = 0.3, n_steps: int = 16, algo: type[CVaRPG] = CVaRPG) -> CVaRPG:
    # Plain SGD, one full-batch step, no clipping: the parameter change is exactly -lr * (loss gradient).
    return algo(
        "MlpPolicy",
        env,
        n_steps=n_steps,
        batch_size=10_000,
        n_epochs=1,
        cvar_alpha=alpha,
        learning_rate=0.5,
        max_grad_norm=1e9,
        policy_kwargs=dict(net_arch=[8], optimizer_class=th.optim.SGD, optimizer_kwargs={}),
        seed=0,
    )


def _equation_6_gradient(
    model: CVaRPG, buffer: RolloutBuffer, final_dones: np.ndarray, alpha: float, use_masks: bool = True
) -> list[th.Tensor]:
    """
    Equation 6 from the raw buffer contents, independently of the algorithm's bookkeeping:
    episodes are segmented with SB3's ``episode_starts`` and the final ``dones``; returns are summed from the stored
    rewards; VaR is ``numpy.quantile(..., method="inverted_cdf")``. With ``use_masks`` and a buffer that stored
    action masks, ``log π`` is that of the masked distribution (the one that acted).
    """
    masks = getattr(buffer, "action_masks", None) if use_masks else None
    n_steps, n_envs = buffer.rewards.shape
    episodes = []  # (env, first step, last step, return)
    for env in range(n_envs):
        start = 0 if buffer.episode_starts[0, env] else None  # None: began in an earlier rollout
        for step in range(n_steps):
            if step > 0 and buffer.episode_starts[step, env]:
                if start is not None:
                    episodes.append((env, start, step - 1, float(buffer.rewards[start:step, env].sum())))
                start = step
        if final_dones[env] and start is not None:
            episodes.append((env, start, n_steps - 1, float(buffer.rewards[start:, env].sum())))
    returns = np.array([episode[3] for episode in episodes])
    value_at_risk = float(np.quantile(returns, alpha, method="inverted_cdf"))
    policy = model.policy
    objective = th.zeros(())
    for env, first, last, episode_return in episodes:
        if episode_return <= value_at_risk:
            obs = th.as_tensor(buffer.observations[first : last + 1, env])
            actions = th.as_tensor(buffer.actions[first : last + 1, env]).long().flatten()
            if masks is None:
                log_probs = policy.get_distribution(obs).log_prob(actions)
            else:
                log_probs = policy.get_distribution(obs, action_masks=masks[first : last + 1, env]).log_prob(actions)
            objective = objective + (episode_return - value_at_risk) * log_probs.sum()
    objective = objective / (alpha * len(episodes))
    parameters = [parameter for parameter in policy.parameters() if parameter.requires_grad]
    return list(th.autograd.grad(objective, parameters, allow_unused=True))


@pytest.mark.parametrize("algo", [CVaRPG, MaskableCVaRPG])
@pytest.mark.parametrize("rollouts", [1, 2])
def test_full_batch_gradient_equals_equation_6(rollouts: int, algo: type[CVaRPG]) -> None:
    # Rollout 2 starts mid-episode in both env copies: those episodes must be left out of N, VaR and the sum.
    # MaskableCVaRPG: the gradient is that of the masked log-probabilities, which differ from the unmasked ones.
    alpha = 0.4
    masked = algo is MaskableCVaRPG
    model = _tiny_sgd_model(make_env(masked=masked), alpha, algo=algo)
    _, callback = model._setup_learn(10_000, None)
    for _ in range(rollouts):
        before = [parameter.detach().clone() for parameter in model.policy.parameters()]
        assert model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
        buffer = model.rollout_buffer
        raw = (buffer.observations.copy(), buffer.actions.copy(), buffer.rewards.copy(), buffer.episode_starts.copy())
        expected = _equation_6_gradient(model, buffer, np.asarray(model._last_episode_starts), alpha)
        if masked:
            unmasked = _equation_6_gradient(model, buffer, np.asarray(model._last_episode_starts), alpha, use_masks=False)
            assert any(
                a is not None and not th.allclose(a, b, rtol=1e-3, atol=1e-5) for a, b in zip(expected, unmasked, strict=True)
            )
            odd_steps = buffer.action_masks[..., 2] == 0
            assert odd_steps.any() and not np.any(buffer.actions[..., 0][odd_steps] == 2)
        model.train()
    if rollouts == 2:
        assert not raw[3][0].any(), "test setup: rollout 2 should begin mid-episode in every env copy"
    lr = 0.5
    compared = 0
    for old, new, grad in zip(before, model.policy.parameters(), expected, strict=True):
        ascent = (new.detach() - old) / lr  # SGD: θ' = θ - lr ∇loss = θ + lr ∇J
        if grad is None:  # the unused value head
            assert th.equal(new.detach(), old)
            continue
        np.testing.assert_allclose(ascent.numpy(), grad.numpy(), rtol=1e-4, atol=1e-6)
        compared += 1
    assert compared >= 4  # the actor's layers were all checked
    assert any(grad is not None and grad.abs().sum() > 0 for grad in expected)


def test_minibatch_gradients_average_to_the_full_batch_gradient() -> None:
    # Equal-size minibatches partitioning the selected transitions: their mean gradient is the full-batch one
    # (each is an unbiased estimate of Equation 6, none is 1/k of it).
    generator = th.Generator().manual_seed(0)
    theta = th.randn(12, generator=generator, requires_grad=True)
    features = th.randn(12, 12, generator=generator)
    weights = -th.rand(12, generator=generator)

    def gradient(indices: th.Tensor) -> th.Tensor:
        log_prob = th.nn.functional.logsigmoid(features[indices] @ theta)
        (grad,) = th.autograd.grad(equation_6_loss(log_prob, weights[indices], 12, 5, 0.2), theta)
        return grad

    full = gradient(th.arange(12))
    by_hand = -(weights * th.nn.functional.logsigmoid(features @ theta)).sum() / (0.2 * 5)  # -(1/(αN)) Σ w log π
    th.testing.assert_close(full, th.autograd.grad(by_hand, theta)[0])
    minibatches = th.randperm(12, generator=generator).reshape(3, 4)
    th.testing.assert_close(th.stack([gradient(batch) for batch in minibatches]).mean(0), full)


def _record(episodes: EpisodeReturns, rewards: list[list[float]], dones: list[list[bool]]) -> None:
    for step_rewards, step_dones in zip(rewards, dones, strict=True):
        episodes.record(np.array(step_rewards), np.array(step_dones))


ROLLOUT_REWARDS = [[-40, 0], [-2, -1], [-3, -3], [1, -2], [3, -2], [0, 9], [-50, -50]]
ROLLOUT_DONES = [[1, 0], [0, 1], [1, 0], [0, 0], [1, 1], [0, 1], [0, 0]]


def test_only_complete_worst_alpha_episodes_contribute() -> None:
    episodes = EpisodeReturns(n_envs=2)
    _record(episodes, rewards=[[-60, 1]], dones=[[0, 1]])  # previous rollout: env 0 mid-episode, env 1 just ended
    episodes.begin_rollout()
    # env 0: an episode carried over from the previous rollout (ends at step 0), then -5 (steps 1-2), then +4
    # (steps 3-4), then one still running. env 1 (fresh): -1 (steps 0-1), -7 (steps 2-4), +9 (step 5), running.
    _record(
        episodes,
        rewards=ROLLOUT_REWARDS,
        dones=ROLLOUT_DONES,
    )
    selection = cvar_pg_episode_weights(episodes, n_steps=7, alpha=0.4)
    # Complete: -5, 4, -1, -7, 9 (the -100 carry-over and the running ones are out); VaR_0.4 = 2nd smallest = -5.
    assert selection.n_episodes == 5
    assert selection.value_at_risk == -5
    expected_mask = np.zeros((7, 2), dtype=bool)
    expected_mask[1:3, 0] = True  # R = -5 = VaR: selected, weight 0
    expected_mask[2:5, 1] = True  # R = -7: weight -2
    np.testing.assert_array_equal(selection.mask, expected_mask)
    expected_weights = np.zeros((7, 2), dtype=np.float32)
    expected_weights[2:5, 1] = -2.0
    np.testing.assert_array_equal(selection.weights, expected_weights)

    # Had env 0 been fresh, its first episode (here -40) would be complete: VaR_0.4 of 6 returns is the 3rd smallest.
    fresh_episodes = EpisodeReturns(n_envs=2)
    fresh_episodes.begin_rollout()
    _record(fresh_episodes, rewards=ROLLOUT_REWARDS, dones=ROLLOUT_DONES)
    fresh = cvar_pg_episode_weights(fresh_episodes, n_steps=7, alpha=0.4)
    assert fresh.n_episodes == 6 and fresh.value_at_risk == -5 and fresh.mask[0, 0] and fresh.weights[0, 0] == -35


def test_no_complete_episode_skips_the_update_with_a_warning() -> None:
    env = DummyVecEnv([lambda: VaryingReturnEnv(lengths=(50,))])
    model = CVaRPG("MlpPolicy", env, n_steps=10, batch_size=8, n_epochs=1, policy_kwargs=dict(net_arch=[4]), seed=0)
    before = [parameter.detach().clone() for parameter in model.policy.parameters()]
    with pytest.warns(RuntimeWarning, match="CVaRPG: no episode finished in this rollout, so no transition was selected"):
        model.learn(10)
    assert all(th.equal(a, b) for a, b in zip(before, model.policy.parameters(), strict=True))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(cvar_alpha=0.0), r"cvar_alpha must be in \(0, 1\]"),
        (dict(cvar_alpha=1.5), r"cvar_alpha must be in \(0, 1\]"),
        (dict(cvar_alpha=float("nan")), r"cvar_alpha must be in \(0, 1\]"),
        (dict(cvar_alpha="high"), r"cvar_alpha must be a number in \(0, 1\]"),
        (dict(n_steps=0), r"n_steps must be an integer >= 1"),
        (dict(batch_size=0), r"batch_size must be an integer >= 1"),
        (dict(batch_size=2.5), r"batch_size must be an integer >= 1"),
        (dict(n_epochs=0), r"n_epochs must be an integer >= 1"),
        (dict(max_grad_norm=0.0), r"max_grad_norm must be a finite number > 0"),
        (dict(ent_coef=-0.1), r"ent_coef must be a finite number >= 0"),
        (dict(rollout_buffer_class=RolloutBuffer), r"rollout_buffer_class must be CVaRPGRolloutBuffer"),
    ],
)
def test_bad_input_is_a_clear_error_at_construction(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        CVaRPG("MlpPolicy", make_env(1), **kwargs)


def test_reward_normalisation_is_refused() -> None:
    with pytest.raises(ValueError, match="norm_reward=True"):
        CVaRPG("MlpPolicy", VecNormalize(make_env(1), norm_reward=True))


def test_non_finite_reward_names_env_and_step() -> None:
    env = DummyVecEnv([lambda: VaryingReturnEnv(), lambda: NaNRewardEnv()])
    model = CVaRPG("MlpPolicy", env, n_steps=8, batch_size=8, policy_kwargs=dict(net_arch=[4]))
    with pytest.raises(ValueError, match=r"env 1 returned a non-finite reward .* at its step 1"):
        model.learn(16)


@pytest.mark.parametrize("algo", [CVaRPG, MaskableCVaRPG])
def test_save_load_round_trip(tmp_path: Path, algo: type[CVaRPG]) -> None:
    masked = algo is MaskableCVaRPG
    model = algo("MlpPolicy", make_env(masked=masked), n_steps=16, batch_size=8, n_epochs=2, cvar_alpha=0.35, seed=1,
                 policy_kwargs=dict(net_arch=[8]))
    model.learn(64)
    model.save(tmp_path / "cvar_pg.zip")
    loaded = algo.load(tmp_path / "cvar_pg.zip", env=make_env(masked=masked))
    assert (loaded.cvar_alpha, loaded.batch_size, loaded.n_epochs, loaded.n_steps) == (0.35, 8, 2, 16)
    assert type(loaded.policy) is type(model.policy) and loaded.rollout_buffer_class is algo.weight_buffer_classes[0]
    obs = np.random.default_rng(0).normal(size=(20, 2)).astype(np.float32)
    obs_tensor = th.as_tensor(obs)
    np.testing.assert_allclose(
        loaded.policy.get_distribution(obs_tensor).distribution.probs.detach().numpy(),
        model.policy.get_distribution(obs_tensor).distribution.probs.detach().numpy(),
    )
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    if masked:  # predict() honours action masks: with only action 1 allowed, action 1 it is
        only_one = np.tile([False, True, False], (len(obs), 1))
        assert np.all(loaded.predict(obs, action_masks=only_one)[0] == 1)
    loaded.learn(32, reset_num_timesteps=False)  # training resumes
    assert loaded.num_timesteps == 96


def test_maskable_cvar_pg_refuses_unmasked_buffers_and_policies() -> None:
    from stable_baselines3.common.policies import ActorCriticPolicy

    with pytest.raises(ValueError, match=r"policy must be a MaskableActorCriticPolicy"):
        MaskableCVaRPG(ActorCriticPolicy, make_env(masked=True))
    with pytest.raises(ValueError, match=r"rollout_buffer_class must be MaskableCVaRPGRolloutBuffer"):
        MaskableCVaRPG("MlpPolicy", make_env(masked=True), rollout_buffer_class=CVaRPGRolloutBuffer)


def _betting_cvar(model: CVaRPG, n_episodes: int = 1000, seed: int = 123) -> float:
    """CVaR_0.2 of ``n_episodes`` stochastic-policy episodes of the betting game (fixed env seeds)."""
    returns, _ = evaluate_returns(model, make_vec_env("CappedBetting-v0", n_envs=20, seed=seed), n_episodes)
    return cvar(returns, 0.2)


BETTING_SMOKE = dict(n_steps=250, batch_size=256, n_epochs=5, learning_rate=3e-3, max_grad_norm=1.0, cvar_alpha=0.2,
                     seed=0, policy_kwargs=dict(net_arch=[32]))


@pytest.mark.slow
def test_learns_the_betting_games_never_lose_behaviour_better_than_chance() -> None:
    """
    30k steps of CVaR-PG on the betting game (budget: about 20 s on one core, under 60 s on a loaded one): the
    CVaR_0.2 of 1000 evaluation episodes must beat the untrained policy's (same seed) by a clear margin. A uniformly
    random bettor has CVaR_0.2 of about -15 (it loses its 16 tokens in the worst 20%); never betting scores 0.
    """
    untrained = CVaRPG("MlpPolicy", make_vec_env("CappedBetting-v0", n_envs=4, seed=0), **BETTING_SMOKE)
    trained = CVaRPG("MlpPolicy", make_vec_env("CappedBetting-v0", n_envs=4, seed=0), **BETTING_SMOKE).learn(30_000)
    before, after = _betting_cvar(untrained), _betting_cvar(trained)
    assert before < -12
    assert after > before + 4, (before, after)


@pytest.mark.parametrize("algo", ["cvar_pg", "mix_cvar_pg"])
def test_every_yaml_row_is_valid_constructor_arguments(algo: str) -> None:
    rows = yaml.safe_load((HYPERPARAMS_DIR / f"{algo}.yml").read_text())
    for env_id, row in rows.items():
        assert row["policy"] == "MlpPolicy"
        if env_id == "default":
            continue
        assert row["n_envs"] * row["n_steps"] * 1.0 > 0 and 0 < row["cvar_alpha"] <= 1
        if algo == "cvar_pg" and env_id in gym.envs.registry:
            kwargs = {key: value for key, value in row.items() if key not in ("n_timesteps", "n_envs", "policy")}
            kwargs["policy_kwargs"] = eval(kwargs["policy_kwargs"], {"nn": th.nn})
            CVaRPG("MlpPolicy", make_vec_env(env_id, n_envs=1), **kwargs)


@pytest.mark.slow
def test_rl_zoo_trains_cvar_pg(tmp_path: Path) -> None:
    params = ["n_envs:2", "n_steps:500", "batch_size:50", "n_epochs:1", "policy_kwargs:dict(net_arch=[16])"]
    run(train_args("cvar_pg", "CappedBetting-v0", 2000, params, "--seed", "0"), tmp_path)
    saved = list((tmp_path / "logs" / "cvar_pg").glob("CappedBetting-v0_*/CappedBetting-v0.zip"))
    assert len(saved) == 1
    model = CVaRPG.load(saved[0])
    assert model.cvar_alpha == 0.2 and model.n_steps == 500 and model.batch_size == 50  # the YAML row + overrides
