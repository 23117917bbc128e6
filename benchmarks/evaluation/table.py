"""The headline table of the fresh-seed blocks: per row, its latest block's success fraction (Wilson) and mean (t).

Each row's block goes through :func:`benchmarks.analysis.summary.over_seeds`, the statistics over seeds every table
of ``RESULTS.md`` uses (the selection runs' too).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.analysis.summary import over_seeds
from benchmarks.evaluation.rows import FIGURE_LINE, ROWS

__all__ = ["format_mean", "headline_markdown", "history_markdown", "latest_of", "summarise"]


def summarise(evaluation: pd.DataFrame, manifest: Sequence[dict], every_block: bool = False) -> pd.DataFrame:
    """
    The headline table: per row, its latest block's success fraction (Wilson 95%), mean (t 95%), per-seed values,
    whether the target is met, and every block the row has used.

    :param evaluation: :func:`collect`'s per-run table.
    :param manifest: The started blocks.
    :param every_block: One line per block of each row (in the order they were started), each judged against the
        row's target as it stands, instead of the latest block only (``results/evaluation.md``'s record of every
        block).
    """
    out, latest = [], {}
    for name in ROWS:
        entries = [entry for entry in manifest if entry["row"] == name]
        blocks = [entry["block"] for entry in entries]
        for entry in entries if every_block else entries[-1:]:
            runs = evaluation[(evaluation["row"] == name) & (evaluation["block"] == entry["block"])]
            out.append({**_block_line(name, entry["block"], runs, blocks), "yaml_hash": entry.get("yaml_hash", "")})
        if blocks:
            latest[name] = out[-1]
    # A target on another row's mean: that row's own latest block, once it is finished.
    finished = {name: r["mean"] for name, r in latest.items() if r["target_met"] != "(block unfinished)"}
    for r in out:
        other = ROWS[r["row"]].above_row
        if other is not None and r["target_met"] == "yes":
            r["target_met"] = f"(no finished block of {other})" if other not in finished else (
                "yes" if r["mean"] > finished[other] else "no")  # fmt: skip
    return pd.DataFrame(out)


def _block_line(name: str, block: int, runs: pd.DataFrame, blocks: Sequence[int]) -> dict:
    """
    :param name: The row's name (:data:`ROWS`).
    :param block: The block.
    :param runs: The block's runs (finished or not).
    :param blocks: Every block the row has had.
    :return: :func:`summarise`'s line of the block (before the comparison with another row's mean).
    """
    row = ROWS[name]
    done = runs[runs["status"] == "done"]
    line = over_seeds(done, "last10_batch_cvar", success="success")
    successes, n, mean, half = line.successes, line.n, line.mean, line.ci95
    low, high = line.wilson
    met = n == len(runs) and n > 0 and successes >= math.ceil(row.min_fraction * n - 1e-9)
    if row.min_mean is not None:
        met = met and mean >= row.min_mean
    met = met and _exact_target_met(done, row.exact_min_seed, row.exact_min_mean)
    verdict = ("yes" if met else "no") if n == len(runs) else "(block unfinished)"
    if row.target == FIGURE_LINE and n == len(runs):
        verdict = "n/a (a figure's line)"
    return {
        "row": name, "env": row.env, "algo": row.algo, "variant": row.run(0).variant, "block": block,
        "runs_done": f"{n}/{len(runs)}", "criterion": row.criterion, "successes": successes, "n": n,
        "fraction": successes / n if n else math.nan, "wilson_low": low, "wilson_high": high, "mean": mean,
        "mean_ci95": half, "per_seed": line.per_seed(), "target": row.target,
        "target_met": verdict,
        "exact_final_mean": _mean_of(done, "exact_cvar_final"),
        "exact_greedy_mean": _mean_of(done, "exact_cvar_greedy"),
        "exact_best_model_mean": _mean_of(done, "exact_cvar_best_model"),
        "blocks_used": " ".join(str(b) for b in blocks),
    }  # fmt: skip


def _exact_target_met(runs: pd.DataFrame, min_seed: float | None, min_mean: float | None) -> bool:
    """
    :param runs: A block's finished runs.
    :param min_seed: Lowest ``exact_cvar_final`` of any run (``None``: no such target).
    :param min_mean: Lowest mean ``exact_cvar_final`` (``None``: no such target).
    :return: Whether the exact target holds; a run without an exact value fails a target that needs one.
    """
    if min_seed is None and min_mean is None:
        return True
    if "exact_cvar_final" not in runs or runs.empty or runs["exact_cvar_final"].isna().any():
        return False
    values = runs["exact_cvar_final"]
    return (min_seed is None or bool(values.min() >= min_seed)) and (min_mean is None or bool(values.mean() >= min_mean))


def _mean_of(runs: pd.DataFrame, column: str) -> float:
    """:return: The mean of a column over the runs that have a value in it (NaN if none has, or no such column)."""
    if column not in runs or not runs[column].notna().any():
        return math.nan
    return float(np.nanmean(runs[column]))


def format_mean(mean: float, half: float) -> str:
    """
    :param mean: A block's mean (NaN: no finished run).
    :param half: The half-width of its 95% t-interval (NaN: one run).
    :return: ``"mean ± half"``, ``"mean"`` or ``""``, to two decimals.
    """
    if math.isfinite(half):
        return f"{mean:.2f} ± {half:.2f}"
    return f"{mean:.2f}" if math.isfinite(mean) else ""


def _exact_cell(r: Any) -> str:
    """:return: A table line's ``exact final / greedy / best model`` cell (``""`` without exact values)."""
    if not math.isfinite(r.exact_final_mean):
        return ""
    greedy = f"{r.exact_greedy_mean:.2f}" if math.isfinite(r.exact_greedy_mean) else "—"
    return f"{r.exact_final_mean:.2f} / {greedy} / {r.exact_best_model_mean:.2f}"


def latest_of(history: pd.DataFrame) -> pd.DataFrame:
    """
    :param history: :func:`summarise`'s table with ``every_block=True``.
    :return: Its headline table (each row's latest block), as :func:`summarise` without it gives it.
    """
    return history.drop_duplicates("row", keep="last").reset_index(drop=True)


def headline_markdown(table: pd.DataFrame) -> list[str]:
    """
    The headline table as Markdown lines (for ``results/evaluation.md`` and ``RESULTS.md``).

    :param table: :func:`summarise`'s table.
    """
    lines = [
        "Each row's latest fresh-seed block (`python -m benchmarks.evaluation.blocks`; protocol: `benchmarks/evaluation.md`).",
        "Value per seed: the mean of the last 10 updates' batch CVaR. *Seeds meeting it*: successes / runs with a",
        "95% Wilson interval; *mean*: ± the half-width of a 95% Student-t interval. *Exact*: the mean exact CVaR_α of",
        "the final policy (stochastic), of its greedy version (the most likely action in every state: what a deterministic",
        "deployment gets; — : a block collected before it was recorded) and of RL Zoo's `best_model.zip` (stochastic),",
        "`sb3_cvar.exact`, where the env has a solver. Every run of a block is listed; *blocks used* shows every block",
        "the row has had.",
        "",
        "| row | env | algorithm | variant | block | criterion | seeds meeting it | 95% interval | mean | per seed | "
        "exact final / greedy / best model | target | met | blocks used |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in table.itertuples():
        interval = f"{r.wilson_low:.2f}-{r.wilson_high:.2f}" if math.isfinite(r.wilson_low) else ""
        mean, exact = format_mean(r.mean, r.mean_ci95), _exact_cell(r)
        lines.append(
            f"| {r.row} | {r.env} | {r.algo} | {r.variant} | {r.block} ({r.runs_done} done) | {r.criterion} | "
            f"{r.successes}/{r.n} | {interval} | {mean} | {r.per_seed} | {exact} | {r.target} | {r.target_met} | "
            f"{r.blocks_used} |"
        )
    return lines


def history_markdown(history: pd.DataFrame) -> list[str]:
    """
    Every block of every row with a target, as Markdown lines (``results/evaluation.md``): the record of what each
    row's settings gave on its fresh seeds, the headline's earlier blocks included.

    :param history: :func:`summarise`'s table with ``every_block=True``.
    """
    lines = [
        "### Every block of every row with a target",
        "",
        "One line per block, in the order the blocks were started; *YAML row*: the hash of the row's YAML entry the",
        "block ran (`blocks.json`; equal hashes, equal settings). Each block is judged against the row's target as it",
        "stands now.",
        "",
        "| row | block | YAML row | seeds meeting it | mean | per seed | exact final / greedy / best model | met |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in history.itertuples():
        if r.target == FIGURE_LINE:
            continue
        lines.append(f"| {r.row} | {r.block} ({r.runs_done} done) | `{r.yaml_hash}` | {r.successes}/{r.n} | "
                     f"{format_mean(r.mean, r.mean_ci95)} | {r.per_seed} | {_exact_cell(r)} | {r.target_met} |")  # fmt: skip
    return lines
