"""Short runs of every shipped YAML row, logged to the last bit: the reference for "behaviour unchanged".

Each case is one row of one of the package's RL Zoo files (``hyperparams/{algo}.yml``), trained through RL Zoo's own
``ExperimentManager`` (so the zoo hook's preprocessing of the row is part of what is compared) for 3 rollouts of
about 480 env steps, seed 0, one torch thread. Rows whose schedules start late have them moved into those 3 rollouts
(so the switch is exercised). What is recorded: every number the SB3 logger dumps after each update (``rollout/cap``,
``rollout/cvar``, the losses, ...; not ``time/``), and a SHA-256 of the final weights.

``tests/data/behaviour_reference.json`` holds each case's ``-params`` overrides and the values that the code of
commit 0e965c9 (before the constructor and schedule changes of issue 27) trained to with the same settings;
``tests/test_behaviour_unchanged.py`` reruns every case with today's code and compares. To regenerate
(only for a deliberate change of behaviour, and say so in the commit)::

    python tests/behaviour_reference.py tests/data/behaviour_reference.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
import yaml
from stable_baselines3.common.logger import KVWriter, Logger

REPO = Path(__file__).resolve().parent.parent
#: The package's RL Zoo files whose rows are compared.
ALGOS = (
    "capped_ppo",
    "maskable_capped_ppo",
    "cvar_ppo",
    "maskable_cvar_ppo",
    "cvar_pg",
    "maskable_cvar_pg",
    "mix_cvar_pg",
    "ppo",
    "ppo_mask",
)
#: Env steps per rollout in every case (n_steps is this over n_envs, rounded up).
ROLLOUT = 480
ROLLOUTS = 3


def cases() -> dict[str, tuple[str, str, dict[str, Any]]]:
    """
    :return: ``{case name: (algo, env id, -params overrides)}``, one per shipped row, in file order. The overrides
        shrink the run (``n_steps``, and ``batch_size`` where the row's is larger than a rollout) and move step-keyed
        schedules into it.
    """
    found = {}
    for algo in ALGOS:
        rows = yaml.safe_load((REPO / "hyperparams" / f"{algo}.yml").read_text()) or {}
        for env_id, row in rows.items():
            if env_id == "default":
                continue
            n_envs = int(row.get("n_envs", 1))
            n_steps = math.ceil(ROLLOUT / n_envs)
            overrides: dict[str, Any] = {"n_steps": n_steps}
            if int(row.get("batch_size", 64)) > n_steps * n_envs:
                overrides["batch_size"] = n_steps * n_envs
            rollout = n_steps * n_envs
            callbacks = []
            for entry in row.get("callback", []):
                ((name, kwargs),) = entry.items()
                if name.endswith("EntropyCoefficientSchedule"):
                    kwargs = {"schedule": {2 * rollout: [*kwargs["schedule"].values()][-1]}}
                elif name.endswith("EntropyCoefficientOnCVaR"):
                    kwargs = {"levels": {-1000.0: [*kwargs["levels"].values()][-1]}, "start": 2 * rollout}
                callbacks.append({name: kwargs})
            if callbacks:
                overrides["callback"] = callbacks
            found[f"{algo}/{env_id}"] = (algo, env_id, overrides)
    # Options no shipped row sets, whose form changes: a linear cap-step schedule, and the uncapped weight.
    maze = found["maskable_capped_ppo/CappedGuardedMaze-v0"][2]
    maze_row = yaml.safe_load((REPO / "hyperparams" / "maskable_capped_ppo.yml").read_text())["CappedGuardedMaze-v0"]
    linear = {"cap_eta": f"lin_{float(maze_row['cap_eta'])}", "cap_eta_down": "lin_0.5"}  # the row has no cap_eta_down
    found["maskable_capped_ppo/CappedGuardedMaze-v0+linear_cap_steps"] = (
        "maskable_capped_ppo", "CappedGuardedMaze-v0", {**maze, **linear},
    )  # fmt: skip
    vehicle = found["capped_ppo/CappedAutonomousVehicle-v0"][2]
    found["capped_ppo/CappedAutonomousVehicle-v0+uncapped_weight"] = (
        "capped_ppo", "CappedAutonomousVehicle-v0", {**vehicle, "uncapped_weight": 0.1},
    )  # fmt: skip
    return found


class _Capture(KVWriter):
    """Keeps every dump's numbers (as Python floats: JSON writes them back exactly)."""

    def __init__(self) -> None:
        self.dumps: list[dict[str, float]] = []

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, Any], step: int = 0) -> None:
        row = {}
        for key, value in sorted(key_values.items()):
            if key.startswith("time/") or isinstance(value, str):
                continue
            if isinstance(value, (int, float, np.integer, np.floating)) or (isinstance(value, np.ndarray) and value.size == 1):
                row[key] = float(value)
        self.dumps.append(row)


def weights_digest(model: Any) -> str:
    """:return: SHA-256 of the policy's parameters and buffers (their bytes, in ``state_dict`` order)."""
    digest = hashlib.sha256()
    for name, tensor in model.policy.state_dict().items():
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


def weight_sums(model: Any) -> list[float]:
    """
    :return: The sum and the sum of absolute values of each of the policy's parameters and buffers (``state_dict``
        order, in float64): what a machine whose floating-point kernels differ (another CPU's vector width) can
        compare within a tolerance where :func:`weights_digest` is only equal on the machine kind it was taken on.
    """
    sums: list[float] = []
    for tensor in model.policy.state_dict().values():
        values = tensor.detach().cpu().double()
        sums += [float(values.sum()), float(values.abs().sum())]
    return sums


def _risk_neutral_zip(env_id: str, folder: Path, seed: int) -> Path:
    import gymnasium as gym
    from stable_baselines3 import PPO

    import sb3_cvar.envs  # noqa: F401  (registers the envs)

    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "risk_neutral.zip"
    PPO("MlpPolicy", gym.make(env_id), seed=seed, device="cpu").save(path)
    return path


def run_case(algo: str, env_id: str, overrides: dict[str, Any], folder: Path, seed: int = 0) -> dict[str, Any]:
    """
    Train one case through RL Zoo's ``ExperimentManager`` (as ``python -m rl_zoo3.train`` does) and record it.

    :param algo: RL Zoo algorithm name.
    :param env_id: Env id (a row of ``hyperparams/{algo}.yml``).
    :param overrides: ``-params`` overrides (Python values).
    :param folder: Log folder.
    :param seed: The run's seed.
    :return: ``{"dumps": [...], "weights": sha256, "weight_sums": [...]}``.
    """
    import rl_zoo3.train  # noqa: F401  (applies the zoo hook; ExperimentManager below is the patched one)
    from rl_zoo3.exp_manager import ExperimentManager
    from stable_baselines3.common.utils import set_random_seed

    th.set_num_threads(1)
    if algo == "mix_cvar_pg":  # MIX needs a frozen risk-neutral PPO: an untrained one, seeded, saved here
        overrides = {**overrides, "risk_neutral_model": str(_risk_neutral_zip(env_id, folder, seed))}
    set_random_seed(seed)
    args = argparse.Namespace(algo=algo, env=env_id, seed=seed)
    n_envs = int(yaml.safe_load((REPO / "hyperparams" / f"{algo}.yml").read_text())[env_id].get("n_envs", 1))
    n_timesteps = ROLLOUTS * int(overrides["n_steps"]) * n_envs
    manager = ExperimentManager(
        args, algo, env_id, str(folder), n_timesteps=n_timesteps, eval_freq=-1, hyperparams=dict(overrides),
        seed=seed, log_interval=1, verbose=0, vec_env_type="dummy", device="cpu",
    )  # fmt: skip
    model, _ = manager.setup_experiment()
    capture = _Capture()
    model.set_logger(Logger(folder=None, output_formats=[capture]))
    manager.learn(model)
    model.env.close()
    return {"dumps": capture.dumps, "weights": weights_digest(model), "weight_sums": weight_sums(model)}


def run_all(select: Callable[[str], bool] = lambda name: True) -> dict[str, Any]:
    """:return: ``{case: {"algo", "env", "overrides", "dumps", "weights", "weight_sums"}}`` for the selected cases."""
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, (algo, env_id, overrides) in cases().items():
            if not select(name):
                continue
            record = run_case(algo, env_id, overrides, Path(tmp) / name.replace("/", "_"))
            results[name] = {"algo": algo, "env": env_id, "overrides": {k: repr(v) for k, v in overrides.items()}, **record}
    return results


if __name__ == "__main__":
    out = Path(sys.argv[1])
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(run_all(), indent=1, sort_keys=True) + "\n")
    print(f"wrote {out}")
