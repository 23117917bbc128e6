"""Per-run summary rows and per-update curves of runs, and the statistics of a line over its seeds.

Every source goes through the same two steps: :func:`analyse_run` turns one run's logs into its summary row and
curve (the grid's runs here, :func:`collect`; the blocks' in :mod:`benchmarks.evaluation.collect`; the screens' and the
study's through :func:`collect`), and :func:`over_seeds` turns one line's per-run rows into its statistics over seeds
(the grid's :func:`aggregate`, the blocks' headline :func:`benchmarks.evaluation.table.summarise`, the study's and the
screens' tables). Reads the runs with :mod:`benchmarks.analysis.logs` and scores them with
:mod:`benchmarks.analysis.stats`; compares with the paper's figures and the paper's own code (``PAPER_REFERENCE``,
``PAPER_CODE_REFERENCE``).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.analysis.logs import RunLogs, discover, read_monitor
from benchmarks.analysis.stats import (
    ENV_ALPHA,
    LAST_K,
    batch_curve,
    exact_optimum,
    reach_threshold,
    route_threshold,
    steps_to_threshold,
    t_interval,
    wilson_interval,
)
from benchmarks.paths import RUNS_DIR
from sb3_cvar.common.risk import cvar

__all__ = [
    "CURVE_COLUMNS",
    "EXTRA_COLUMNS",
    "PAPER_CODE_REFERENCE",
    "PAPER_CODE_STEPS_PER_S",
    "PAPER_REFERENCE",
    "PAPER_VARIANT",
    "RUN_KEY",
    "SUMMARY_COLUMNS",
    "SeedStats",
    "aggregate",
    "analyse_run",
    "collect",
    "merge_rows",
    "over_seeds",
    "read_committed",
]

#: The paper's final CVaR, read from its figures (approximate), for the baseline comparison (Section 6).
PAPER_REFERENCE: dict[tuple[str, str], float] = {
    ("CappedBetting-v0", "capped_ppo"): 2.9,
    ("CappedBetting-v0", "cvar_ppo"): 1.2,
    ("CappedBetting-v0", "cvar_pg"): 0.5,
    ("CappedBetting-v0", "ppo"): -16.0,
    ("CappedGuardedMaze-v0", "capped_ppo"): -7.0,
    ("CappedGuardedMaze-v0", "cvar_ppo"): -92.0,
    ("CappedGuardedMaze-v0", "cvar_pg"): -168.0,
    ("CappedGuardedMaze-v0", "ppo"): -52.0,
    ("CappedLunarLander-v0", "capped_ppo"): 265.0,
    ("CappedLunarLander-v0", "cvar_ppo"): 140.0,
    ("CappedLunarLander-v0", "ppo"): 200.0,
}

#: The env variant whose runs the paper's figure shows, where it is not the env's default: Lunar Lander's figure was
#: made with the reference code, which re-seeds every reset with seed 4 (``fixed_reset_seed=4``).
PAPER_VARIANT: dict[str, str] = {"CappedLunarLander-v0": "fixed_reset_seed_4"}

#: The paper's own code (TorchRL, one env copy), run on this kind of machine at the betting game's appendix settings:
#: final CVaR_0.2 after 1M steps of single unseeded runs, per (env, algo, variant), and its speed (issue 5's figures).
PAPER_CODE_REFERENCE: dict[tuple[str, str, str], float] = {
    ("CappedBetting-v0", "capped_ppo", "default"): 3.75,
    ("CappedBetting-v0", "capped_ppo", "win_prob_0.88"): 20.5,
}
PAPER_CODE_STEPS_PER_S = 510.0

SUMMARY_COLUMNS = ["env", "algo", "min_cap", "seed", "env_steps", "final_batch_cvar", "final_eval_cvar", "alpha"]
EXTRA_COLUMNS = ["variant", "last10_batch_cvar", "n_updates", "wall_time_s", "steps_per_s", "optimum", "reached_optimum"]
EXTRA_COLUMNS += ["steps_to_90pct", "steps_per_cpu_s"]
CURVE_COLUMNS = ["env", "algo", "variant", "min_cap", "seed", "update", "env_steps", "batch_cvar", "batch_mean", "n_episodes"]


def _final_eval_cvar(zoo_dir: Path, alpha: float) -> float:
    path = zoo_dir / "cvar_evaluations.npz"
    if not path.is_file():
        return math.nan
    data = np.load(path)
    if len(data["timesteps"]) == 0:
        return math.nan
    return cvar(data["returns"][-1], alpha)


def analyse_run(run: RunLogs) -> tuple[dict, pd.DataFrame] | None:
    """
    The summary row and per-update curve of one finished run.

    :param run: The run.
    :return: ``(summary_row, curve)``, or ``None`` if its logs are incomplete.
    """
    zoo_dir = run.zoo_dir
    if zoo_dir is None:
        return None
    config = run.config()
    n_envs, n_steps = int(config.get("n_envs", 1)), config.get("n_steps")
    if n_steps is None:
        print(f"{run.root}: no n_steps in config.yml, cannot group episodes into updates", file=sys.stderr)
        return None
    alpha = ENV_ALPHA.get(run.env, float(config.get("cvar_alpha", 1.0)))
    min_cap = float(config["min_cap"]) if "min_cap" in config else math.nan
    monitors = [read_monitor(path) for path in sorted(zoo_dir.glob("*.monitor.csv"))]
    curve = batch_curve(monitors, n_envs, int(n_steps), alpha, config.get("n_steps_schedule"))
    if curve.empty:
        return None
    env_kwargs = run.env_kwargs()
    optimum = exact_optimum(run.env, alpha, tuple(sorted(env_kwargs.items())))
    threshold = reach_threshold(optimum) if math.isfinite(optimum) else route_threshold(run.env, alpha, env_kwargs)
    env_steps = int(curve["env_steps"].iloc[-1])
    final = float(curve["batch_cvar"].iloc[-1])
    wall = float(run.done["wall_time_s"]) if run.done else math.nan
    cpu = float(run.done.get("cpu_time_s", math.nan)) if run.done else math.nan  # recorded since 2026-12-13
    row = {
        "env": run.env,
        "algo": run.algo,
        "min_cap": min_cap,
        "seed": run.seed,
        "env_steps": env_steps,
        "final_batch_cvar": final,
        "final_eval_cvar": _final_eval_cvar(zoo_dir, alpha),
        "alpha": alpha,
        "variant": run.variant,
        "last10_batch_cvar": float(curve["batch_cvar"].iloc[-LAST_K:].mean()),
        "n_updates": len(curve),
        "wall_time_s": wall,
        "steps_per_s": env_steps / wall if wall > 0 else math.nan,
        "steps_per_cpu_s": env_steps / cpu if cpu > 0 else math.nan,
        "optimum": optimum,
        "reached_optimum": (final >= threshold) if math.isfinite(threshold) else math.nan,
        "steps_to_90pct": steps_to_threshold(curve["env_steps"].to_numpy(), curve["batch_cvar"].to_numpy(), threshold),
    }
    curve = curve.assign(env=run.env, algo=run.algo, variant=run.variant, min_cap=min_cap, seed=run.seed)
    return row, curve[CURVE_COLUMNS]


def collect(runs_dir: Path = RUNS_DIR, include_unfinished: bool = False) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    Summary rows and curves of the grid's runs.

    :param runs_dir: Root of the grid's runs.
    :param include_unfinished: Also read runs without ``done.json`` (their curves so far; for peeking only).
    :return: ``(summary, curves)`` data frames.
    """
    rows, curves = [], []
    for run in discover(runs_dir):
        if run.done is None and not include_unfinished:
            continue
        result = analyse_run(run)
        if result is not None:
            rows.append(result[0])
            curves.append(result[1])
    summary = pd.DataFrame(rows, columns=SUMMARY_COLUMNS + EXTRA_COLUMNS)
    curve_frame = pd.concat(curves, ignore_index=True) if curves else pd.DataFrame(columns=CURVE_COLUMNS)
    if not summary.empty:
        summary = summary.sort_values(["env", "algo", "variant", "seed"], ignore_index=True)
    return summary, curve_frame


@dataclass(frozen=True)
class SeedStats:
    """
    One line of a table over seeds (:func:`over_seeds`): a per-run value's mean and 95% t-interval, the per-seed
    values, and the seeds counted as a success.

    :param n: Runs of the line.
    :param mean: Mean of the value over its runs (NaN values left out; NaN when none is left).
    :param ci95: Half-width of the mean's 95% Student-t interval (NaN with fewer than two values).
    :param values: Per-run values, in the runs' order.
    :param seeds: The runs' seeds, in the same order.
    :param successes: Runs counted as a success (0 without a success column).
    :param judged: Runs with a success verdict (not NaN; 0 without a success column).
    """

    n: int
    mean: float
    ci95: float
    values: tuple[float, ...]
    seeds: tuple[int, ...]
    successes: int = 0
    judged: int = 0

    @property
    def wilson(self) -> tuple[float, float]:
        """The 95% Wilson interval of ``successes / judged`` (``(nan, nan)`` when no run is judged)."""
        return wilson_interval(self.successes, self.judged)

    def per_seed(self, digits: int = 2, with_seeds: bool = False) -> str:
        """
        :param digits: Decimals of each value.
        :param with_seeds: Name each value's seed (``"300: -4.00, 301: -38.00"``) instead of listing the values alone
            (``"-4.00 -38.00"``).
        :return: The per-run values as one table cell.
        """
        if with_seeds:
            return ", ".join(f"{seed}: {value:.{digits}f}" for seed, value in zip(self.seeds, self.values, strict=True))
        return " ".join(f"{value:.{digits}f}" for value in self.values)


def seed_ranges(seeds: Sequence[int]) -> str:
    """
    :param seeds: Seeds, in any order (repeats allowed).
    :return: The seeds as runs of consecutive integers, e.g. ``"10-15, 20, 22-23"`` (``""`` for none).
    """
    spans: list[list[int]] = []
    for seed in sorted(set(int(s) for s in seeds)):
        if spans and seed == spans[-1][1] + 1:
            spans[-1][1] = seed
        else:
            spans.append([seed, seed])
    return ", ".join(str(lo) if lo == hi else f"{lo}-{hi}" for lo, hi in spans)


def over_seeds(runs: pd.DataFrame, value: str, success: str | None = None) -> SeedStats:
    """
    The statistics of one line over its seeds, whatever the source of its per-run rows: a block's runs
    (``evaluation.csv``), the grid's selection runs (``summary.csv``), the study's (``study.csv``) or a screen's
    (``screens.csv``).

    :param runs: The line's per-run rows (one per seed, with a ``seed`` column), in the order to list them.
    :param value: The per-run column to average (e.g. ``last10_batch_cvar``).
    :param success: A per-run column of success verdicts to count (NaN: not judged); ``None``: none.
    """
    values = runs[value].to_numpy(dtype=float)
    mean, half = t_interval(values)
    seeds = tuple(int(seed) for seed in runs["seed"]) if "seed" in runs.columns else ()
    successes = judged = 0
    if success is not None:
        verdicts = runs[success].dropna()
        successes, judged = int(verdicts.astype(bool).sum()), len(verdicts)
    return SeedStats(len(runs), mean, half, tuple(float(v) for v in values), seeds, successes, judged)


def aggregate(summary: pd.DataFrame) -> pd.DataFrame:
    """
    Per (env, algo, variant) of the grid's selection runs (:func:`over_seeds` of each): seeds, final batch CVaR mean
    and 95% t-interval, seeds reaching the optimum, median steps to 90% of it, env steps/s per core, and the paper's
    reference (on the variant its figure shows: ``PAPER_VARIANT``, else the default).

    :param summary: Per-run summary rows.
    """
    rows = []
    for (env, algo, variant), group in summary.groupby(["env", "algo", "variant"], sort=True):
        final = over_seeds(group, "final_batch_cvar", success="reached_optimum")
        last = over_seeds(group, "last10_batch_cvar")
        evaluated = over_seeds(group, "final_eval_cvar")
        steps = group["steps_to_90pct"].dropna()
        rows.append(
            {
                "env": env,
                "algo": algo,
                "variant": variant,
                "min_cap": group["min_cap"].iloc[0],
                "alpha": group["alpha"].iloc[0],
                "n_seeds": final.n,
                "final_batch_cvar_mean": final.mean,
                "final_batch_cvar_ci95": final.ci95,
                "last10_batch_cvar_mean": last.mean,
                "last10_batch_cvar_ci95": last.ci95,
                "final_eval_cvar_mean": evaluated.mean,
                "final_eval_cvar_ci95": evaluated.ci95,
                "optimum": group["optimum"].iloc[0],
                "seeds_reaching_optimum": f"{final.successes}/{final.judged}" if final.judged else "",
                "median_steps_to_90pct": float(steps.median()) if len(steps) else math.nan,
                "steps_per_s_per_core": float(group["steps_per_s"].mean()),
                "steps_per_cpu_s": float(group["steps_per_cpu_s"].mean()),
                "paper": PAPER_REFERENCE.get((env, algo), math.nan)
                if variant == PAPER_VARIANT.get(env, "default")
                else math.nan,
                "paper_code": PAPER_CODE_REFERENCE.get((env, algo, variant), math.nan),
                "seeds_above_paper_code": _count_above(group["last10_batch_cvar"], (env, algo, variant)),
            }
        )
    return pd.DataFrame(rows)


def _count_above(values: pd.Series, key: tuple[str, str, str]) -> str:
    """``"k/n"``: seeds whose last-10-updates CVaR beats the paper code's final CVaR (empty if there is none)."""
    reference = PAPER_CODE_REFERENCE.get(key)
    if reference is None:
        return ""
    return f"{int((values > reference).sum())}/{len(values)}"


#: The columns that name a run in ``summary.csv`` and ``curves.csv``.
RUN_KEY = ["env", "algo", "variant", "seed"]


def read_committed(path: Path) -> pd.DataFrame:
    """
    :param path: A committed results CSV.
    :return: Its rows, or an empty frame if the file does not exist yet (for :func:`merge_rows`).
    """
    return pd.read_csv(path) if path.is_file() else pd.DataFrame()


def merge_rows(committed: pd.DataFrame, new: pd.DataFrame, key: Sequence[str] = tuple(RUN_KEY)) -> pd.DataFrame:
    """
    The committed rows with those of re-run runs replaced by the new ones (a run is named by ``key``).

    :param committed: Rows read from the committed CSV (empty: the new rows alone).
    :param new: Rows of the runs on disk.
    :param key: The columns that name a run (``RUN_KEY`` for the grid; the study adds ``arm``).
    :return: The merged rows in the committed CSV's columns, sorted by ``key`` (and ``update`` for curves).
    """
    if new.empty:
        return committed
    if committed.empty:
        committed = pd.DataFrame(columns=new.columns)
    key = list(key)
    new_keys = set(map(tuple, new[key].astype(str).to_numpy()))
    kept = committed[[tuple(row) not in new_keys for row in committed[key].astype(str).to_numpy()]]
    parts = [frame for frame in (kept, new[committed.columns.intersection(new.columns)]) if not frame.empty]
    merged = pd.concat(parts, ignore_index=True)
    order = [*key, "update"] if "update" in merged.columns else key
    return merged.sort_values(order, ignore_index=True)
