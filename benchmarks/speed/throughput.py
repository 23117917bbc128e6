"""Throughput of CappedPPO and CVaRPPO against plain SB3 PPO with identical hyperparameters on CappedBetting-v0.

Runs are interleaved (PPO, CappedPPO, CVaRPPO, PPO, ...) so that load changes on the machine hit all three alike;
each reports env steps per second of ``learn()`` (rollouts and updates) and of the rollout phase alone (timed by a
callback from ``on_rollout_start`` to ``on_rollout_end``, which is where capping and episode bookkeeping live).
The medians over repeats of the per-repeat ratios against PPO are reported, and env steps per CPU second of
``learn()`` (the process's own CPU time, which other jobs on the machine do not inflate as they do wall time).
One torch thread, one process. A second table varies the number of env copies of CappedPPO at the same 5000 env
steps per update (the paper's code uses 1; the shipped YAML 10).

    python -m benchmarks.speed.throughput                    # prints the tables
    python -m benchmarks.speed.throughput --update-results   # and writes benchmarks/results/throughput.md
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from pathlib import Path
from typing import Any

import torch
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

from benchmarks.paths import RESULTS_DIR
from benchmarks.runner.run import policy_kwargs_of
from sb3_cvar import CappedPPO, CVaRPPO
from sb3_cvar.zoo import HYPERPARAMS_DIR

ENV_ID = "CappedBetting-v0"
RESULTS = RESULTS_DIR / "throughput.md"


class RolloutTimer(BaseCallback):
    """Accumulates wall time spent inside ``collect_rollouts``."""

    def __init__(self) -> None:
        super().__init__()
        self.seconds = 0.0
        self._start = 0.0

    def _on_rollout_start(self) -> None:
        self._start = time.perf_counter()

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self.seconds += time.perf_counter() - self._start


def paper_settings() -> dict:
    """The betting game's PPO row (the paper's hyperparameters), as constructor arguments."""
    row = dict(yaml.safe_load((HYPERPARAMS_DIR / "ppo.yml").read_text())[ENV_ID])
    for key in ("n_timesteps", "policy"):
        row.pop(key)
    row["policy_kwargs"] = policy_kwargs_of(row)
    return row


def measure(algo: type[PPO], settings: dict, n_updates: int, seed: int) -> tuple[float, float, float]:
    """:return: env steps per second of the whole ``learn()`` and of the rollout phase, and per CPU second of ``learn()``."""
    n_envs = settings["n_envs"]
    kwargs = {key: value for key, value in settings.items() if key != "n_envs"}
    extra: dict[str, Any] = {"cvar_alpha": 0.2, "cap_eta": 0.2, "min_cap": 0.0} if algo is CappedPPO else {}
    extra = {"cvar_alpha": 0.2} if algo is CVaRPPO else extra
    model = algo("MlpPolicy", make_vec_env(ENV_ID, n_envs=n_envs, seed=seed), seed=seed, device="cpu", **kwargs, **extra)
    steps = n_updates * n_envs * settings["n_steps"]
    timer = RolloutTimer()
    start, cpu_start = time.perf_counter(), time.process_time()
    model.learn(steps, callback=timer)
    total, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    return steps / total, steps / timer.seconds, steps / cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--updates", type=int, default=3, help="PPO updates (of 5000 env steps) per run")
    parser.add_argument("--n-envs", type=int, nargs="+", default=[1, 10, 50], help="env copies for the second table")
    parser.add_argument("--output", type=Path, default=None, help="write the tables to this file (else print only)")
    parser.add_argument("--update-results", action="store_true", help="write benchmarks/results/throughput.md")
    args = parser.parse_args()
    if args.output is None and args.update_results:
        args.output = RESULTS
    torch.set_num_threads(1)
    settings = paper_settings()
    per_update = settings["n_envs"] * settings["n_steps"]
    if any(per_update % n for n in args.n_envs):
        parser.error(f"every --n-envs value must divide the {per_update} env steps per update")
    algos: dict[str, type[PPO]] = {"PPO": PPO, "CappedPPO": CappedPPO, "CVaRPPO": CVaRPPO}
    runs: dict[str, list[tuple[float, float, float]]] = {name: [] for name in algos}
    copies: dict[int, list[tuple[float, float, float]]] = {n: [] for n in args.n_envs}
    for repeat in range(args.repeats):
        for name, algo in algos.items():
            runs[name].append(measure(algo, settings, args.updates, seed=repeat))
            print(f"repeat {repeat} {name}: {runs[name][-1][0]:.0f} steps/s, rollout {runs[name][-1][1]:.0f} steps/s")
        for n in args.n_envs:
            copies[n].append(measure(CappedPPO, {**settings, "n_envs": n, "n_steps": per_update // n}, args.updates, repeat))
            print(f"repeat {repeat} CappedPPO x{n} envs: {copies[n][-1][0]:.0f} steps/s, {copies[n][-1][2]:.0f} per CPU s")
    lines = [
        "# Throughput against plain SB3 PPO (generated by `python -m benchmarks.speed.throughput`)",
        "",
        f"CappedBetting-v0 at the paper's hyperparameters ({settings['n_envs']} envs × {settings['n_steps']} steps "
        "per update, "
        f"batch {settings['batch_size']}, {settings['n_epochs']} epochs, 256-256 ReLU), {args.updates} updates per run, "
        f"{args.repeats} interleaved repeats, 1 torch thread; {platform.processor() or platform.machine()}, "
        f"torch {torch.__version__}. Ratios are medians of per-repeat ratios to PPO (> 1 is faster than PPO).",
        "",
        "| algorithm | median steps/s (learn) | ratio to PPO (learn) | median steps/s (rollout) | ratio to PPO (rollout) "
        "| median steps per CPU s (learn) |",
        "|---|---|---|---|---|---|",
    ]
    for name, values in runs.items():
        ratio_total = statistics.median(v[0] / p[0] for v, p in zip(values, runs["PPO"], strict=True))
        ratio_rollout = statistics.median(v[1] / p[1] for v, p in zip(values, runs["PPO"], strict=True))
        lines.append(
            f"| {name} | {statistics.median(v[0] for v in values):.0f} | {ratio_total:.3f} | "
            f"{statistics.median(v[1] for v in values):.0f} | {ratio_rollout:.3f} | "
            f"{statistics.median(v[2] for v in values):.0f} |"
        )
    base = settings["n_envs"] if settings["n_envs"] in copies else args.n_envs[0]
    lines += [
        "",
        f"CappedPPO with other numbers of env copies, {per_update} env steps per update in every case (ratios: medians of",
        f"per-repeat ratios to {base} copies):",
        "",
        "| env copies × steps | median steps/s (learn) | median steps/s (rollout) | median steps per CPU s (learn) "
        f"| ratio to {base} copies (CPU) |",
        "|---|---|---|---|---|",
    ]
    for n, values in copies.items():
        ratio = statistics.median(v[2] / b[2] for v, b in zip(values, copies[base], strict=True))
        lines.append(
            f"| {n} × {per_update // n} | {statistics.median(v[0] for v in values):.0f} | "
            f"{statistics.median(v[1] for v in values):.0f} | {statistics.median(v[2] for v in values):.0f} | {ratio:.3f} |"
        )
    lines += [
        "",
        "CVaRPPO's update uses only the worst-α episodes' transitions, so its `learn()` is faster than PPO's by design;",
        "its rollout ratio is the cost of the episode bookkeeping and masking. CappedPPO trains on every transition.",
        "The machine may have been shared with other jobs: compare ratios, not absolute numbers.",
        "",
    ]
    print("\n".join(lines))
    if args.output is not None:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text("\n".join(lines))
        print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
