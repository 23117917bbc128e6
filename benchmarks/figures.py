"""Figures of the grid's curves: batch CVaR against env steps, mean and 95% band over seeds, one PNG per panel."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from benchmarks.stats import ENV_ALPHA, exact_optimum, t_interval

__all__ = ["ALGO_LABELS", "CAPPED_ALGOS", "MASKED_ALGOS", "plot_env"]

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
