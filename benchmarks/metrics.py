"""The paper's metric from the grid's own logs, summaries over seeds, figures, and ``benchmarks/RESULTS.md``.

Regenerate everything from the runs under ``benchmarks/runs/``::

    python -m benchmarks.metrics            # or: python benchmarks/metrics.py --write-results

The metric (Mead et al. 2025, Section 6) is CVaR_α of each update's own training episodes (stochastic policy,
uncapped returns) against env steps. It is computed from the runs' Monitor files (``{i}.monitor.csv``, one per
env copy, every finished episode with its raw return ``r`` and length ``l``): an episode belongs to the update
(rollout) in which it *ends*. Each env copy contributes ``n_steps`` steps to every rollout, so an episode that ends
at cumulative step ``s`` (1-based) of its monitor file ends in rollout ``(s - 1) // n_steps``; that rollout ends at
``(u + 1) * n_envs * n_steps`` env steps. This is the same grouping as the algorithms' ``rollout/cvar``.

Choices where the paper is silent (written into ``RESULTS.md`` too):

- ``final_batch_cvar`` is the CVaR of the last update's episodes (a single batch, as in the paper's curves);
  ``last10_batch_cvar``, the mean of the last 10 updates' batch CVaRs, is less noisy and reported beside it.
- "Reaching the optimum": a seed reaches it if its final batch CVaR is within 10% of ``|optimum|`` of the exact
  optimum (``cvar >= opt - 0.1 |opt|``, i.e. >= 90% of it when it is positive), the optimum from
  :func:`sb3_cvar.exact.optimal_cvar` where it exists. Steps to 90% are the env steps of the first update at
  which the mean of that update's and the two previous updates' batch CVaR crosses the same threshold (one
  lucky batch is not enough).
- 95% confidence intervals over seeds are Student-t intervals: ``mean ± t_{0.975, n-1} s / sqrt(n)``.
- Env steps/s per core: env steps of the run over its wall time (``done.json``; one process, one torch thread,
  start-up included, on a machine shared with other jobs: a lower bound on throughput).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import subprocess
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml
from gymnasium.envs.registration import registry

if __package__ in (None, ""):  # run as a script: make ``benchmarks`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.run_grid import DEFAULT_RUNS_DIR, DONE_MARKER, REPO_ROOT
from sb3_cvar.common.risk import cvar

__all__ = [
    "ENV_ALPHA",
    "PAPER_REFERENCE",
    "RunLogs",
    "batch_curve",
    "collect",
    "guard_route_cvar_bound",
    "main",
    "read_monitor",
    "route_threshold",
    "steps_to_threshold",
    "t_interval",
    "update_index",
]

RESULTS_DIR = REPO_ROOT / "benchmarks" / "results"
RESULTS_MD = REPO_ROOT / "benchmarks" / "RESULTS.md"

#: The CVaR level the paper reports for each env (all algorithms, PPO included, are scored at this α).
ENV_ALPHA: dict[str, float] = {
    "CappedBetting-v0": 0.2,
    "CappedAutonomousVehicle-v0": 0.05,
    "CappedGuardedMaze-v0": 0.05,
    "CappedGuardedMazeDiscrete-v0": 0.2,
    "CappedLunarLander-v0": 0.2,
}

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

#: The paper's own code (TorchRL, one env copy), run on this kind of machine at the betting game's appendix settings:
#: final CVaR_0.2 after 1M steps of single unseeded runs, per (env, algo, variant), and its speed (issue 5's figures).
PAPER_CODE_REFERENCE: dict[tuple[str, str, str], float] = {
    ("CappedBetting-v0", "capped_ppo", "default"): 3.75,
    ("CappedBetting-v0", "capped_ppo", "win_prob_0.88"): 20.5,
}
PAPER_CODE_STEPS_PER_S = 510.0

ALGO_LABELS = {
    "capped_ppo": "Return Capping",
    "cvar_ppo": "CVaR-PPO",
    "cvar_pg": "CVaR-PG",
    "mix_cvar_pg": "MIX",
    "ppo": "Expected value (PPO)",
    # With invalid-action masking (sb3-contrib), as the paper's reference code on the grid envs.
    "maskable_capped_ppo": "Return Capping, masked",
    "maskable_cvar_ppo": "CVaR-PPO, masked",
    "maskable_cvar_pg": "CVaR-PG, masked",
    "ppo_mask": "Expected value (PPO), masked",
}

#: Algorithms with invalid-action masking (their own figure), and the Return Capping ones (minimum-cap figure).
MASKED_ALGOS = ("maskable_capped_ppo", "maskable_cvar_ppo", "maskable_cvar_pg", "ppo_mask")
CAPPED_ALGOS = ("capped_ppo", "maskable_capped_ppo")

SUMMARY_COLUMNS = ["env", "algo", "min_cap", "seed", "env_steps", "final_batch_cvar", "final_eval_cvar", "alpha"]
EXTRA_COLUMNS = ["variant", "last10_batch_cvar", "n_updates", "wall_time_s", "steps_per_s", "optimum", "reached_optimum"]
EXTRA_COLUMNS += ["steps_to_90pct", "steps_per_cpu_s"]
CURVE_COLUMNS = ["env", "algo", "variant", "min_cap", "seed", "update", "env_steps", "batch_cvar", "batch_mean", "n_episodes"]

SMOOTHING = 3  # updates averaged before "steps to 90%" counts as reached
LAST_K = 10  # updates averaged for the less noisy "last 10" final CVaR


# ---------------------------------------------------------------------------------------------------------------
# Pure pieces (unit-tested on synthetic monitor files)
# ---------------------------------------------------------------------------------------------------------------


def read_monitor(path: Path | str) -> pd.DataFrame:
    """
    Read an SB3 Monitor CSV (``#{json}`` header line, then ``r,l,t``).

    :param path: The ``*.monitor.csv`` file.
    :return: Its episodes, with columns ``r`` (raw return), ``l`` (length), ``t`` (wall time since start).
    """
    return pd.read_csv(path, skiprows=1)


def update_index(lengths: Sequence[int] | np.ndarray, n_steps: int) -> np.ndarray:
    """
    Rollout (update) in which each episode of one env copy ends.

    :param lengths: Episode lengths of one monitor file, in order.
    :param n_steps: Steps each env copy contributes to a rollout.
    :return: 0-based update index per episode: ``(cumsum(lengths) - 1) // n_steps``.
    """
    if n_steps < 1:
        raise ValueError(f"n_steps must be positive, got {n_steps!r}")
    ends = np.cumsum(np.asarray(lengths, dtype=np.int64))
    return (ends - 1) // n_steps


def batch_curve(monitors: Iterable[pd.DataFrame], n_envs: int, n_steps: int, alpha: float) -> pd.DataFrame:
    """
    CVaR_α of each update's episodes, pooled over the env copies.

    :param monitors: One Monitor table per env copy.
    :param n_envs: Number of env copies (steps per update = ``n_envs * n_steps``).
    :param n_steps: Steps per env copy per update.
    :param alpha: CVaR level.
    :return: One row per update that has at least one finished episode: ``update`` (0-based), ``env_steps`` (at
        the end of the update), ``batch_cvar``, ``batch_mean``, ``n_episodes``.
    """
    parts = [pd.DataFrame({"update": update_index(m["l"].to_numpy(), n_steps), "r": m["r"].to_numpy()}) for m in monitors]
    parts = [part for part in parts if len(part)]
    if not parts:
        return pd.DataFrame(columns=["update", "env_steps", "batch_cvar", "batch_mean", "n_episodes"])
    episodes = pd.concat(parts, ignore_index=True)
    rows = [
        {
            "update": int(update),
            "env_steps": int((update + 1) * n_envs * n_steps),
            "batch_cvar": cvar(group["r"].to_numpy(), alpha),
            "batch_mean": float(group["r"].mean()),
            "n_episodes": len(group),
        }
        for update, group in episodes.groupby("update", sort=True)
    ]
    return pd.DataFrame(rows)


def t_interval(values: Sequence[float] | np.ndarray, confidence: float = 0.95) -> tuple[float, float]:
    """
    Mean and half-width of the Student-t confidence interval of the mean.

    :param values: Per-seed values (NaNs dropped).
    :param confidence: Coverage of the interval.
    :return: ``(mean, half_width)``; half-width NaN with fewer than two values, both NaN with none.
    """
    from scipy import stats

    sample = np.asarray(values, dtype=np.float64)
    sample = sample[np.isfinite(sample)]
    if sample.size == 0:
        return math.nan, math.nan
    mean = float(sample.mean())
    if sample.size < 2:
        return mean, math.nan
    half = float(stats.t.ppf(0.5 + confidence / 2, sample.size - 1) * sample.std(ddof=1) / math.sqrt(sample.size))
    return mean, half


def reach_threshold(optimum: float, fraction: float = 0.9) -> float:
    """
    The CVaR that counts as reaching ``fraction`` of the optimum: ``opt - (1 - fraction) |opt|``.

    :param optimum: The exact optimal CVaR.
    :param fraction: 0.9 for "90% of the optimum" (for a negative optimum: within 10% of its magnitude).
    """
    return optimum - (1.0 - fraction) * abs(optimum)


def guard_route_cvar_bound(alpha: float, env_kwargs: dict | None = None) -> float:
    """
    An upper bound on CVaR_α of any policy of the continuous Guarded Maze that always takes the short route through
    the guard: at best the 6-step path (return ``goal - 5 · step penalty``) minus the guard cost, which is charged
    with probability ``guard_prob``; when ``guard_prob ≥ α`` the worst α of episodes all pay it, and for an
    ``Exponential(mean m)`` cost the worst ``α / guard_prob`` fraction of costs averages ``m (1 + ln(guard_prob / α))``.
    (Paper variant, α = 0.05: ``11 - 32 (1 + ln 4) = -65.4``; reference-code variant, fixed cost 64: ``-53``.)

    :param alpha: CVaR level.
    :param env_kwargs: The run's env keyword arguments (``guard_prob``, ``guard_cost_mean``, ``fixed_guard_cost``,
        ``goal_reward``, ``step_penalty``); missing ones take the env's defaults.
    :return: The bound, or NaN when ``guard_prob < α`` (the guard need not appear in the worst α at all).
    """
    kwargs = env_kwargs or {}
    guard_prob = float(kwargs.get("guard_prob", 0.2))
    if guard_prob < alpha:
        return math.nan
    best_path = float(kwargs.get("goal_reward", 16.0)) - 5 * float(kwargs.get("step_penalty", 1.0))
    fixed = kwargs.get("fixed_guard_cost")
    tail_mean = float(kwargs.get("guard_cost_mean", 32.0)) * (1 + math.log(guard_prob / alpha))
    cost = float(fixed) if fixed is not None else tail_mean
    return best_path - cost


def route_threshold(env: str, alpha: float, env_kwargs: dict | None = None) -> float:
    """
    For an env without an exact optimum, the CVaR above which a run counts as having found the risk-avoiding route.

    Continuous Guarded Maze: halfway between :func:`guard_route_cvar_bound` and 0 (the guard-avoiding route ends at
    about 16 - 13 = 3 minus noise-induced detours; the paper puts its VaR at -3.7), so a policy above it cannot be
    walking through the guard. NaN for other envs.

    :param env: Env id.
    :param alpha: CVaR level.
    :param env_kwargs: The run's env keyword arguments.
    """
    if env == "CappedGuardedMaze-v0":
        return guard_route_cvar_bound(alpha, env_kwargs) / 2
    return math.nan


def steps_to_threshold(env_steps: np.ndarray, batch_cvar: np.ndarray, threshold: float, window: int = SMOOTHING) -> float:
    """
    Env steps of the first update at which the trailing mean of ``window`` batch CVaRs reaches ``threshold``.

    :param env_steps: Env steps at the end of each update (increasing).
    :param batch_cvar: Batch CVaR of each update.
    :param threshold: The CVaR to reach.
    :param window: Number of consecutive updates averaged.
    :return: The env steps, or NaN if never reached (or no threshold).
    """
    if not math.isfinite(threshold) or len(batch_cvar) < window:
        return math.nan
    smoothed = np.convolve(np.asarray(batch_cvar, dtype=np.float64), np.ones(window) / window, mode="valid")
    hits = np.flatnonzero(smoothed >= threshold)
    return float(np.asarray(env_steps)[hits[0] + window - 1]) if hits.size else math.nan


# ---------------------------------------------------------------------------------------------------------------
# Reading the grid's runs
# ---------------------------------------------------------------------------------------------------------------


@dataclass
class RunLogs:
    """
    One run of the grid, as found on disk.

    :param root: The run's folder (``runs/env/algo/variant/seed_S``).
    :param env: Env id.
    :param algo: RL Zoo algorithm name.
    :param variant: ``default`` or ``min_cap_<X>``.
    :param seed: Seed.
    :param done: Its ``done.json`` content, or ``None`` while unfinished.
    """

    root: Path
    env: str
    algo: str
    variant: str
    seed: int
    done: dict | None

    @property
    def zoo_dir(self) -> Path | None:
        """RL Zoo's save folder (``{root}/{algo}/{env}_{N}``), or ``None`` if not created yet."""
        candidates = sorted((self.root / self.algo).glob(f"{self.env}_*"))
        return candidates[-1] if candidates else None

    def env_kwargs(self) -> dict:
        """The run's env keyword arguments (RL Zoo's ``--env-kwargs``, from its ``args.yml``; ``{}`` if none)."""
        assert self.zoo_dir is not None
        path = self.zoo_dir / self.env / "args.yml"
        if not path.is_file():
            return {}
        with path.open() as file:
            args = dict(yaml.load(file, Loader=yaml.UnsafeLoader))
        return dict(args.get("env_kwargs") or {})

    def config(self) -> dict:
        """The run's ``config.yml`` (RL Zoo writes an OrderedDict; read with the zoo's own loader)."""
        assert self.zoo_dir is not None
        with (self.zoo_dir / self.env / "config.yml").open() as file:
            return dict(yaml.load(file, Loader=yaml.UnsafeLoader))  # our own files, as rl_zoo3 reads them


def discover(runs_dir: Path) -> list[RunLogs]:
    """
    Every run folder under ``runs_dir``, finished or not.

    :param runs_dir: Root of the grid's runs.
    """
    found = []
    for root in sorted(runs_dir.glob("*/*/*/seed_*")):
        if not root.is_dir() or not root.name.removeprefix("seed_").isdigit():  # e.g. run_grid's seed_S.lock files
            continue
        marker = root / DONE_MARKER
        done = json.loads(marker.read_text()) if marker.is_file() else None
        env, algo, variant = root.parts[-4:-1]
        if env not in registry:  # another tool's folder under runs/ (e.g. runs/variants/...), not a grid run
            continue
        found.append(RunLogs(root, env, algo, variant, int(root.name.removeprefix("seed_")), done))
    return found


@functools.cache
def exact_optimum(env: str, alpha: float, env_kwargs: tuple[tuple[str, Any], ...] = ()) -> float:
    """
    The exact optimal CVaR_α of ``env`` from :mod:`sb3_cvar.exact`, NaN where it has none (or is not installed).

    :param env: Env id.
    :param alpha: CVaR level.
    :param env_kwargs: The env's keyword arguments, as sorted ``(key, value)`` pairs.
    """
    try:
        from sb3_cvar.exact import optimal_cvar

        return float(optimal_cvar(env, alpha, **dict(env_kwargs)).cvar)
    except Exception:  # no exact solution for this env (continuous state), or the module is not there yet
        return math.nan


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
    curve = batch_curve(monitors, n_envs, int(n_steps), alpha)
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


def collect(runs_dir: Path = DEFAULT_RUNS_DIR, include_unfinished: bool = False) -> tuple[pd.DataFrame, pd.DataFrame]:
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


def aggregate(summary: pd.DataFrame) -> pd.DataFrame:
    """
    Per (env, algo, variant): seeds, final batch CVaR mean and 95% t-interval, seeds reaching the optimum, median
    steps to 90% of it, env steps/s per core, and the paper's reference (baseline variant only).

    :param summary: Per-run summary rows.
    """
    rows = []
    for (env, algo, variant), group in summary.groupby(["env", "algo", "variant"], sort=True):
        mean, half = t_interval(group["final_batch_cvar"])
        eval_mean, eval_half = t_interval(group["final_eval_cvar"])
        last_mean, last_half = t_interval(group["last10_batch_cvar"])
        reached = group["reached_optimum"].dropna()
        steps = group["steps_to_90pct"].dropna()
        rows.append(
            {
                "env": env,
                "algo": algo,
                "variant": variant,
                "min_cap": group["min_cap"].iloc[0],
                "alpha": group["alpha"].iloc[0],
                "n_seeds": len(group),
                "final_batch_cvar_mean": mean,
                "final_batch_cvar_ci95": half,
                "last10_batch_cvar_mean": last_mean,
                "last10_batch_cvar_ci95": last_half,
                "final_eval_cvar_mean": eval_mean,
                "final_eval_cvar_ci95": eval_half,
                "optimum": group["optimum"].iloc[0],
                "seeds_reaching_optimum": f"{int(reached.astype(bool).sum())}/{len(reached)}" if len(reached) else "",
                "median_steps_to_90pct": float(steps.median()) if len(steps) else math.nan,
                "steps_per_s_per_core": float(group["steps_per_s"].mean()),
                "steps_per_cpu_s": float(group["steps_per_cpu_s"].mean()),
                "paper": PAPER_REFERENCE.get((env, algo), math.nan) if variant == "default" else math.nan,
                "paper_code": PAPER_CODE_REFERENCE.get((env, algo, variant), math.nan),
                "seeds_above_paper_code": _count_above(group["last10_batch_cvar"], (env, algo, variant)),
            }
        )
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------------------------------------------
# Figures and RESULTS.md
# ---------------------------------------------------------------------------------------------------------------


def _plot_band(ax: object, curves: pd.DataFrame, label: str) -> None:
    stats = curves.groupby("env_steps")["batch_cvar"].apply(lambda v: pd.Series(t_interval(v), index=["mean", "half"]))
    stats = stats.unstack().sort_index()
    x = stats.index.to_numpy(dtype=float)
    n = curves["seed"].nunique()
    (line,) = ax.plot(x, stats["mean"], label=f"{label} ({n} seed{'s' if n != 1 else ''})")  # type: ignore[attr-defined]
    half = stats["half"].fillna(0.0).to_numpy()
    ax.fill_between(x, stats["mean"] - half, stats["mean"] + half, color=line.get_color(), alpha=0.2)  # type: ignore[attr-defined]


def plot_env(env: str, curves: pd.DataFrame, out_dir: Path) -> list[Path]:
    """
    Figures of one env: algorithms compared (default variants), and Return Capping under its minimum caps.

    :param env: Env id.
    :param curves: Per-update curves of all runs.
    :param out_dir: Folder for the PNGs.
    :return: The files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    env_curves = curves[curves["env"] == env]
    alpha = ENV_ALPHA.get(env, math.nan)
    optimum = exact_optimum(env, alpha) if math.isfinite(alpha) else math.nan
    written = []
    defaults = env_curves[env_curves["variant"] == "default"]
    masked = defaults["algo"].isin(MASKED_ALGOS)
    panels = [
        ("algorithms", defaults[~masked], "algorithms"),
        ("algorithms_masked", defaults[masked], "algorithms with invalid-action masking"),
        ("min_caps", env_curves[env_curves["algo"].isin(CAPPED_ALGOS)], "Return Capping, minimum caps"),
    ]
    for name, data, title in panels:
        if data.empty:
            continue
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        by = "algo" if name != "min_caps" else ["algo", "min_cap"]
        for key, group in data.groupby(by, sort=True):
            if name == "min_caps":
                label = f"{ALGO_LABELS.get(key[0], key[0])}, min cap {key[1]:g}"
            else:
                label = ALGO_LABELS.get(str(key), str(key))
            _plot_band(ax, group, label)
        if math.isfinite(optimum):
            ax.axhline(optimum, color="k", linestyle="--", linewidth=1, label=f"exact optimum {optimum:.3g}")
        ax.set_xlabel("env steps")
        ax.set_ylabel(f"CVaR$_{{{alpha:g}}}$ of the update's episodes")
        ax.set_title(f"{env}: {title} (mean ± 95% CI)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        path = out_dir / f"{env}_{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def _count_above(values: pd.Series, key: tuple[str, str, str]) -> str:
    """``"k/n"``: seeds whose last-10-updates CVaR beats the paper code's final CVaR (empty if there is none)."""
    reference = PAPER_CODE_REFERENCE.get(key)
    if reference is None:
        return ""
    return f"{int((values > reference).sum())}/{len(values)}"


def speed_lines(summary: pd.DataFrame) -> list[str]:
    """
    RESULTS.md lines comparing env steps per CPU second of the betting game's Return Capping runs (the paper's
    hyperparameters) with the paper's own code.

    :param summary: Per-run summary rows.
    """
    lines = [
        "## Speed against the paper's code",
        "",
        f"The paper's public implementation (TorchRL, one env copy, its own PPO) does about {PAPER_CODE_STEPS_PER_S:.0f} env",
        "steps/s per core on this kind of machine at the betting game's appendix settings (issue 5's measurement; its",
        "code is not run here). Ours, same hyperparameters (5000 steps per update, 5 epochs, batch 50, 256-256 ReLU),",
        "10 env copies, one process and one thread per run: env steps per CPU second of the whole run (start-up,",
        "rollouts and updates). Final CVaR: the mean of the last 10 updates' batch CVaR, per seed; the paper code's",
        "values are single unseeded runs after 1M steps.",
        "",
    ]
    betting = summary[(summary["env"] == "CappedBetting-v0") & (summary["algo"] == "capped_ppo")]
    betting = betting[np.isfinite(betting["steps_per_cpu_s"].astype(float))]
    if betting.empty:
        return [*lines, "No timed betting-game Return Capping run yet (CPU time is recorded since 2026-12-13).", ""]
    lines += [
        "| variant | seed | env steps | env steps per CPU s | × paper code | final CVaR (last 10) | paper code final CVaR |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in betting.itertuples():
        reference = PAPER_CODE_REFERENCE.get((row.env, row.algo, row.variant), math.nan)
        lines.append(
            f"| {row.variant} | {row.seed} | {row.env_steps} | {row.steps_per_cpu_s:.0f} | "
            f"{row.steps_per_cpu_s / PAPER_CODE_STEPS_PER_S:.2f} | {row.last10_batch_cvar:.2f} | {_fmt(reference)} |"
        )
    return [*lines, ""]


def _fmt(value: object, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def _markdown_table(frame: pd.DataFrame, columns: Sequence[str], headers: Sequence[str]) -> list[str]:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for _, row in frame.iterrows():
        lines.append("| " + " | ".join(_fmt(row[c]) for c in columns) + " |")
    return lines


def _git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO_ROOT, capture_output=True, text=True)
        return out.stdout.strip()
    except OSError:
        return "unknown"


def write_results_md(
    summary: pd.DataFrame, aggregated: pd.DataFrame, figures: Sequence[Path], runs: Sequence[RunLogs], path: Path
) -> None:
    """
    Write ``RESULTS.md`` (generated; never edit it by hand).

    :param summary: Per-run rows.
    :param aggregated: Per (env, algo, variant) rows.
    :param figures: PNG files to link.
    :param runs: All run folders found (to list the unfinished ones).
    :param path: Output file.
    """
    agg = aggregated.copy()
    if not agg.empty:
        agg["label"] = agg["algo"].map(lambda a: ALGO_LABELS.get(a, a))
        agg["final"] = [
            f"{m:.3g} ± {h:.2g}" if math.isfinite(h) else _fmt(m)
            for m, h in zip(agg["final_batch_cvar_mean"], agg["final_batch_cvar_ci95"], strict=True)
        ]
        agg["last10"] = [
            f"{m:.3g} ± {h:.2g}" if math.isfinite(h) else _fmt(m)
            for m, h in zip(agg["last10_batch_cvar_mean"], agg["last10_batch_cvar_ci95"], strict=True)
        ]
    lines = [
        "# Benchmark results",
        "",
        "<!-- Generated by `python -m benchmarks.metrics`; do not edit by hand. -->",
        "",
        f"Generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} at commit `{_git_commit()}` from "
        f"{len(summary)} finished runs under `benchmarks/runs/` (grid: `python -m benchmarks.run_grid`).",
        "",
        "Metric (the paper's): CVaR_α of each update's own training episodes (stochastic policy, uncapped returns),",
        f"from the runs' Monitor files; *final* = the last update; *last {LAST_K}* = the mean of the last {LAST_K} updates'",
        "batch CVaR (one batch is noisy). ± is the half-width of a 95% Student-t interval",
        "over seeds. *Paper* is the paper's final value read from its figures (baseline variant only).",
        "*Optimum* is the exact optimal CVaR (`sb3_cvar.exact`) where it exists; a seed *reaches* it when its final",
        "batch CVaR ≥ opt − 0.1·|opt|; *steps to 90%* is the median over seeds of the first update at which the",
        f"mean of {SMOOTHING} consecutive batch CVaRs crosses that threshold. The continuous maze has no exact optimum:",
        "a seed *reaches* the guard-avoiding route when its final batch CVaR is above half the best CVaR any policy",
        "through the guard can have (`route_threshold`; −32.7 at the paper's guard), and *steps to 90%* is the first",
        "update at which the smoothed batch CVaR crosses that line. Env steps/s per core: env steps over",
        "the run's wall time (one process, one thread, start-up included, on a shared machine); *per CPU s*: env",
        "steps over the run's own CPU time (user + system, from `wait4`), its speed on a core of its own (recorded",
        "for runs finished since 2026-12-13 only).",
        "",
        "## Final CVaR per (env, algorithm, minimum cap)",
        "",
    ]
    if agg.empty:
        lines.append("No finished runs yet.")
    else:
        columns = ["env", "alpha", "label", "variant", "min_cap", "n_seeds", "final", "last10", "paper", "paper_code"]
        columns += ["seeds_above_paper_code"]
        columns += ["final_eval_cvar_mean", "optimum", "seeds_reaching_optimum", "median_steps_to_90pct"]
        columns += ["steps_per_s_per_core", "steps_per_cpu_s"]
        headers = ["env", "α", "algorithm", "variant", "min cap", "seeds", "final batch CVaR", f"last {LAST_K} updates"]
        headers += ["paper", "paper code (1 run)", "seeds above it", "final eval CVaR"]
        headers += ["optimum", "seeds reaching", "steps to 90%", "env steps/s/core", "env steps per CPU s"]
        lines += _markdown_table(agg, columns, headers)
    lines += ["", *speed_lines(summary)]
    lines += ["", "## Runs", ""]
    if not summary.empty:
        columns = ["env", "algo", "variant", "min_cap", "seed", "env_steps", "final_batch_cvar", "last10_batch_cvar"]
        columns += ["final_eval_cvar", "reached_optimum", "steps_to_90pct", "wall_time_s", "steps_per_s", "steps_per_cpu_s"]
        lines += _markdown_table(summary, columns, columns)
    unfinished = [run for run in runs if run.done is None]
    if unfinished:
        note = "Not finished (running now, or stopped: no `done.json`; a stopped run restarts from scratch when the same"
        lines += ["", f"{note} `run_grid` command is run again):", ""]
        lines += [f"- {run.env} {run.algo} {run.variant} seed {run.seed}" for run in unfinished]
    if figures:
        lines += ["", "## Figures", ""]
        lines += [f"![{fig.stem}](results/{fig.name})" for fig in figures]
    lines += [
        "",
        "## Related studies",
        "",
        "- `results/variants.md` (`python -m benchmarks.variants`): invalid-action masking on the autonomous vehicle,",
        "  learning-rate decay and advantage normalisation on the discrete maze, and 1 / 4 / 20 env copies at the same",
        "  1000 steps per update (curves and env steps per CPU second).",
        "- `results/throughput.md` (`python -m benchmarks.throughput`): CappedPPO and CVaRPPO against SB3 PPO at the",
        "  betting game's paper settings, and CappedPPO with 1 / 10 / 50 env copies at the same 5000 steps per update.",
        "- The masked algorithms (`maskable_*`, `ppo_mask`) are the paper's methods with sb3-contrib's invalid-action",
        "  masking, as the paper's reference code has on the grid envs; the unmasked rows are the specification's envs.",
        "",
        "Per-run rows: `results/summary.csv`; per-update curves: `results/curves.csv`; aggregates:",
        "`results/aggregate.csv`. Every run is reproducible from its own `config.yml`, `args.yml` and `command.txt`.",
        "",
    ]
    path.write_text("\n".join(lines))


def main(argv: Sequence[str] | None = None) -> int:
    """
    Command-line entry point: write ``benchmarks/results/*`` and ``benchmarks/RESULTS.md``.

    :param argv: Arguments (``sys.argv[1:]`` when ``None``).
    :return: Exit code.
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs-dir", type=Path, default=DEFAULT_RUNS_DIR)
    parser.add_argument("--results-dir", type=Path, default=RESULTS_DIR)
    parser.add_argument("--results-md", type=Path, default=RESULTS_MD)
    parser.add_argument("--write-results", action="store_true", help="(the default) write CSVs, figures and RESULTS.md")
    parser.add_argument("--include-unfinished", action="store_true", help="also read runs still in progress (peek only)")
    parser.add_argument(
        "--from-results",
        action="store_true",
        help="rebuild aggregates, figures and RESULTS.md from the committed results/summary.csv and curves.csv "
        "(no runs needed, e.g. in a fresh clone)",
    )
    args = parser.parse_args(argv)
    args.results_dir.mkdir(parents=True, exist_ok=True)
    if args.from_results:
        summary = pd.read_csv(args.results_dir / "summary.csv")
        curves = pd.read_csv(args.results_dir / "curves.csv")
        runs: list[RunLogs] = []
    else:
        summary, curves = collect(args.runs_dir, args.include_unfinished)
        runs = discover(args.runs_dir)
        summary.to_csv(args.results_dir / "summary.csv", index=False)
        curves.to_csv(args.results_dir / "curves.csv", index=False, float_format="%.6g")
    aggregated = aggregate(summary) if not summary.empty else pd.DataFrame()
    aggregated.to_csv(args.results_dir / "aggregate.csv", index=False)
    figures: list[Path] = []
    for env in sorted(curves["env"].unique()) if not curves.empty else []:
        figures += plot_env(env, curves, args.results_dir)
    write_results_md(summary, aggregated, figures, runs, args.results_md)
    print(f"{len(summary)} runs -> {args.results_dir} and {args.results_md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
