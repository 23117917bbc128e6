"""Figures of runs' curves: batch CVaR against env steps, mean and 95% band over seeds, one PNG per panel.

:func:`plot_bands` draws every such panel, whatever the source of its curves: the grid's selection runs
(:func:`plot_env`, ``curves.csv``) and the blocks (:func:`benchmarks.evaluation.paper_figures.plot_figure`,
``evaluation_curves.csv``). :func:`plot_seed_panels` draws one line per seed instead (the study's figures).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from benchmarks.analysis.stats import ENV_ALPHA, exact_optimum, t_interval
from benchmarks.runner.run import CAPPED_ALGOS

__all__ = ["ALGO_LABELS", "MASKED_ALGOS", "SeedPanel", "plot_bands", "plot_env", "plot_seed_panels"]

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


def _plot_band(ax: object, curves: pd.DataFrame, label: str) -> None:
    stats = curves.groupby("env_steps")["batch_cvar"].apply(lambda v: pd.Series(t_interval(v), index=["mean", "half"]))
    stats = stats.unstack().sort_index()
    x = stats.index.to_numpy(dtype=float)
    n = curves["seed"].nunique()
    (line,) = ax.plot(x, stats["mean"], label=f"{label} ({n} seed{'s' if n != 1 else ''})")  # type: ignore[attr-defined]
    half = stats["half"].fillna(0.0).to_numpy()
    ax.fill_between(x, stats["mean"] - half, stats["mean"] + half, color=line.get_color(), alpha=0.2)  # type: ignore[attr-defined]


def plot_bands(
    bands: Sequence[tuple[str, pd.DataFrame]], env: str, title: str, path: Path, legend_fontsize: float = 8
) -> Path:
    """
    One panel: per line, its mean batch CVaR over seeds against env steps with a 95% t-band, and the env's exact
    optimum where it has one.

    :param bands: ``(label, curves)`` per line, in the order drawn; the curves have ``seed``, ``env_steps`` and
        ``batch_cvar`` (one row per run and update).
    :param env: The env id (its CVaR level and exact optimum).
    :param title: The panel's title.
    :param path: The PNG to write.
    :param legend_fontsize: The legend's font size.
    :return: ``path``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    alpha = ENV_ALPHA.get(env, math.nan)
    optimum = exact_optimum(env, alpha) if math.isfinite(alpha) else math.nan
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, curves in bands:
        _plot_band(ax, curves, label)
    if math.isfinite(optimum):
        ax.axhline(optimum, color="k", linestyle="--", linewidth=1, label=f"exact optimum {optimum:.3g}")
    ax.set_xlabel("env steps")
    ax.set_ylabel(f"CVaR$_{{{alpha:g}}}$ of the update's episodes")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=legend_fontsize)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_env(env: str, curves: pd.DataFrame, out_dir: Path) -> list[Path]:
    """
    Figures of one env's grid runs (:func:`plot_bands`): algorithms compared (default variants), and Return Capping
    under its minimum caps.

    :param env: Env id.
    :param curves: Per-update curves of all runs.
    :param out_dir: Folder for the PNGs.
    :return: The files written.
    """
    env_curves = curves[curves["env"] == env]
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
        by = "algo" if name != "min_caps" else ["algo", "min_cap"]
        bands = []
        for key, group in data.groupby(by, sort=True):
            if name == "min_caps":
                label = f"{ALGO_LABELS.get(key[0], key[0])}, min cap {key[1]:g}"
            else:
                label = ALGO_LABELS.get(str(key), str(key))
            bands.append((label, group))
        # Two lines: long titles fit.
        written.append(plot_bands(bands, env, f"{env}: {title}\n(mean ± 95% CI over seeds)", out_dir / f"{env}_{name}.png"))
    return written


@dataclass(frozen=True)
class SeedPanel:
    """
    One panel of :func:`plot_seed_panels`: one line per seed.

    :param title: The panel's title.
    :param curves: Per-update curves (``seed``, ``env_steps``, ``batch_cvar``) of the panel's runs.
    :param lines: Horizontal reference lines, ``(value, label)``; NaN values are left out.
    """

    title: str
    curves: pd.DataFrame
    lines: tuple[tuple[float, str], ...] = ()


def plot_seed_panels(
    panels: Sequence[Sequence[SeedPanel]], title: str, path: Path, ylim: tuple[float, float] | None = None
) -> Path:
    """
    A grid of panels (rows × columns, shared axes) with every seed's batch CVaR curve, where a mean over seeds would
    hide how each run goes: when it leaves a route, or whether one seed carries a mean. A seed has the same colour in
    every panel.

    :param panels: The rows of panels (every row as long as the first).
    :param title: The figure's title.
    :param path: The PNG to write.
    :param ylim: The y range (the curves' own when ``None``); values outside it are clipped.
    :return: ``path``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_rows, n_cols = len(panels), len(panels[0])
    if n_rows == 0 or n_cols == 0 or any(len(row) != n_cols for row in panels):
        raise ValueError(f"panels must be a non-empty grid of equal rows, got row lengths {[len(r) for r in panels]}")
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(4.8 * n_cols, 2.9 * n_rows), sharex=True, sharey=True,
                             squeeze=False)  # fmt: skip
    colours = plt.get_cmap("tab10")
    for row, row_axes in zip(panels, axes, strict=True):
        for panel, ax in zip(row, row_axes, strict=True):
            for seed, run in panel.curves.groupby("seed", sort=True):
                run = run.sort_values("env_steps")
                ax.plot(run["env_steps"], run["batch_cvar"], color=colours(int(seed) % 10), linewidth=0.8,
                        label=f"seed {seed}")  # fmt: skip
            for value, label in panel.lines:
                if math.isfinite(value):
                    ax.axhline(value, color="k", linestyle="--" if "target" in label else ":", linewidth=0.9,
                               label=f"{label} ({value:.3g})")  # fmt: skip
            if panel.curves.empty:
                ax.text(0.5, 0.5, "no runs", transform=ax.transAxes, ha="center", va="center")
            ax.set_title(panel.title, fontsize=8)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6, loc="lower right", ncol=2)
    if ylim is not None:
        axes[0, 0].set_ylim(*ylim)  # (shared by all panels)
    for ax in axes[-1]:
        ax.set_xlabel("env steps")
    for ax in axes[:, 0]:
        ax.set_ylabel("batch CVaR")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
