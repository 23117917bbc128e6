"""Small studies beside the paper's grid: one change at a time, a few seeds, ordinary RL Zoo runs.

- ``dgm_stability``: Return Capping on the discrete Guarded Maze with the paper's settings (constant learning rate
  1e-3, SB3's per-minibatch advantage normalisation) reaches the optimal guard-avoiding route and then often loses
  it again. Variants: no advantage normalisation, linear learning-rate decay, both.
- ``av_masking``: on the autonomous vehicle, a move off the grid is a free way to wait out the 32 steps (the env
  leaves the agent in place; the paper's reference code masks such moves). Return Capping with and without
  invalid-action masking (``maskable_capped_ppo``).
- ``av_n_envs``: the same 1000 env steps per update collected by 1 env copy (as the paper's code), 4 (the shipped
  YAML) or 20: does vectorising speed runs up without changing the curves? Masked Return Capping on the
  autonomous vehicle, whose updates are short (1 epoch), so that collecting dominates the run time.

Each (study, variant, seed) is an RL Zoo training run under ``--runs-dir`` (skipped when its model exists). The
table gives the CVaR_α of the training episodes (uncapped, from the Monitor files) ending in each tenth of the
budget, and is printed (and written to ``benchmarks/results/variants.md`` with ``--update-results``).

    python -m benchmarks.studies.variants --seeds 0 1 2 --update-results
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.analysis.logs import read_monitor
from benchmarks.paths import RESULTS_DIR
from benchmarks.studies.arms import Arm
from sb3_cvar import cvar
from sb3_cvar.exact import optimal_cvar

RESULTS = RESULTS_DIR / "variants.md"


#: Study name -> (env id, CVaR level, its arms): each arm runs its ``algo``'s shipped YAML row with its ``params``.
STUDIES: dict[str, tuple[str, float, tuple[Arm, ...]]] = {
    "dgm_stability": (
        "CappedGuardedMazeDiscrete-v0",
        0.2,
        (
            Arm("paper", "the paper's settings: the optimal route is reached, then often lost", algo="capped_ppo"),
            Arm(
                "no advantage normalisation",
                "SB3's per-minibatch advantage standardisation off",
                ("normalize_advantage:False",),
                algo="capped_ppo",
            ),
            Arm(
                "linear lr decay",
                "learning rate 1e-3 decayed linearly to 0: smaller steps late, once the route is found",
                ("learning_rate:'lin_1e-3'",),
                algo="capped_ppo",
            ),
            Arm(
                "linear lr decay, no advantage normalisation",
                "both changes together",
                ("learning_rate:'lin_1e-3'", "normalize_advantage:False"),
                algo="capped_ppo",
            ),
        ),
    ),
    "av_masking": (
        "CappedAutonomousVehicle-v0",
        0.05,
        (
            Arm("paper (no masking)", "the paper's env: a move off the grid waits out the steps for free", algo="capped_ppo"),
            Arm(
                "invalid-action masking",
                "moves off the grid masked, as in the paper's reference code",
                algo="maskable_capped_ppo",
            ),
        ),
    ),
    "av_n_envs": (
        "CappedAutonomousVehicle-v0",
        0.05,
        (
            Arm(
                "1 env x 1000 steps",
                "one env copy, as the paper's code",
                ("n_envs:1", "n_steps:1000"),
                algo="maskable_capped_ppo",
            ),
            Arm("4 envs x 250 steps (YAML)", "the shipped YAML row", algo="maskable_capped_ppo"),
            Arm(
                "20 envs x 50 steps",
                "20 env copies at the same steps per update: faster, with the same curves?",
                ("n_envs:20", "n_steps:50"),
                algo="maskable_capped_ppo",
            ),
        ),
    ),
}

TIMING_FILE = "timing.json"


def slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_")


def train(runs_dir: Path, study: str, variant: Arm, seed: int, existing_only: bool = False) -> Path | None:
    """
    The RL Zoo run folder of (study, variant, seed), training it first if needed.

    :param runs_dir: Root of the studies' runs.
    :param study: A key of :data:`STUDIES`.
    :param variant: One of the study's arms (its ``algo`` set).
    :param seed: The seed.
    :param existing_only: Return ``None`` instead of training a run that is not there.
    :return: The run folder, or ``None`` (``existing_only`` and no run).
    :raises ValueError: For an arm without an ``algo``.
    """
    if variant.algo is None:
        raise ValueError(f"variant {variant.name!r} names no algorithm")
    env_id = STUDIES[study][0]
    folder = runs_dir / study / slug(variant.name) / f"seed_{seed}"
    pattern = f"{variant.algo}/{env_id}_*/{env_id}.zip"
    if not list(folder.glob(pattern)) and existing_only:
        return None
    if not list(folder.glob(pattern)):
        command = [sys.executable, "-m", "rl_zoo3.train", "--algo", variant.algo, "--env", env_id, "--seed", str(seed),
                   "-f", str(folder), "--eval-freq", "-1", "--num-threads", "1"]  # fmt: skip
        params = list(variant.params)
        if params:
            command += ["-params", *params]
        print("+", " ".join(command), flush=True)
        # Runs are sequential, so the change in the children's CPU time is this run's own (user + system).
        cpu_before, wall_before = _children_cpu_seconds(), time.time()
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
        timing = {"wall_time_s": time.time() - wall_before, "cpu_time_s": _children_cpu_seconds() - cpu_before}
        run = next(iter(folder.glob(pattern))).parent
        (run / TIMING_FILE).write_text(json.dumps(timing) + "\n")
    return next(iter(folder.glob(pattern))).parent


def _children_cpu_seconds() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def steps_per_cpu_second(run: Path) -> float:
    """:return: Env steps (from the Monitor files) per CPU second of the run, NaN if it was not timed."""
    timing = run / TIMING_FILE
    if not timing.is_file():
        return float("nan")
    steps = sum(read_monitor(path)["l"].sum() for path in run.glob("*.monitor.csv"))
    return float(steps) / json.loads(timing.read_text())["cpu_time_s"]


def tenths(run: Path, alpha: float) -> list[float]:
    """CVaR_α of the episodes (all env copies) ending in each tenth of the run's env steps."""
    episodes = pd.concat([read_monitor(path) for path in sorted(run.glob("*.monitor.csv"))]).sort_values("t")
    steps = episodes["l"].cumsum().to_numpy()
    block = np.minimum(10 * (steps - 1) // steps[-1], 9)
    returns = episodes["r"].to_numpy()
    return [cvar(returns[block == b], alpha) for b in range(10) if np.any(block == b)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs-dir", type=Path, default=Path("benchmarks/runs/variants"))
    parser.add_argument("--studies", nargs="+", default=list(STUDIES), choices=list(STUDIES))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--existing-only", action="store_true", help="make the table from finished runs, train none")
    parser.add_argument("--update-results", action="store_true", help="write benchmarks/results/variants.md (else print only)")
    args = parser.parse_args()
    lines = [
        "# Small studies beside the paper's grid",
        "",
        "Generated by `python -m benchmarks.studies.variants` (see its docstring).",
    ]
    for study in args.studies:
        env_id, alpha, variants = STUDIES[study]
        optimum = optimal_cvar(env_id, alpha).cvar
        lines += [
            "",
            f"## {study}: {env_id}, CVaR_{alpha} (exact optimum {optimum:.2f})",
            "",
            "Paper hyperparameters (`hyperparams/`) unless the variant says otherwise. Training-episode CVaR per tenth",
            "of the budget; a seed is *optimal* when its last tenth is within 0.5 of the exact optimum.",
            "",
            "Env steps per CPU second: the run's own CPU time (one process, one thread), its speed on a core of its own.",
            "",
            "| variant | seed | CVaR per tenth of the budget | last | optimal | env steps per CPU s |",
            "|---|---|---|---|---|---|",
        ]
        for variant in variants:
            for seed in args.seeds:
                run = train(args.runs_dir, study, variant, seed, args.existing_only)
                if run is None:
                    lines.append(f"| {variant.name} | {seed} | not run yet | | | |")
                    continue
                values = tenths(run, alpha)
                cells = " ".join(f"{v:.1f}" for v in values)
                optimal = "yes" if values[-1] >= optimum - 0.5 else "no"
                speed = steps_per_cpu_second(run)
                speed_cell = f"{speed:.0f}" if np.isfinite(speed) else "not timed"
                lines.append(f"| {variant.name} | {seed} | {cells} | {values[-1]:.1f} | {optimal} | {speed_cell} |")
                print(lines[-1], flush=True)
    print("\n".join(lines))
    if args.update_results:
        RESULTS.write_text("\n".join(lines) + "\n")
        print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
