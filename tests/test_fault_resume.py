"""Fault test: a zoo training run killed with SIGKILL mid-training resumes from its last checkpoint (``-i``)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from zoo_cli import SMALL, run, train_args

pytestmark = pytest.mark.slow

ENV_ID = "CappedBetting-v0"
N_ENVS = 2
ROLLOUT = N_ENVS * 64  # SMALL: n_envs 2, n_steps 64
# --save-freq counts env steps; the zoo divides it by n_envs for CheckpointCallback, so this is one checkpoint per
# rollout (saved at the rollout's last step, before that rollout's update).
SAVE_FREQ = ROLLOUT
# The killed run is asked for far more steps than it gets: it must still be training when it is killed.
KILLED_N = 200_000
RESUMED_N = 200  # rounded up to whole rollouts: 2 * ROLLOUT = 256 steps
CHECKPOINTS_BEFORE_KILL = 3
#: A minimum cap below the cap's path (test_zoo.py uses it too), so the checkpoint's cap is its own, not the floor.
# η 0.2 (the paper's), not the shipped row's 1: with η 1 the cap is the last batch's VaR, which is the floor -16 while
# a fifth of the early episodes go bust, and the cap check below needs a cap of the run's own above the floor.
PARAMS = [*SMALL, "min_cap:-16", "cap_eta:0.2"]


def checkpoints(run_dir: Path) -> list[Path]:
    """:return: The run's ``rl_model_<steps>_steps.zip`` files, oldest first."""
    files = run_dir.glob("rl_model_*_steps.zip")
    return sorted(files, key=lambda path: int(re.fullmatch(r"rl_model_(\d+)_steps\.zip", path.name).group(1)))


def complete(path: Path) -> bool:
    """
    :return: Whether ``path`` is a whole SB3 model zip. The kill may land while a checkpoint is written (SB3's
        CheckpointCallback writes straight to the final name): the file is then empty, or cut short so that its tail
        is the nested torch archive of ``pytorch_variables.pth``, which zipfile reads as a valid zip without ``data``.
    """
    try:
        with zipfile.ZipFile(path) as archive:
            return "data" in archive.namelist() and archive.testzip() is None
    except (zipfile.BadZipFile, OSError):
        return False


def logged_caps(stdout: str) -> list[float]:
    """:return: The ``rollout/cap`` values of the SB3 log tables in a zoo run's output, in order."""
    return [float(value) for value in re.findall(r"^\|\s+cap\s+\|\s+(\S+)\s+\|$", stdout, flags=re.MULTILINE)]


def test_sigkilled_zoo_run_resumes_from_its_last_checkpoint(tmp_path: Path) -> None:
    from sb3_cvar import CappedPPO

    common = ["--seed", "0"]
    # 1. Train, and SIGKILL the run once several checkpoints exist (the way a crash or an OOM kill ends it).
    args = train_args("capped_ppo", ENV_ID, KILLED_N, PARAMS, *common, "--save-freq", str(SAVE_FREQ))
    environment = {key: value for key, value in os.environ.items() if key not in ("PYTHONPATH", "VIRTUAL_ENV")}
    environment["OMP_NUM_THREADS"] = "1"
    with open(tmp_path / "killed.out", "w") as out:
        process = subprocess.Popen(
            [sys.executable, *args], cwd=tmp_path, env=environment, stdout=out, stderr=subprocess.STDOUT
        )
        try:
            run_dir = tmp_path / "logs" / "capped_ppo" / f"{ENV_ID}_1"
            deadline = time.monotonic() + 600
            while len(checkpoints(run_dir)) < CHECKPOINTS_BEFORE_KILL and process.poll() is None:
                assert time.monotonic() < deadline, "no checkpoints after 10 minutes"
                time.sleep(0.05)
            assert process.poll() is None, (
                f"the run ended before it was killed:\n{(tmp_path / 'killed.out').read_text()[-3000:]}"
            )
            process.send_signal(signal.SIGKILL)
        finally:
            if process.poll() is None:
                process.kill()
            process.wait(timeout=60)
    assert process.returncode == -signal.SIGKILL
    # Killed mid-training: no final model was saved.
    assert not (run_dir / f"{ENV_ID}.zip").exists()
    saved = checkpoints(run_dir)
    assert len(saved) >= CHECKPOINTS_BEFORE_KILL
    # The newest checkpoint may be cut short if the kill landed while it was written; a user resumes from the newest
    # whole one (at worst the one before: each checkpoint is only started after the previous one is closed).
    usable = [path for path in saved if complete(path)]
    assert usable[-1] in saved[-2:]
    if usable[-1] != saved[-1]:
        # The cut-short one is refused at load time with a message that names it (not an error deep in SB3).
        with pytest.raises(ValueError, match=re.escape(saved[-1].name) + ".*truncated or corrupt"):
            CappedPPO.load(saved[-1], device="cpu")
    last = usable[-1]
    checkpoint_steps = int(re.fullmatch(r"rl_model_(\d+)_steps\.zip", last.name).group(1))

    # (a) The checkpoint loads with CappedPPO.load and holds the run's state at that step.
    checkpoint = CappedPPO.load(last, device="cpu")
    assert checkpoint.num_timesteps == checkpoint_steps and checkpoint_steps % ROLLOUT == 0
    # At least one cap update happened before it (the first checkpoint is saved before the first update), so the cap
    # is the run's own, above the floor that a fresh start or a floored load would give.
    assert checkpoint_steps >= 2 * ROLLOUT and np.isfinite(checkpoint.cap) and checkpoint.cap > checkpoint.min_cap == -16
    # The running returns are saved with it, taken at a rollout's last step: mostly of episodes still under way in the
    # env copies, whose env state the SIGKILL then destroyed.
    saved_returns = checkpoint.episode_returns
    assert saved_returns is not None and saved_returns.n_envs == N_ENVS
    assert saved_returns.total_steps == checkpoint_steps // N_ENVS

    # 2. Resume as a zoo user does: same algo and env, -i <checkpoint>, a further short -n.
    args = train_args("capped_ppo", ENV_ID, RESUMED_N, PARAMS, *common, "-i", str(last))
    result = run(args, tmp_path)  # (b) rc 0 (run() raises with the output's tail otherwise)
    assert "Loading pretrained agent" in result.stdout
    resumed_dir = tmp_path / "logs" / "capped_ppo" / f"{ENV_ID}_2"
    final_path = resumed_dir / f"{ENV_ID}.zip"
    assert final_path.exists(), result.stdout[-3000:]  # (b) the final model is saved
    resumed = CappedPPO.load(final_path, device="cpu")

    # (a) The resumed run starts with the checkpoint's cap: the first rollout's logged rollout/cap is the cap that
    # rollout's rewards were capped at (it is recorded before the rollout's cap update). SB3 prints 3 significant digits.
    caps = logged_caps(result.stdout)
    assert len(caps) == 2, result.stdout[-3000:]
    assert f"{caps[0]:.3g}" == f"{checkpoint.cap:.3g}"
    assert np.isclose(caps[0], checkpoint.cap, rtol=1e-2, atol=1e-3)
    assert resumed.min_cap == checkpoint.min_cap and resumed.cap >= resumed.min_cap

    # (c) Nothing is lost but the steps since the checkpoint. rl_zoo3 2.9.2's ExperimentManager loads the -i model
    # (_load_pretrained_agent: ALGOS[algo].load(path, env=env, **hyperparams), without policy/policy_kwargs) and then
    # calls model.learn(n_timesteps, callback=...) with SB3's default reset_num_timesteps=True. So the resumed run's
    # step counter restarts at 0 (its final num_timesteps is the new -n rounded up to whole rollouts, not checkpoint +
    # that) and its checkpoint names and logged time/total_timesteps count from 0 again. What carries over is the
    # learnt state: the policy, value function and optimiser, the cap, and the count of gradient updates.
    assert resumed.num_timesteps == 2 * ROLLOUT
    assert re.findall(r"total_timesteps\s+\|\s+(\d+)", result.stdout) == [str(ROLLOUT), str(2 * ROLLOUT)]
    assert resumed._n_updates == checkpoint._n_updates + 2 * resumed.n_epochs  # n_epochs 1: one update per rollout
    # The resumed run did train from the checkpoint's weights (and changed them).
    before = checkpoint.policy.state_dict()
    after = resumed.policy.state_dict()
    assert before.keys() == after.keys()
    assert any(not np.allclose(before[key].numpy(), after[key].numpy()) for key in before)

    # Running returns: the env state of the episodes that were under way at the kill is gone, and the resumed run
    # starts every env copy from reset() (SB3 resets the env when reset_num_timesteps=True or there is no last
    # observation). sb3_cvar's _setup_learn then starts fresh running returns (EpisodeReturns(n_envs): all 0). That is
    # the right behaviour: carrying the checkpoint's partial returns into new episodes would add another episode's
    # rewards to each new episode's return, so the capped rewards and the VaR/CVaR of the resumed run would be wrong.
    # The resumed model's bookkeeping counts only the resumed run's steps, so it was created fresh at its start.
    assert resumed.episode_returns is not None and resumed.episode_returns.n_envs == N_ENVS
    assert resumed.episode_returns.total_steps == resumed.num_timesteps // N_ENVS
    # And the same reset, step by step: the checkpoint loaded on a new env, set up as the zoo's learn() does.
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env(ENV_ID, n_envs=N_ENVS, seed=0)
    try:
        model = CappedPPO.load(last, env=env, device="cpu")
        model._setup_learn(RESUMED_N, reset_num_timesteps=True)
        fresh = model.episode_returns
        assert fresh is not None and fresh is not saved_returns
        assert np.array_equal(fresh.running, np.zeros(N_ENVS)) and np.array_equal(fresh.lengths, np.zeros(N_ENVS, int))
        assert fresh.total_steps == 0 and model.cap == checkpoint.cap
    finally:
        env.close()
