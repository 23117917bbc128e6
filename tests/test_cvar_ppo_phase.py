"""CappedPPO's first CVaR-PPO phase (``cvar_ppo_steps``): CVaR-PPO's update on raw rewards with the cap held, then
Return Capping; 0 is the paper's method with SB3's own buffer."""

from __future__ import annotations

import argparse
import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from rl_zoo3.utils import StoreDict
from sb3_contrib import MaskablePPO
from sb3_contrib.common.maskable.buffers import MaskableRolloutBuffer
from scripted_envs import MIXED_SCRIPTS, MaskedScriptedEnv, ScriptedRewardEnv, reward_stream
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_cvar import CappedPPO, CVaRPPO, MaskableCappedPPO
from sb3_cvar.capped_ppo import CapArguments
from sb3_cvar.common.buffers import MaskableSelectedRolloutBuffer, SelectedRolloutBuffer
from sb3_cvar.common.capping import update_cap

TINY = {"policy_kwargs": {"net_arch": [8]}, "n_epochs": 1, "device": "cpu", "seed": 0}

SCRIPTS = MIXED_SCRIPTS
N_STEPS = 6
K = N_STEPS * len(SCRIPTS)  # env steps per rollout


def vec_env(scripts: list = SCRIPTS, masked: bool = False) -> DummyVecEnv:
    env_class = MaskedScriptedEnv if masked else ScriptedRewardEnv
    return DummyVecEnv([lambda script=script: env_class(script) for script in scripts])


def finished_episodes(scripts: list, n_steps: int, rollout: int) -> list[tuple[int, list[int], float]]:
    """``(env, global steps, uncapped return)`` of every episode that ends in rollout ``rollout``, from the scripts."""
    start, stop = rollout * n_steps, (rollout + 1) * n_steps
    found = []
    for env_index, script in enumerate(scripts):
        steps: dict[int, list[int]] = {}
        totals: dict[int, float] = {}
        for step, (episode, _, reward) in enumerate(reward_stream(script, stop + 50)):
            steps.setdefault(episode, []).append(step)
            totals[episode] = totals.get(episode, 0.0) + reward
        found += [(env_index, steps[e], totals[e]) for e in steps if start <= steps[e][-1] < stop]
    return found


def empirical_var(returns: list[float], alpha: float) -> float:
    return float(np.quantile(returns, alpha, method="inverted_cdf"))


def worst_alpha_mask(scripts: list, n_steps: int, rollout: int, alpha: float) -> np.ndarray:
    """The transitions (in rollout ``rollout``'s buffer) of its finished episodes with return ``<= VaR_α``."""
    episodes = finished_episodes(scripts, n_steps, rollout)
    threshold = empirical_var([ret for *_, ret in episodes], alpha)
    mask = np.zeros((n_steps, len(scripts)), dtype=bool)
    for env_index, steps, ret in episodes:
        for step in steps:
            if ret <= threshold and step >= rollout * n_steps:
                mask[step - rollout * n_steps, env_index] = True
    return mask


def raw_rewards(scripts: list, n_steps: int, n_rollouts: int) -> np.ndarray:
    """The raw rewards of the first ``n_rollouts`` rollouts, ``(n_rollouts * n_steps, n_envs)``, from the scripts."""
    rewards = np.zeros((n_rollouts * n_steps, len(scripts)))
    for env_index, script in enumerate(scripts):
        rewards[:, env_index] = [reward for *_, reward in reward_stream(script, n_rollouts * n_steps)]
    return rewards


def running_before(scripts: list, n_steps: int, n_rollouts: int) -> np.ndarray:
    """``R_{t-1}`` at every step (0 at an episode's first step), from the scripts."""
    before = np.zeros((n_rollouts * n_steps, len(scripts)))
    for env_index, script in enumerate(scripts):
        running = 0.0
        for step, (_, t, reward) in enumerate(reward_stream(script, n_rollouts * n_steps)):
            running = 0.0 if t == 0 else running
            before[step, env_index] = running
            running += reward
    return before


class Updates:
    """What the buffer, the cap and the logger hold at each ``train()`` of a model (before the update runs)."""

    def __init__(self, model: CappedPPO) -> None:
        self.masks: list[np.ndarray] = []
        self.rewards: list[np.ndarray] = []
        self.caps: list[float] = []
        self.phases: list[bool] = []
        self.logged: list[dict[str, Any]] = []
        original_train = model.train

        def train_and_record() -> None:
            self.masks.append(model.rollout_buffer.sample_mask.copy())
            self.rewards.append(model.rollout_buffer.rewards.copy())
            self.caps.append(model.cap)
            self.phases.append(model.cvar_ppo_phase)
            original_train()
            self.logged.append(dict(model.logger.name_to_value))

        self.model = model
        model.train = train_and_record  # type: ignore[method-assign]

    def detach(self) -> None:
        """Give the model back its own ``train`` (so that it can be saved)."""
        del self.model.train


def test_the_phase_trains_on_the_worst_alpha_episodes_raw_rewards_and_holds_the_cap() -> None:
    alpha, eta, min_cap, initial_cap, scale = 0.5, 0.5, -3.0, 2.0, 0.5
    model = CappedPPO(
        "MlpPolicy", vec_env(), cvar_alpha=alpha, cap_eta=eta, min_cap=min_cap, initial_cap=initial_cap,
        cvar_ppo_steps=2 * K, training_options={"reward_scale": scale}, n_steps=N_STEPS, batch_size=4, **TINY,
    )  # fmt: skip
    assert isinstance(model.rollout_buffer, SelectedRolloutBuffer)
    updates = Updates(model)
    model.learn(4 * K)
    assert updates.phases == [True, True, False, False]
    raw = raw_rewards(SCRIPTS, N_STEPS, 4)
    for rollout in (0, 1):
        expected_mask = worst_alpha_mask(SCRIPTS, N_STEPS, rollout, alpha)
        assert 0 < expected_mask.sum() < expected_mask.size
        np.testing.assert_array_equal(updates.masks[rollout], expected_mask, err_msg=f"rollout {rollout}")
        assert updates.logged[rollout]["train/n_selected_transitions"] == expected_mask.sum()
        rows = slice(rollout * N_STEPS, (rollout + 1) * N_STEPS)
        np.testing.assert_allclose(updates.rewards[rollout], scale * raw[rows], atol=1e-6)
        assert updates.caps[rollout] == initial_cap  # no cap update in the phase
    # After the phase: every transition, the capped adjustment of the cap in force (still the initial one for the first
    # rollout after the phase), and the cap moves by update_cap from where the phase left it.
    before = running_before(SCRIPTS, N_STEPS, 4)
    cap = initial_cap
    for rollout in (2, 3):
        assert updates.masks[rollout].all()
        assert "train/n_selected_transitions" not in updates.logged[rollout]
        rows = slice(rollout * N_STEPS, (rollout + 1) * N_STEPS)
        adjusted = np.minimum(before[rows] + raw[rows], cap) - np.minimum(before[rows], cap)
        np.testing.assert_allclose(updates.rewards[rollout], scale * adjusted, atol=1e-6)
        for env_index, steps, ret in finished_episodes(SCRIPTS, N_STEPS, rollout):
            if steps[0] >= rollout * N_STEPS:  # whole in this rollout
                in_buffer = [step - rollout * N_STEPS for step in steps]
                total = updates.rewards[rollout][in_buffer, env_index].sum()
                assert total == pytest.approx(scale * (min(ret, cap) - min(0.0, cap)), abs=1e-5)
        returns = [ret for *_, ret in finished_episodes(SCRIPTS, N_STEPS, rollout)]
        cap = update_cap(cap, empirical_var(returns, alpha), eta, min_cap)
        assert updates.caps[rollout] == pytest.approx(cap)
    assert updates.caps[2] != initial_cap
    assert [logged["train/cvar_ppo_phase"] for logged in updates.logged] == [1, 1, 0, 0]


@pytest.mark.parametrize(("cvar_ppo_steps", "n_phase"), [(1, 1), (K, 1), (2 * K - 1, 2), (2 * K, 2), (2 * K + 1, 3)])
def test_a_rollout_is_in_the_phase_when_it_starts_before_cvar_ppo_steps(cvar_ppo_steps: int, n_phase: int) -> None:
    model = CappedPPO("MlpPolicy", vec_env(), cvar_ppo_steps=cvar_ppo_steps, n_steps=N_STEPS, batch_size=8, **TINY)
    updates = Updates(model)
    model.learn(4 * K)
    assert updates.phases == [True] * n_phase + [False] * (4 - n_phase)
    assert [logged["train/cvar_ppo_phase"] for logged in updates.logged] == [1] * n_phase + [0] * (4 - n_phase)


OPTIONS = [
    pytest.param(None, id="sb3-update"),
    pytest.param({"minibatch_sampling": "permutation", "value_loss": "huber"}, id="permutation"),
    pytest.param(
        {"minibatch_sampling": "replacement", "advantage_normalization": "rollout", "recompute_advantages": True},
        id="replacement-rollout-norm-recompute",
    ),
]


@pytest.mark.parametrize("options", OPTIONS)
def test_every_update_draws_its_minibatches_from_the_selection_only_in_the_phase(options: dict | None) -> None:
    model = CappedPPO(
        "MlpPolicy", vec_env(), cvar_alpha=0.3, min_cap=-3.0, cvar_ppo_steps=2 * K, training_options=options,
        n_steps=N_STEPS, batch_size=4, **TINY,
    )  # fmt: skip
    buffer = model.rollout_buffer
    drawn: list[np.ndarray] = []
    get_samples = buffer._get_samples

    def record(indices: np.ndarray, *args: Any, **kwargs: Any) -> Any:
        drawn.append(np.asarray(indices).copy())
        return get_samples(indices, *args, **kwargs)

    buffer._get_samples = record  # type: ignore[method-assign]
    seen: list[set[int]] = []
    selected: list[set[int]] = []
    original_train = model.train

    def train_and_record() -> None:
        drawn.clear()
        selected.append(set(buffer.selected_indices().tolist()))
        original_train()
        seen.append({int(index) for indices in drawn for index in indices})

    model.train = train_and_record  # type: ignore[method-assign]
    model.learn(3 * K)
    for rollout in (0, 1):
        assert 0 < len(selected[rollout]) < K
        assert seen[rollout] <= selected[rollout] and seen[rollout], f"rollout {rollout}"
    assert selected[2] == set(range(K))
    if options is None or options["minibatch_sampling"] == "permutation":
        assert seen[0] == selected[0] and seen[2] == set(range(K))  # a permutation draws each once per epoch


def test_a_phase_rollout_without_a_finished_episode_skips_the_update() -> None:
    model = CappedPPO("MlpPolicy", vec_env([[[1.0] * 40]]), cvar_ppo_steps=16, n_steps=8, batch_size=4, **TINY)
    before = [p.detach().clone() for p in model.policy.parameters()]
    with pytest.warns(RuntimeWarning, match="CappedPPO: no episode finished in this rollout, so no transition was selected"):
        model.learn(16)
    assert all(th.equal(a, b) for a, b in zip(before, model.policy.parameters(), strict=True))
    assert model.rollout_buffer.n_selected == 0


def test_without_the_phase_the_buffers_are_sb3s_and_sb3_contribs() -> None:
    plain = CappedPPO("MlpPolicy", vec_env(), n_steps=N_STEPS, batch_size=8, **TINY)
    assert plain.cvar_ppo_steps == 0
    assert plain.rollout_buffer_class is RolloutBuffer and type(plain.rollout_buffer) is RolloutBuffer
    masked = MaskableCappedPPO("MlpPolicy", vec_env(masked=True), n_steps=N_STEPS, batch_size=8, **TINY)
    assert masked.rollout_buffer_class is MaskableRolloutBuffer and type(masked.rollout_buffer) is MaskableRolloutBuffer
    # With the phase: the selection buffers (the masked one keeps the action masks).
    phased = CappedPPO("MlpPolicy", vec_env(), cvar_ppo_steps=1, n_steps=N_STEPS, batch_size=8, **TINY)
    assert type(phased.rollout_buffer) is SelectedRolloutBuffer
    masked = MaskableCappedPPO("MlpPolicy", vec_env(masked=True), cvar_ppo_steps=1, n_steps=N_STEPS, batch_size=8, **TINY)
    assert type(masked.rollout_buffer) is MaskableSelectedRolloutBuffer
    # A plain buffer class stays allowed without the phase.
    assert type(CappedPPO("MlpPolicy", vec_env(), rollout_buffer_class=RolloutBuffer, **TINY).rollout_buffer) is RolloutBuffer


@pytest.mark.parametrize("bad", [-1, 1.5, True, 2.0, "10", None])
def test_cvar_ppo_steps_must_be_an_integer_at_least_zero(bad: object) -> None:
    with pytest.raises(ValueError, match=r"cvar_ppo_steps must be an integer >= 0, got"):
        CappedPPO("MlpPolicy", vec_env(), cvar_ppo_steps=bad, **TINY)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"cvar_ppo_steps must be an integer >= 0"):
        CapArguments(cvar_ppo_steps=bad)  # type: ignore[arg-type]


def test_numpy_integers_are_accepted_and_become_ints() -> None:
    steps = CapArguments(cvar_ppo_steps=np.int64(50_000)).cvar_ppo_steps
    assert steps == 50_000 and type(steps) is int


def test_a_non_selection_buffer_with_the_phase_is_refused() -> None:
    pattern = r"rollout_buffer_class must be SelectedRolloutBuffer.* when cvar_ppo_steps > 0"
    with pytest.raises(ValueError, match=pattern):
        CappedPPO("MlpPolicy", vec_env(), cvar_ppo_steps=10, rollout_buffer_class=RolloutBuffer, **TINY)
    with pytest.raises(ValueError, match=r"rollout_buffer_class must be MaskableSelectedRolloutBuffer.* cvar_ppo_steps > 0"):
        MaskableCappedPPO("MlpPolicy", vec_env(masked=True), cvar_ppo_steps=10, rollout_buffer_class=SelectedRolloutBuffer)


def _strip_from_saved_data(path: Path, names: tuple[str, ...]) -> None:
    """Rewrite a saved ``.zip`` as one written before ``names`` existed (its ``data`` without those keys)."""
    with zipfile.ZipFile(path) as archive:
        files = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(files["data"])
    assert all(name in data for name in names)
    files["data"] = json.dumps({key: value for key, value in data.items() if key not in names}).encode()
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, content in files.items():
            archive.writestr(name, content)
    path.write_bytes(buffer.getvalue())


def test_save_load_keeps_the_phase_and_a_resumed_model_past_it_stays_past(tmp_path: Path) -> None:
    model = CappedPPO("MlpPolicy", vec_env(), min_cap=-3.0, cvar_ppo_steps=2 * K, n_steps=N_STEPS, batch_size=8, **TINY)
    model.learn(2 * K)
    model.save(tmp_path / "phased")
    loaded = CappedPPO.load(tmp_path / "phased", env=vec_env(), device="cpu")
    assert loaded.cvar_ppo_steps == 2 * K and type(loaded.rollout_buffer) is SelectedRolloutBuffer
    updates = Updates(loaded)
    loaded.learn(K, reset_num_timesteps=False)
    assert updates.phases == [False] and loaded.num_timesteps == 3 * K
    with pytest.raises(ValueError, match=r"cvar_ppo_steps must be an integer >= 0, got -5"):
        CappedPPO.load(tmp_path / "phased", device="cpu", cvar_ppo_steps=-5)
    with pytest.raises(ValueError, match=r"rollout_buffer_class must be .* when cvar_ppo_steps > 0"):
        CappedPPO.load(tmp_path / "phased", device="cpu", rollout_buffer_class=RolloutBuffer)


def test_a_file_saved_before_the_argument_loads_without_the_phase_or_with_one_given(tmp_path: Path) -> None:
    CappedPPO("MlpPolicy", vec_env(), n_steps=N_STEPS, batch_size=8, **TINY).save(tmp_path / "old.zip")
    _strip_from_saved_data(tmp_path / "old.zip", ("cvar_ppo_steps", "cvar_ppo_phase"))
    old = CappedPPO.load(tmp_path / "old.zip", env=vec_env(), device="cpu")
    assert old.cvar_ppo_steps == 0 and type(old.rollout_buffer) is RolloutBuffer
    old.learn(K)
    # Given on load, the phase gets the selection buffer in place of the saved plain one, and runs.
    phased = CappedPPO.load(tmp_path / "old.zip", env=vec_env(), device="cpu", cvar_ppo_steps=K)
    assert phased.cvar_ppo_steps == K and type(phased.rollout_buffer) is SelectedRolloutBuffer
    updates = Updates(phased)
    phased.learn(2 * K)
    assert updates.phases == [True, False] and not updates.masks[0].all() and updates.masks[1].all()


@pytest.mark.parametrize("source", [PPO, CVaRPPO])
def test_warm_starts_take_the_phase_and_its_buffer(source: type, tmp_path: Path) -> None:
    source("MlpPolicy", vec_env(), n_steps=N_STEPS, batch_size=8, **TINY).save(tmp_path / "source")
    model = CappedPPO.load(tmp_path / "source", env=vec_env(), device="cpu", min_cap=-3.0, cvar_ppo_steps=K)
    assert model.cvar_ppo_steps == K and type(model.rollout_buffer) is SelectedRolloutBuffer
    assert CappedPPO.load(tmp_path / "source", device="cpu").rollout_buffer_class is RolloutBuffer
    updates = Updates(model)
    model.learn(2 * K)
    assert updates.phases == [True, False] and updates.caps[0] == -3.0  # a warm start's cap starts at min_cap


def test_maskable_capped_ppo_learns_with_the_phase_on_the_masked_discrete_maze(tmp_path: Path) -> None:
    env = make_vec_env("CappedGuardedMazeDiscrete-v0", n_envs=2, seed=0)
    model = MaskableCappedPPO(
        "MlpPolicy", env, min_cap=-100.0, cvar_ppo_steps=256, n_steps=128, batch_size=64, **TINY
    )  # episodes end by step 100: every rollout finishes some
    assert type(model.rollout_buffer) is MaskableSelectedRolloutBuffer
    updates = Updates(model)
    model.learn(768)
    assert updates.phases == [True, False, False]
    assert not updates.masks[0].all() and updates.masks[1].all()
    assert updates.caps[0] == -100.0
    updates.detach()
    model.save(tmp_path / "masked")
    loaded = MaskableCappedPPO.load(tmp_path / "masked", env=env, device="cpu")
    assert loaded.cvar_ppo_steps == 256 and type(loaded.rollout_buffer) is MaskableSelectedRolloutBuffer
    masked_ppo = MaskablePPO("MlpPolicy", env, n_steps=128, batch_size=64, **TINY)
    masked_ppo.save(tmp_path / "maskable_ppo")
    warm = MaskableCappedPPO.load(tmp_path / "maskable_ppo", env=env, device="cpu", min_cap=-100.0, cvar_ppo_steps=1)
    assert type(warm.rollout_buffer) is MaskableSelectedRolloutBuffer


def test_an_rl_zoo_row_or_params_reach_the_constructor(tmp_path: Path) -> None:
    import rl_zoo3.train  # noqa: F401  (applies the zoo hook)
    from rl_zoo3.exp_manager import ExperimentManager

    parser = argparse.ArgumentParser()
    parser.add_argument("-params", nargs="+", action=StoreDict, default={})
    params = parser.parse_args(["-params", "cvar_ppo_steps:50000"]).params
    assert params == {"cvar_ppo_steps": 50000}
    hyperparams = {"n_envs": 1, "n_steps": 64, "batch_size": 64, "n_epochs": 1, "policy_kwargs": "dict(net_arch=[8])"}
    manager = ExperimentManager(
        argparse.Namespace(algo="capped_ppo", env="CappedBetting-v0", seed=0), "capped_ppo", "CappedBetting-v0",
        str(tmp_path), n_timesteps=64, eval_freq=-1, hyperparams={**hyperparams, **params}, seed=0, verbose=0,
        vec_env_type="dummy", device="cpu",
    )  # fmt: skip
    model, _ = manager.setup_experiment()
    assert model.cvar_ppo_steps == 50000 and type(model.rollout_buffer) is SelectedRolloutBuffer
    model.env.close()
