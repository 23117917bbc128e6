"""CVaRPPO: the update sees exactly the transitions of the worst-α episodes of each rollout."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from scripted_envs import MIXED_SCRIPTS, MaskedScriptedEnv, ScriptedRewardEnv, expected_masks, reward_stream
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_cvar import CVaRPPO, MaskableCVaRPPO
from sb3_cvar.common.buffers import MaskableSelectedRolloutBuffer, SelectedRolloutBuffer

TINY = {"policy_kwargs": {"net_arch": [8]}, "n_epochs": 1, "device": "cpu", "seed": 0}

SCRIPTS = MIXED_SCRIPTS


def vec_env(masked: bool = False) -> DummyVecEnv:
    env_class = MaskedScriptedEnv if masked else ScriptedRewardEnv
    return DummyVecEnv([lambda script=script: env_class(script) for script in SCRIPTS])


ALGOS = [pytest.param(CVaRPPO, id="CVaRPPO"), pytest.param(MaskableCVaRPPO, id="MaskableCVaRPPO")]


def make_model(algo: type[CVaRPPO], **kwargs) -> CVaRPPO:
    """The algorithm on the scripted envs (with action masks for MaskableCVaRPPO)."""
    return algo("MlpPolicy", vec_env(masked=algo is MaskableCVaRPPO), **kwargs, **TINY)


def selection_masks(model: CVaRPPO, rollouts: int) -> list[np.ndarray]:
    """The buffer's selection mask at each of ``rollouts`` updates of ``model`` (trained for that many rollouts)."""
    masks = []
    original_train = model.train

    def train_and_record() -> None:
        masks.append(model.rollout_buffer.sample_mask.copy())
        original_train()

    model.train = train_and_record  # type: ignore[method-assign]
    model.learn(rollouts * model.n_steps * len(SCRIPTS))
    return masks


def brute_force_mask(n_steps: int, rollout: int, alpha: float) -> np.ndarray:
    """Mask of rollout ``rollout`` computed from the scripts alone: numpy's quantile, explicit episode lists."""
    start, stop = rollout * n_steps, (rollout + 1) * n_steps
    episodes = []  # (env, episode number, steps (global), return)
    for env_index, script in enumerate(SCRIPTS):
        stream = reward_stream(script, stop + 50)
        by_episode: dict[int, list[int]] = {}
        totals: dict[int, float] = {}
        for step, (episode, _, reward) in enumerate(stream):
            by_episode.setdefault(episode, []).append(step)
            totals[episode] = totals.get(episode, 0.0) + reward
        for episode, steps in by_episode.items():
            if start <= steps[-1] < stop:  # finished inside this rollout
                episodes.append((env_index, steps, totals[episode]))
    threshold = np.quantile([ret for *_, ret in episodes], alpha, method="inverted_cdf")
    mask = np.zeros((n_steps, len(SCRIPTS)), dtype=bool)
    for env_index, steps, ret in episodes:
        if ret <= threshold:
            for step in steps:
                if step >= start:
                    mask[step - start, env_index] = True
    return mask


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("alpha", [0.2, 0.5, 1.0])
def test_mask_selects_exactly_the_worst_alpha_episodes(algo: type[CVaRPPO], alpha: float) -> None:
    n_steps = 6
    masks = selection_masks(make_model(algo, cvar_alpha=alpha, n_steps=n_steps, batch_size=4), 5)
    assert len(masks) == 5
    for rollout, mask in enumerate(masks):
        np.testing.assert_array_equal(mask, brute_force_mask(n_steps, rollout, alpha), err_msg=f"rollout {rollout}")
    assert any(0 < mask.sum() < mask.size for mask in masks)


@pytest.mark.parametrize("algo", ALGOS)
def test_minibatches_contain_only_selected_transitions(algo: type[CVaRPPO]) -> None:
    model = make_model(algo, cvar_alpha=0.3, n_steps=6, batch_size=3)
    model.learn(6 * len(SCRIPTS))  # one rollout; the buffer keeps its contents and mask after train()
    buffer = model.rollout_buffer
    assert isinstance(buffer, MaskableSelectedRolloutBuffer if algo is MaskableCVaRPPO else SelectedRolloutBuffer)
    selected = buffer.observations.reshape(-1, 2)[buffer.selected_indices()]  # buffer is flattened by now
    batches = list(buffer.get(batch_size=3))
    seen = th.cat([batch.observations for batch in batches]).numpy()
    assert len(seen) == buffer.n_selected == int(brute_force_mask(6, 0, 0.3).sum()) > 0
    assert all(len(batch.observations) <= 3 for batch in batches)
    assert sorted(map(tuple, seen)) == sorted(map(tuple, selected))
    if algo is MaskableCVaRPPO:
        # Each minibatch row carries the action mask of its own transition (the env's mask depends on the step).
        masks = th.cat([batch.action_masks for batch in batches]).numpy()
        np.testing.assert_array_equal(masks, expected_masks(seen))
        assert 0 < masks[:, 1].sum() < len(masks)


@pytest.mark.parametrize(("n_selected", "sizes"), [(7, [3, 4]), (6, [3, 3]), (1, [1]), (8, [3, 3, 2])])
def test_a_trailing_one_transition_minibatch_joins_the_previous_one(n_selected: int, sizes: list[int]) -> None:
    from gymnasium import spaces

    buffer = SelectedRolloutBuffer(5, spaces.Box(-1, 1, (2,)), spaces.Discrete(2), device="cpu", n_envs=2)
    for _ in range(5):
        buffer.add(np.zeros((2, 2)), np.zeros((2, 1)), np.zeros(2), np.zeros(2), th.zeros(2), th.zeros(2))
    mask = np.zeros((5, 2), dtype=bool)
    mask.flat[:n_selected] = True
    buffer.set_mask(mask)
    assert [len(batch.actions) for batch in buffer.get(batch_size=3)] == sizes


def test_maskable_cvar_ppo_never_takes_a_masked_action() -> None:
    model = make_model(MaskableCVaRPPO, cvar_alpha=0.3, n_steps=6, batch_size=4)
    actions, observations = [], []
    original_train = model.train

    def train_and_record() -> None:
        actions.append(model.rollout_buffer.actions.copy())
        observations.append(model.rollout_buffer.observations.copy())
        original_train()

    model.train = train_and_record  # type: ignore[method-assign]
    model.learn(8 * 6 * len(SCRIPTS))
    taken = np.concatenate(actions).ravel()
    allowed = expected_masks(np.concatenate(observations))[..., 1].ravel()
    assert not np.any((taken == 1) & (allowed == 0))
    assert np.any(taken == 1) and set(np.unique(taken)) == {0.0, 1.0, 2.0}


def test_rollout_without_finished_episode_skips_update() -> None:
    env = DummyVecEnv([lambda: ScriptedRewardEnv([[1.0] * 40])])
    model = CVaRPPO("MlpPolicy", env, n_steps=8, batch_size=4, **TINY)
    before = [p.detach().clone() for p in model.policy.parameters()]
    with pytest.warns(RuntimeWarning, match="no episode finished"):
        model.learn(16)
    assert all(th.equal(a, b) for a, b in zip(before, model.policy.parameters(), strict=True))
    assert model.rollout_buffer.n_selected == 0


@pytest.mark.parametrize("alpha", [0.0, 2.0, float("nan"), "low"])
def test_bad_alpha_is_a_clear_error(alpha: object) -> None:
    with pytest.raises(ValueError, match=r"cvar_alpha must be"):
        CVaRPPO("MlpPolicy", "CappedBetting-v0", cvar_alpha=alpha)  # type: ignore[arg-type]


def test_plain_rollout_buffer_class_is_refused() -> None:
    from stable_baselines3.common.buffers import RolloutBuffer

    with pytest.raises(ValueError, match=r"rollout_buffer_class must be SelectedRolloutBuffer"):
        CVaRPPO("MlpPolicy", "CappedBetting-v0", rollout_buffer_class=RolloutBuffer)
    # A selection buffer without action masks cannot serve MaskablePPO's rollouts.
    with pytest.raises(ValueError, match=r"rollout_buffer_class must be MaskableSelectedRolloutBuffer"):
        MaskableCVaRPPO("MlpPolicy", "CappedAutonomousVehicle-v0", rollout_buffer_class=SelectedRolloutBuffer)


@pytest.mark.parametrize("algo", ALGOS)
def test_save_load_round_trip(tmp_path, algo: type[CVaRPPO]) -> None:
    model = make_model(algo, cvar_alpha=0.4, n_steps=6, batch_size=6)
    model.learn(2 * 6 * len(SCRIPTS))
    model.save(tmp_path / "cvar_ppo")
    loaded = algo.load(tmp_path / "cvar_ppo", env=vec_env(masked=algo is MaskableCVaRPPO), device="cpu")
    assert loaded.cvar_alpha == 0.4
    assert loaded.rollout_buffer_class is algo.selection_buffer_classes[0]
    obs = np.array([[0.1, 0.2]], dtype=np.float32)
    assert np.array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    loaded.learn(6 * len(SCRIPTS), reset_num_timesteps=False)
    assert loaded.num_timesteps == 3 * 6 * len(SCRIPTS)


def brute_force_frame_mask(n_steps: int, rollout: int, alpha: float) -> np.ndarray:
    """The reference code's frame selection on rollout ``rollout``, from the scripts alone: every eligible
    transition (of an episode that finished in this rollout) gets its episode's return, a stable sort of the
    transitions by (return, env, step) keeps the first ``max(1, int(alpha * N))``."""
    start, stop = rollout * n_steps, (rollout + 1) * n_steps
    frames = []  # (return, env, global step)
    for env_index, script in enumerate(SCRIPTS):
        stream = reward_stream(script, stop + 50)
        by_episode: dict[int, list[int]] = {}
        totals: dict[int, float] = {}
        for step, (episode, _, reward) in enumerate(stream):
            by_episode.setdefault(episode, []).append(step)
            totals[episode] = totals.get(episode, 0.0) + reward
        for episode, steps in by_episode.items():
            if start <= steps[-1] < stop:
                frames += [(totals[episode], env_index, step) for step in steps if step >= start]
    frames.sort()
    mask = np.zeros((n_steps, len(SCRIPTS)), dtype=bool)
    for _, env_index, step in frames[: max(1, int(alpha * len(frames)))]:
        mask[step - start, env_index] = True
    return mask


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("alpha", [0.2, 0.5, 1.0])
def test_frame_selection_keeps_the_worst_alpha_transitions(algo: type[CVaRPPO], alpha: float) -> None:
    n_steps = 6
    masks = selection_masks(make_model(algo, cvar_alpha=alpha, selection="frames", n_steps=n_steps, batch_size=4), 5)
    for rollout, mask in enumerate(masks):
        np.testing.assert_array_equal(mask, brute_force_frame_mask(n_steps, rollout, alpha), err_msg=f"rollout {rollout}")
    # it is not the episode selection: at 0.5 some rollout cuts an episode, or takes another number of transitions
    if alpha == 0.5:
        assert any(not np.array_equal(brute_force_mask(n_steps, r, alpha), m) for r, m in enumerate(masks))


def test_frame_selection_cuts_the_last_episode_at_alpha_of_the_frames() -> None:
    from sb3_cvar.common.episodes import EpisodeReturns, FinishedEpisode
    from sb3_cvar.cvar_ppo.cvar_ppo import worst_frame_mask

    episodes = EpisodeReturns(2)
    # env 0: return -5 over steps 0-3, then 2.0 over 4-9; env 1: -1 over 0-9 (10 frames); 20 eligible frames
    episodes.finished = [FinishedEpisode(0, 0, 3, -5.0, True), FinishedEpisode(0, 4, 9, 2.0, True),
                         FinishedEpisode(1, 0, 9, -1.0, True)]  # fmt: skip
    mask = worst_frame_mask(episodes, 10, 0.3)  # 6 frames: all 4 of the -5 episode, the first 2 of the -1 one
    assert mask.sum() == 6 and mask[:4, 0].all() and not mask[4:, 0].any()
    assert mask[:2, 1].all() and not mask[2:, 1].any()
    assert worst_frame_mask(episodes, 10, 0.01).sum() == 1  # at least one transition
    assert worst_frame_mask(EpisodeReturns(2), 10, 0.2).sum() == 0  # nothing finished: nothing selected


@pytest.mark.parametrize("bad", ["episode", "all", 1, None])
def test_bad_selection_is_a_clear_error(bad: object) -> None:
    with pytest.raises(ValueError, match=r"selection must be one of \('episodes', 'frames'\)"):
        make_model(CVaRPPO, selection=bad)


def test_the_selection_is_saved_with_the_model(tmp_path) -> None:
    model = make_model(CVaRPPO, selection="frames", n_steps=6, batch_size=6)
    model.save(tmp_path / "frames")
    assert CVaRPPO.load(tmp_path / "frames", device="cpu").selection == "frames"
    assert make_model(CVaRPPO).selection == "episodes"
