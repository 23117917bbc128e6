"""``benchmarks/RESULTS.md``: the Markdown tables, speed comparison and figure links (generated, never edited).

Its results are the fresh-seed blocks' (the headline, ``results/evaluation.md``, and the paper's figures,
``results/paper_figures.md``, both written by ``python -m benchmarks.evaluation.blocks collect``). Every other section
is built from selection runs (seeds below 1000: the grid's, the anchor's, the study's and the other studies') and is
headed :data:`SELECTION_HEADING` ``+ title``, with :data:`SELECTION_NOTE` as its first line where its own text does
not say it. Both kinds of table come from the same code: per-run rows from
:func:`benchmarks.analysis.summary.analyse_run`, statistics over seeds from
:func:`benchmarks.analysis.summary.over_seeds`, figures from :func:`benchmarks.analysis.figures.plot_bands`.
"""

from __future__ import annotations

import math
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.analysis.figures import ALGO_LABELS
from benchmarks.analysis.logs import RunLogs
from benchmarks.analysis.stats import LAST_K, SMOOTHING
from benchmarks.analysis.summary import PAPER_CODE_REFERENCE, PAPER_CODE_STEPS_PER_S
from benchmarks.paths import REPO_ROOT, RESULTS_MD
from benchmarks.runner.run import yaml_rows

__all__ = ["RESULTS_MD", "SELECTION_HEADING", "SELECTION_NOTE", "speed_lines", "write_results_md"]

#: The start of the heading of every section built from selection runs (seeds below 1000): the record the rows were
#: chosen on, never a result.
SELECTION_HEADING = "## Selection runs: "
#: The first line of such a section, where its own text does not say so.
SELECTION_NOTE = (
    "*Selection runs (seeds below 1000): the record the rows were chosen on, not a result; the results are the "
    "fresh-seed blocks (the headline and the paper's figures above).*"
)


def _selection(title: str, note: bool = True) -> list[str]:
    """The first lines of a section built from selection runs: its heading, and :data:`SELECTION_NOTE` (``note``)."""
    return [f"{SELECTION_HEADING}{title}", "", *([SELECTION_NOTE, ""] if note else [])]


def _included(path: Path, demote: bool = True) -> list[str]:
    """A generated Markdown file's lines for RESULTS.md: without its title and its generator comments, its ``## ``
    headings one level down (``demote``)."""
    body = [line for line in path.read_text().splitlines()[1:] if not line.startswith("<!--")]
    return [f"#{line}" if demote and line.startswith("## ") else line for line in body]


def _after_blank(body: list[str]) -> list[str]:
    """An included file's lines without their leading blank line (:func:`_selection` ends with one)."""
    return body[1:] if body[:1] == [""] else body


#: Epochs per update in the paper's code at the betting game's appendix settings (the speed comparison's baseline).
_PAPER_EPOCHS = 5


def speed_lines(summary: pd.DataFrame) -> list[str]:
    """
    RESULTS.md lines comparing env steps per CPU second of the betting game's Return Capping runs (the paper's
    hyperparameters) with the paper's own code.

    :param summary: Per-run summary rows.
    """
    row = yaml_rows("capped_ppo")["CappedBetting-v0"]
    epochs = int(row.get("n_epochs", 10))  # a row without n_epochs trains with SB3 PPO's default, 10
    steps = int(row["n_envs"]) * int(row["n_steps"])
    if epochs == _PAPER_EPOCHS:
        epochs_text = f"{epochs} epochs, as the paper's code"
    else:
        # The shipped row's epochs come from the study (results/study.md); more epochs cost more per env step.
        ratio = epochs / _PAPER_EPOCHS
        epochs_text = f"{epochs} epochs where the paper's code runs {_PAPER_EPOCHS}, so {ratio:g}x its gradient steps"
    lines = [
        *_selection("speed against the paper's code"),
        f"The paper's public implementation (TorchRL, one env copy, its own PPO) does about {PAPER_CODE_STEPS_PER_S:.0f} env",
        "steps/s per core on this kind of machine at the betting game's appendix settings (issue 5's measurement; its",
        f"code is not run here). Ours, the shipped row ({steps} steps per update, batch {row['batch_size']}, 256-256 ReLU;",
        f"{epochs_text}), {row['n_envs']} env copies, one process and one thread per run: env steps per CPU second of the",
        "whole run (start-up, rollouts and updates). Final CVaR: the mean of the last 10 updates' batch CVaR, per seed;",
        "the paper code's values are single unseeded runs after 1M steps. The ratio is against that one measurement, so",
        "it holds only for runs made on a machine as fast as the one that made it; the machines that ran these rows",
        "have differed by up to 4x between sessions (same-machine ratios against SB3 PPO: `results/throughput.md`).",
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
        "<!-- Generated by `python -m benchmarks.analysis.metrics`; do not edit by hand. -->",
        "",
        f"Generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} at commit `{_git_commit()}`.",
        "",
        "The results are the fresh-seed blocks' (seeds from 1000, `python -m benchmarks.evaluation.blocks`): the headline",
        "and the paper's figures below. Every later section is headed *Selection runs*: seeds below 1000, the record the",
        f"rows were chosen on, not a result ({len(summary)} finished grid runs under `benchmarks/runs/`, from",
        "`python -m benchmarks.runner.grid`; the anchor; the studies).",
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
    ]
    evaluation = path.parent / "results" / "evaluation.md"
    lines += ["## Headline: fresh-seed evaluation blocks", ""]
    if evaluation.is_file():  # python -m benchmarks.evaluation.blocks collect: the only numbers this package claims
        body = _included(evaluation, demote=False)
        while body and not body[0].strip():
            body.pop(0)
        lines += body
    else:
        lines.append("No block has been run yet (`python -m benchmarks.evaluation.blocks run --rows ...`).")
    figures_md = path.parent / "results" / "paper_figures.md"
    if figures_md.is_file():  # python -m benchmarks.evaluation.paper_figures: the paper's panels, drawn from the blocks
        lines += ["", "## The paper's figures from fresh-seed blocks", *_included(figures_md, demote=False)]
    anchor = path.parent / "results" / "anchor.md"
    if anchor.is_file():  # python -m benchmarks.anchor collect: the paper's code beside ours, same row, same seeds
        body = _after_blank(_included(anchor))
        lines += ["", *_selection("the anchor, the paper's code and ours on the continuous maze"), *body]
    screens = path.parent / "results" / "screens.md"
    if screens.is_file():  # python -m benchmarks.studies.screen collect: every arm tried on each row, with its seeds
        body = _after_blank(_after_blank(_included(screens)))  # the blank lines around its generator comment
        lines += ["", *_selection("every screen, by evaluation row"), *body]
    lines += [
        "",
        *_selection("final CVaR per (env, algorithm, minimum cap)", note=False),
        "The runs below (seeds 0-5 and the study's seeds) are the ones the shipped rows were chosen on: the study's",
        "record, not a measure of what a new seed will give. The headline above is.",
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
    lines += ["", *_selection("every grid run")]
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
        lines += ["", *_selection("figures of the grid's runs")]
        lines += [f"![{fig.stem}](results/{fig.name})" for fig in figures]
    study = path.parent / "results" / "study.md"
    if study.is_file():
        # The study's own generated tables (per env, which seeds reach which threshold), under one heading.
        findings = path.parent / "study_findings.md"  # the one hand-written part: what the tables mean
        notes = findings.read_text().splitlines() if findings.is_file() else []
        lines += ["", *_selection("the training study (issue 9)"), *notes]
        lines += _included(study)
    tuning = path.parent / "results" / "tuning.md"
    if tuning.is_file():  # the CVaR tuning run's own generated table (python -m benchmarks.studies.tuning)
        body = _after_blank(_included(tuning))
        lines += ["", *_selection("CVaR tuning with RL Zoo's -optimize (issue 12)"), *body]
    lines += [
        "",
        *_selection("related studies"),
        "- `results/variants.md` (`python -m benchmarks.studies.variants`): invalid-action masking on the autonomous vehicle,",
        "  learning-rate decay and advantage normalisation on the discrete maze, and 1 / 4 / 20 env copies at the same",
        "  1000 steps per update (curves and env steps per CPU second).",
        "- `results/study.md` (`python -m benchmarks.studies.study`): the training study of issue 9, one option of",
        "  `sb3_cvar.common.training` at a time on Return Capping (section above); `results/betting_gap.md`",
        "  (`python -m benchmarks.diagnoses.betting_gap`): the betting game's gap to the exact optimum, per seed;",
        "  `results/betting_signal.md` (`python -m benchmarks.diagnoses.betting_signal`): per round, the exact "
        "advantages of the",
        "  capped objective next to the critic's error.",
        "- `results/tuning.md` (`python -m benchmarks.studies.tuning`): RL Zoo `-optimize` for CVaR_0.2 on the betting game",
        "  (CappedPPO, 100k steps per trial), the best trial's exact CVaR against the shipped YAML row's, per seed.",
        "- `results/throughput.md` (`python -m benchmarks.speed.throughput`): CappedPPO and CVaRPPO against SB3 PPO at the",
        "  betting game's paper settings, and CappedPPO with 1 / 10 / 50 env copies at the same 5000 steps per update.",
        "- The masked algorithms (`maskable_*`, `ppo_mask`) are the paper's methods with sb3-contrib's invalid-action",
        "  masking, as the paper's reference code has on the grid envs; the unmasked rows are the specification's envs.",
        "",
        "Per-run rows: `results/summary.csv`; per-update curves: `results/curves.csv`; aggregates:",
        "`results/aggregate.csv`. Every run is reproducible from its own `config.yml`, `args.yml` and `command.txt`.",
        "",
    ]
    path.write_text("\n".join(lines))
