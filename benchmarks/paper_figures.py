"""The paper's figures from fresh-seed blocks (issue 28): one panel per figure, the paper's lines, 95% bands over seeds.

Each figure is data (:data:`FIGURES`): the evaluation rows (``benchmarks.evaluation_rows``) that draw its lines, and
what the paper's panel shows, from its text (Mead et al. 2025, Section 6). ``python -m benchmarks.paper_figures`` (and
``python -m benchmarks.evaluate collect``) writes ``results/paper_figures.md`` and one PNG per figure from the
committed ``evaluation.csv`` / ``evaluation_curves.csv``: each line is its row's latest block, every seed of it. The
sentence on agreement is computed from the blocks, against the paper's stated finding, never typed in.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from benchmarks.evaluation_table import format_mean, summarise
from benchmarks.figures import _plot_band
from benchmarks.stats import ENV_ALPHA, exact_optimum

__all__ = ["FIGURES", "PaperFigure", "agreement", "figure_table", "main", "markdown", "plot_figure", "write"]

RESULTS_DIR = Path(__file__).resolve().parent / "results"
#: What the paper says of a figure's lines, as a test on the blocks' means.
CLAIMS = ("lowest_best", "insensitive")


@dataclass(frozen=True)
class PaperFigure:
    """
    One of the paper's panels.

    :param name: File stem of the PNG (``results/<name>.png``).
    :param title: The panel's title.
    :param lines: ``(evaluation row, label, minimum cap)`` per line, in the paper's order.
    :param paper: What the paper's panel shows, from its text.
    :param claim: The paper's finding as a test on the lines: ``"lowest_best"`` (the lower the minimum cap, the higher
        the mean) or ``"insensitive"`` (every pair of 95% intervals of the means overlaps).
    """

    name: str
    title: str
    lines: tuple[tuple[str, str, float], ...]
    paper: str
    claim: str


FIGURES: tuple[PaperFigure, ...] = (
    PaperFigure(
        "paper_discrete_maze_min_caps",
        "Discrete Guarded Maze, Return Capping (masked): minimum cap",
        (
            ("discrete_maze_masked", "C^M = -90 (conservative)", -90.0),
            ("discrete_maze_masked_min_cap_-40", "C^M = -40 (CVaR of the expected-value policy)", -40.0),
            ("discrete_maze_masked_min_cap_-4", "C^M = -4 (VaR of the CVaR-optimal policy)", -4.0),
        ),
        "the final policy is highly sensitive to the minimum cap, and the lowest cap is best: a high cap converges to "
        "the shorter risk-neutral route, a low one leaves the policy indifferent to path length while returns are "
        "above it, which lets it find the guard-avoiding route",
        "lowest_best",
    ),
    PaperFigure(
        "paper_vehicle_min_caps",
        "Autonomous Vehicle, Return Capping (masked): minimum cap",
        (
            ("vehicle_masked", "C^M = -256 (CVaR of the random policy)", -256.0),
            ("vehicle_masked_min_cap_6", "C^M = 6 (CVaR of the expected-value policy)", 6.0),
            ("vehicle_masked_min_cap_27", "C^M = 27 (VaR of the CVaR-optimal policy)", 27.0),
        ),
        "the minimum cap had minimal effect on training",
        "insensitive",
    ),
)


def figure_table(figure: PaperFigure, headline: pd.DataFrame) -> pd.DataFrame:
    """
    :param figure: The figure.
    :param headline: :func:`benchmarks.evaluation_table.summarise`'s table (each row's latest block).
    :return: One row per line of the figure that has a block (the headline's columns, with ``label`` and
        ``min_cap``), in the figure's order.
    """
    rows = []
    for row, label, min_cap in figure.lines:
        found = headline[headline["row"] == row]
        if not found.empty:
            rows.append({**found.iloc[0].to_dict(), "label": label, "min_cap": min_cap})
    return pd.DataFrame(rows)


def agreement(figure: PaperFigure, table: pd.DataFrame) -> str:
    """
    Whether the blocks agree with the paper's finding (:attr:`PaperFigure.claim`), in one sentence.

    :param figure: The figure.
    :param table: :func:`figure_table`'s rows.
    :return: ``"Not comparable yet: ..."``, ``"Agrees: ..."`` or ``"Differs: ..."``.
    """
    if figure.claim not in CLAIMS:
        raise ValueError(f"claim must be one of {CLAIMS}, got {figure.claim!r}")
    missing = [label for row, label, _ in figure.lines if table.empty or row not in set(table["row"])]
    unfinished = [] if table.empty else [r.label for r in table.itertuples() if r.target_met == "(block unfinished)"]
    if missing or unfinished:
        return "Not comparable yet: " + "; ".join(
            [*(f"{label} has no block" for label in missing), *(f"{label}'s block is unfinished" for label in unfinished)]
        ) + "."
    means = {r.min_cap: (r.mean, r.mean_ci95) for r in table.itertuples()}
    listed = ", ".join(f"{mean:.2f} at {cap:g}" for cap, (mean, _) in sorted(means.items()))
    if figure.claim == "lowest_best":
        ordered = [mean for _, (mean, _) in sorted(means.items())]
        decreasing = all(a > b for a, b in itertools.pairwise(ordered))
        verdict = "Agrees" if decreasing else "Differs"
        how = "the mean falls as the minimum cap rises" if decreasing else "the mean does not fall as the minimum cap rises"
        (low_mean, low_half), (high_mean, high_half) = means[min(means)], means[max(means)]
        apart = math.isfinite(low_half + high_half) and low_mean - low_half > high_mean + high_half
        strength = f"the lowest and highest caps' 95% intervals {'are apart' if apart else 'overlap'}"
        return f"{verdict}: {how} ({listed}); {strength}."
    intervals = [(mean - half, mean + half) for mean, half in means.values() if math.isfinite(half)]
    pairs = [(a, b) for i, a in enumerate(intervals) for b in intervals[i + 1 :]]
    overlap = len(intervals) == len(means) and all(a[0] <= b[1] and b[0] <= a[1] for a, b in pairs)
    verdict = "Agrees" if overlap else "Differs"
    how = "every pair of 95% intervals of the means overlaps" if overlap else "some 95% intervals of the means do not overlap"
    return f"{verdict}: {how} ({listed})."


def plot_figure(figure: PaperFigure, table: pd.DataFrame, curves: pd.DataFrame, out_dir: Path) -> Path | None:
    """
    The figure's panel: batch CVaR against env steps, mean and 95% band over each line's block.

    :param figure: The figure.
    :param table: :func:`figure_table`'s rows.
    :param curves: ``evaluation_curves.csv`` (``row, block, seed, update, env_steps, batch_cvar``).
    :param out_dir: Folder of the PNG.
    :return: The PNG written (``None`` when no line has a curve yet).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    drawn = False
    for r in table.itertuples():
        line = curves[(curves["row"] == r.row) & (curves["block"] == r.block)]
        if not line.empty:
            _plot_band(ax, line, f"{r.label}, block {r.block}")
            drawn = True
    if not drawn:
        plt.close(fig)
        return None
    alpha = ENV_ALPHA.get(str(table.iloc[0]["env"]), math.nan)
    optimum = exact_optimum(str(table.iloc[0]["env"]), alpha) if math.isfinite(alpha) else math.nan
    if math.isfinite(optimum):
        ax.axhline(optimum, color="k", linestyle="--", linewidth=1, label=f"exact optimum {optimum:.3g}")
    ax.set_xlabel("env steps")
    ax.set_ylabel(f"CVaR$_{{{alpha:g}}}$ of the update's episodes")
    ax.set_title(f"{figure.title}\n(mean ± 95% CI over the block's seeds)", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = out_dir / f"{figure.name}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def markdown(figure: PaperFigure, table: pd.DataFrame, image: Path | None) -> list[str]:
    """
    :param figure: The figure.
    :param table: :func:`figure_table`'s rows.
    :param image: Its PNG (``None``: not drawn yet).
    :return: The figure's section: the panel, one table row per line, the paper's finding and the agreement.
    """
    lines = [f"### {figure.title}", ""]
    if image is not None:
        lines += [f"![{figure.name}](results/{image.name})", ""]
    lines += ["| line | row | block | seeds meeting the row's criterion | mean (last 10 updates) | per seed |",
              "|---|---|---|---|---|---|"]  # fmt: skip
    for row, label, _ in figure.lines:
        found = table[table["row"] == row] if not table.empty else table
        if found.empty:
            lines.append(f"| {label} | {row} | (no block yet) | | | |")
            continue
        r = next(found.itertuples())
        mean = format_mean(r.mean, r.mean_ci95)
        lines.append(f"| {label} | {row} | {r.block} ({r.runs_done} done) | {r.successes}/{r.n} ({r.criterion}) | "
                     f"{mean} | {r.per_seed} |")  # fmt: skip
    lines += ["", f"The paper: {figure.paper}.", "", agreement(figure, table), ""]
    return lines


def write(results_dir: Path | None = None, headline: pd.DataFrame | None = None) -> Path:
    """
    Write ``paper_figures.md`` and the figures' PNGs from the committed evaluation results.

    :param results_dir: Folder of ``evaluation.csv``, ``evaluation_curves.csv`` and ``blocks.json``.
    :param headline: :func:`summarise`'s table, if already computed.
    :return: The Markdown file.
    """
    results_dir = RESULTS_DIR if results_dir is None else results_dir
    evaluation_csv, curves_csv = results_dir / "evaluation.csv", results_dir / "evaluation_curves.csv"
    if headline is None:
        blocks = results_dir / "blocks.json"
        manifest = json.loads(blocks.read_text())["blocks"] if blocks.is_file() else []
        evaluation = pd.read_csv(evaluation_csv) if evaluation_csv.is_file() else pd.DataFrame()
        headline = summarise(evaluation, manifest) if not evaluation.empty else pd.DataFrame(columns=["row"])
    curves = pd.read_csv(curves_csv) if curves_csv.is_file() else pd.DataFrame(columns=["row", "block"])
    lines = ["# The paper's figures from fresh-seed blocks", "", "<!-- Generated by `python -m benchmarks.paper_figures`. -->",
             "", "Each line is its evaluation row's latest fresh-seed block, every seed of it (`benchmarks/evaluation.md`).",
             "The paper's findings are from its text (Section 6); the sentence after each is computed from the blocks.",
             ""]  # fmt: skip
    for figure in FIGURES:
        table = figure_table(figure, headline)
        image = plot_figure(figure, table, curves, results_dir) if not table.empty else None
        lines += markdown(figure, table, image)
    path = results_dir / "paper_figures.md"
    path.write_text("\n".join(lines))
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m benchmarks.paper_figures [--results-dir DIR]``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results-dir", type=Path, default=RESULTS_DIR)
    args = parser.parse_args(argv)
    print(write(args.results_dir))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
