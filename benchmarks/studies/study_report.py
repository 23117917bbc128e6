"""The Return Capping training study's tables (issue 9): ``results/study.{csv,md}``, the curves, the collapse table
and the per-seed figures, from the runs under ``benchmarks/runs/study/`` merged with the committed rows.

Written by :mod:`benchmarks.studies.study` (``--update-results``), which runs the arms. What the tables show is read in
``benchmarks/study_findings.md`` (the training-study section of ``benchmarks/RESULTS.md``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks.analysis.figures import SeedPanel, plot_seed_panels
from benchmarks.analysis.logs import sb3_log_rows
from benchmarks.analysis.stats import ENV_ALPHA, route_threshold
from benchmarks.analysis.summary import RUN_KEY, collect, merge_rows, over_seeds, read_committed
from benchmarks.paths import RESULTS_DIR, STUDY_DIR
from benchmarks.runner.run import Run
from benchmarks.studies.study_arms import ARMS

__all__ = [
    "COLLAPSE_HEADING",
    "COLLAPSE_KEY",
    "RESULTS_DIR",
    "SEED_FIGURES",
    "STUDY_COLUMNS",
    "STUDY_DIR",
    "STUDY_KEY",
    "TARGETS",
    "VARIANT_TARGETS",
    "collapse_markdown",
    "collapses",
    "committed_collapse_section",
    "committed_tables",
    "markdown",
    "seed_figure_panels",
    "study_tables",
    "target",
    "write_seed_figures",
    "write_tables",
]


#: Per env: (threshold a seed's last-10 batch CVaR must reach, what it means).
TARGETS: dict[str, tuple[float, str]] = {
    "CappedGuardedMazeDiscrete-v0": (-4.4, "within 10% of the optimum −4"),
    "CappedAutonomousVehicle-v0": (26.0, "≥ 26.0 (optimum 26.34)"),
    "CappedBetting-v0": (20.5, "≥ 20.5 at p = 0.88 (the paper code's run)"),
    "CappedGuardedMaze-v0": (-7.0, "≥ −7 (guard-avoiding, the paper's figure)"),
    "CappedLunarLander-v0": (200.0, "≥ 200"),
}


#: Per (env, variant) where a variant's target differs from its env's: the betting game at the paper's p = 0.8.
VARIANT_TARGETS: dict[tuple[str, str], tuple[float, str]] = {
    ("CappedBetting-v0", "default"): (3.75, "≥ 3.75 at p = 0.8 (the paper code's run)"),
}


#: Per-seed figures written with the tables (``results/<name>.png``): name -> (env, algo, arms (one row each),
#: variants (one column each, as env kwargs), y range). The continuous maze's shipped row and its entropy-schedule
#: arms at both guards: the trade-off between the reference guard's target and the paper guard's late leavers.
SEED_FIGURES: dict[str, tuple[str, str, tuple[str, ...], tuple[dict[str, str], ...], tuple[float, float]]] = {
    "study_CappedGuardedMaze-v0_seeds": (
        "CappedGuardedMaze-v0",
        "maskable_capped_ppo",
        (
            "rfk_ic_0_down_0.5",
            "rfk_ic_0_down_0.5_sharpen_0.02",
            "rfk_ic_0_down_0.5_explore_0.01_sharpen_0.02",
            "rfk_ic_0_down_0.5_sharpen_at_cvar_-20",
            "rfk_ic_0_down_0.5_sharpen_0.02_after_cvar_-20",
        ),
        ({}, {"penalty_steps": "32", "guard_prob": "0.05", "fixed_guard_cost": "64.0"}),
        (-90.0, 0.0),
    ),
}


def seed_figure_panels(
    curves: pd.DataFrame, env: str, algo: str, arms: Sequence[str], variants: Sequence[dict[str, str]]
) -> list[list[SeedPanel]]:
    """
    The panels of one :data:`SEED_FIGURES` entry: per arm (row) and variant (column), its runs' per-seed curves with
    the study's target and, for the continuous maze, the guard route's line
    (:func:`benchmarks.analysis.stats.route_threshold`).

    :param curves: The study's per-update curves (``study_curves.csv``).
    :param env: Env id.
    :param algo: Algorithm.
    :param arms: Arms, one row each.
    :param variants: Env kwargs, one column each (``{}``: the paper's env).
    :return: The rows of panels.
    """
    alpha = ENV_ALPHA.get(env, math.nan)
    rows = []
    for arm in arms:
        row = []
        for kwargs in variants:
            variant = Run(env, algo, 0, env_kwargs=tuple(kwargs.items())).variant
            runs = curves[(curves["arm"] == arm) & (curves["env"] == env) & (curves["algo"] == algo)
                          & (curves["variant"] == variant)]  # fmt: skip
            threshold, _ = target(env, variant)
            route = route_threshold(env, alpha, {key: float(value) for key, value in kwargs.items()})
            guard = "the paper's guard" if not kwargs else ", ".join(f"{k} {v}" for k, v in kwargs.items())
            title = f"{arm}\n{guard}: {runs['seed'].nunique()} seeds"
            row.append(SeedPanel(title, runs, ((threshold, "target"), (route, "guard route below"))))
        rows.append(row)
    return rows


def write_seed_figures(curves: pd.DataFrame, results_dir: Path) -> list[Path]:
    """
    Write :data:`SEED_FIGURES` from the study's curves.

    :param curves: The study's per-update curves.
    :param results_dir: The folder for the PNGs.
    :return: The files written.
    """
    written = []
    for name, (env, algo, arms, variants, ylim) in SEED_FIGURES.items():
        panels = seed_figure_panels(curves, env, algo, arms, variants)
        title = f"{env}, {algo}: batch CVaR per seed (study arms)"
        written.append(plot_seed_panels(panels, title, results_dir / f"{name}.png", ylim=ylim))
    return written


def target(env: str, variant: str) -> tuple[float, str]:
    """
    :param env: Env id.
    :param variant: The runs' variant name (``default`` or the env kwargs').
    :return: (threshold a seed's last-10 batch CVaR must reach, what it means); NaN for an env without one.
    """
    return VARIANT_TARGETS.get((env, variant), TARGETS.get(env, (math.nan, "")))


def study_tables(study_dir: Path = STUDY_DIR) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    :param study_dir: Root of the study's runs (one folder per arm).
    :return: ``(summary, curves)`` of every finished run, with an ``arm`` column.
    """
    summaries, curves = [], []
    for arm_dir in sorted(path for path in study_dir.iterdir() if path.is_dir()) if study_dir.is_dir() else []:
        summary, curve = collect(arm_dir)
        summaries.append(summary.assign(arm=arm_dir.name))
        curves.append(curve.assign(arm=arm_dir.name))
    if not summaries:
        return pd.DataFrame(), pd.DataFrame()
    return pd.concat(summaries, ignore_index=True), pd.concat(curves, ignore_index=True)


#: The columns of ``results/study.csv`` (one row per run).
STUDY_COLUMNS = ["arm", "env", "variant", "algo", "seed", "env_steps", "last10_batch_cvar", "final_batch_cvar",
                 "final_eval_cvar", "optimum", "steps_per_cpu_s"]  # fmt: skip
#: The columns that name a study run (the grid's ``RUN_KEY`` plus the arm), and a collapse-table row.
STUDY_KEY = ["arm", *RUN_KEY]
COLLAPSE_KEY = ["arm", "algo", "seed"]
#: The heading that opens the collapse section of ``study.md``.
COLLAPSE_HEADING = "## Where runs lose the optimal route"


def committed_tables(
    results_dir: Path, summary: pd.DataFrame, curves: pd.DataFrame, collapse_rows: pd.DataFrame
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """
    The study's rows on disk added to the committed ones, so that a session with only its own runs on disk (a fresh
    clone has none: runs are not committed) extends the tables instead of replacing them. A run on disk replaces
    the committed row of the same arm, env, algo, variant and seed.

    :param results_dir: Folder of the committed ``study.csv``, ``study_curves.csv`` and ``study_collapses.csv``.
    :param summary: :func:`study_tables`' summary of the runs on disk.
    :param curves: Its per-update curves.
    :param collapse_rows: :func:`collapses` of the runs on disk.
    :return: ``(summary, curves, collapses)``, merged; the summary in :data:`STUDY_COLUMNS`.
    """
    new_summary = summary[STUDY_COLUMNS] if not summary.empty else summary
    return (
        merge_rows(read_committed(results_dir / "study.csv"), new_summary, STUDY_KEY),
        merge_rows(read_committed(results_dir / "study_curves.csv"), curves, STUDY_KEY),
        merge_rows(read_committed(results_dir / "study_collapses.csv"), collapse_rows, COLLAPSE_KEY),
    )


def committed_collapse_section(study_md: Path | None = None) -> list[str]:
    """
    The collapse section of the committed ``study.md``, for when no run it was computed from is on disk and no
    ``study_collapses.csv`` holds its rows (the runs of the sessions before that file existed).

    :param study_md: The committed Markdown (``results/study.md`` when ``None``).
    :return: Its lines from the collapse heading on (empty if it has none).
    """
    path = RESULTS_DIR / "study.md" if study_md is None else study_md
    lines = path.read_text().splitlines() if path.is_file() else []
    start = next((i for i, line in enumerate(lines) if line.startswith(COLLAPSE_HEADING)), None)
    if start is None:
        return []
    return lines[start:] if lines[-1] == "" else [*lines[start:], ""]


def collapses(study_dir: Path = STUDY_DIR, env: str = "CappedGuardedMazeDiscrete-v0") -> pd.DataFrame:
    """
    Runs that reached the optimal route and lost it, and what the update before the loss looked like.

    A run *holds the route* once three consecutive updates have batch CVaR >= the env's target; it *loses* it at the
    first later update with batch CVaR below −20 (it *recovers* if its last 10 updates still average >= the target).
    For the update that produced the losing policy (the one before): its mean approximate KL against the largest of
    the 10 updates before it, its policy entropy and the cap.

    :param study_dir: Root of the study's runs.
    :param env: Env id (its ``TARGETS`` threshold is used).
    :return: One row per run: arm, algo, seed, where it held and lost the route, recovery, KL, entropy, cap.
    """
    threshold = TARGETS[env][0]
    rows = []
    for log in sorted(study_dir.glob(f"*/{env}/*/*/seed_*/train.log")):
        arm, algo, seed = log.parts[-6], log.parts[-4], int(log.parts[-2].removeprefix("seed_"))
        if not (log.parent / "done.json").is_file():
            continue
        table = [row for row in sb3_log_rows(log) if "rollout/cvar" in row]
        cvars = [row["rollout/cvar"] for row in table]
        held = next((i for i in range(2, len(cvars)) if min(cvars[i - 2 : i + 1]) >= threshold), None)
        lost = None if held is None else next((i for i in range(held, len(cvars)) if cvars[i] < -20), None)
        row: dict[str, Any] = {"arm": arm, "algo": algo, "seed": seed, "held_at_steps": math.nan,
                               "lost_at_steps": math.nan, "kl_before_loss": math.nan, "max_kl_earlier": math.nan,
                               "recovered": bool(len(cvars) >= 10 and sum(cvars[-10:]) / 10 >= threshold),
                               "entropy_before_loss": math.nan, "cap_before_loss": math.nan}  # fmt: skip
        if held is not None:
            row["held_at_steps"] = table[held]["time/total_timesteps"]
        if lost is not None and lost >= 1:
            before = table[lost - 1]
            earlier = [r["train/approx_kl"] for r in table[max(0, lost - 11) : lost - 1] if "train/approx_kl" in r]
            row.update(
                lost_at_steps=table[lost]["time/total_timesteps"],
                kl_before_loss=before.get("train/approx_kl", math.nan),
                entropy_before_loss=-before.get("train/entropy_loss", math.nan),
                cap_before_loss=before.get("rollout/cap", math.nan),
            )
            row["max_kl_earlier"] = max(earlier) if earlier else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


def collapse_markdown(table: pd.DataFrame, env: str = "CappedGuardedMazeDiscrete-v0") -> list[str]:
    """:return: The collapse table as Markdown lines."""
    lines = [f"{COLLAPSE_HEADING} ({env})", "",
             f"Held: the first update of three in a row at batch CVaR ≥ {TARGETS[env][0]}; lost: the first update after "
             "that below −20; recovered: its last 10 updates back at the target. For the update before each loss: its "
             "mean approximate KL (and the largest of the 10 updates before it) and the policy entropy (nats).", "",
             "| arm | algo | runs | held the route | then lost it | of which recovered | KL before loss (largest of "
             "the 10 before) | entropy before loss |", "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for (arm, algo), group in table.groupby(["arm", "algo"], sort=True):
        held = group["held_at_steps"].notna()
        lost = group["lost_at_steps"].notna()
        pairs = zip(group.loc[lost, "kl_before_loss"], group.loc[lost, "max_kl_earlier"], strict=True)
        kl = ", ".join(f"{k:.4f} ({m:.4f})" for k, m in pairs) or "–"
        recovered = int((lost & group["recovered"]).sum())
        entropy = ", ".join(f"{e:.3f}" for e in group.loc[lost, "entropy_before_loss"]) or "–"
        lines.append(
            f"| {arm} | {algo} | {len(group)} | {int(held.sum())} | {int(lost.sum())} | {recovered} | {kl} | {entropy} |"
        )
    return [*lines, ""]


def markdown(summary: pd.DataFrame) -> list[str]:
    """The study's tables: per (env, variant), one row per arm with its seeds' last-10 batch CVaR."""
    lines = ["# Return Capping training study (issue 9)", "", "Generated by `python -m benchmarks.studies.study --table-only "
             "--update-results` from the runs under `benchmarks/runs/study/`; the criterion is in the script's "
             "docstring. Figures: mean batch CVaR over each run's last 10 updates.", ""]  # fmt: skip
    for (env, variant, algo), group in summary.groupby(["env", "variant", "algo"], sort=True):
        threshold, meaning = target(env, variant)
        lines += [f"## {env} ({variant}), {algo}", "", f"A seed counts when its figure is {meaning}.", "",
                  "| arm | what changes | seeds at target | mean ± 95% CI | per seed |", "|---|---|---|---|---|"]  # fmt: skip
        rows = []
        for arm, runs in group.groupby("arm"):
            runs = runs.sort_values("seed")
            at_target = runs["last10_batch_cvar"] >= threshold if math.isfinite(threshold) else False
            line = over_seeds(runs.assign(at_target=at_target), "last10_batch_cvar", success="at_target")
            rows.append((-line.successes, -line.mean, arm, line))
        for _, _, arm, line in sorted(rows, key=lambda row: row[:3]):
            ci = f"{line.mean:.2f} ± {line.ci95:.2f}" if math.isfinite(line.ci95) else f"{line.mean:.2f}"
            purpose = ARMS[arm].purpose if arm in ARMS else "?"
            lines.append(f"| {arm} | {purpose} | {line.successes}/{line.n} | {ci} | {line.per_seed(with_seeds=True)} |")
        lines.append("")
    return lines


def write_tables(results_dir: Path, write: bool) -> str | None:
    """
    The study's tables: the runs on disk merged with the committed rows (:func:`committed_tables`).

    :param results_dir: The folder of ``study.csv``, ``study_curves.csv``, ``study_collapses.csv`` and ``study.md``
        (``benchmarks/results/``).
    :param write: Whether to write the merged tables there (else they are only returned).
    :return: The Markdown, or ``None`` when there is no finished study run at all.
    """
    summary, curves, collapse_rows = committed_tables(results_dir, *study_tables(), collapses())
    if summary.empty:
        return None
    collapse_lines = collapse_markdown(collapse_rows) if not collapse_rows.empty else committed_collapse_section()
    text = "\n".join(markdown(summary) + collapse_lines) + "\n"
    if write:
        summary.sort_values(["env", "variant", "algo", "arm", "seed"]).to_csv(results_dir / "study.csv", index=False)
        curves.to_csv(results_dir / "study_curves.csv", index=False, float_format="%.6g")
        if not collapse_rows.empty:
            collapse_rows.to_csv(results_dir / "study_collapses.csv", index=False, float_format="%.6g")
        (results_dir / "study.md").write_text(text)
        write_seed_figures(curves, results_dir)
    return text
