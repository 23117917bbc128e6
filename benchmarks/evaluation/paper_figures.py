"""The paper's figures from fresh-seed blocks (issue 28): one panel per figure, the paper's lines, 95% bands over
seeds.

Each figure is data (:data:`FIGURES`): the evaluation rows (``benchmarks.evaluation.rows``) that draw its lines, and
what the paper's panel shows, from its text (Mead et al. 2025, Section 6). :func:`write` (``python -m
benchmarks.evaluation.blocks figures``, and ``... collect``) writes ``results/paper_figures.md`` and one PNG per
figure from the committed ``evaluation.csv`` / ``evaluation_curves.csv``: each line is its row's latest block, every
seed of it. The sentence on agreement is computed from the blocks, against the paper's stated finding, never typed
in.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import pandas as pd

from benchmarks.analysis.figures import plot_bands
from benchmarks.analysis.stats import steps_to_threshold, t_interval
from benchmarks.evaluation.paper_figure_data import FIGURES, Line, PaperFigure
from benchmarks.evaluation.rows import ROWS
from benchmarks.evaluation.table import format_mean, summarise
from benchmarks.paths import RESULTS_DIR

__all__ = ["FIGURES", "Line", "PaperFigure", "agreement", "figure_table", "markdown", "plot_figure", "write"]


def figure_table(figure: PaperFigure, headline: pd.DataFrame, evaluation: pd.DataFrame | None = None) -> pd.DataFrame:
    """
    :param figure: The figure.
    :param headline: :func:`benchmarks.evaluation.table.summarise`'s table (each row's latest block).
    :param evaluation: ``evaluation.csv``'s runs, for a figure that leaves seeds out (``exclude_below``): its lines'
        mean and interval are then over the seeds kept, and ``excluded`` lists the others.
    :return: One row per line of the figure that has a block (the headline's columns, with ``label``, ``min_cap``,
        ``paper`` and ``excluded``), in the figure's order.
    """
    rows = []
    for line in figure.lines:
        found = headline[headline["row"] == line.row]
        if found.empty:
            continue
        record = {**found.iloc[0].to_dict(), "label": line.label, "min_cap": line.min_cap, "paper": line.paper,
                  "excluded": ""}  # fmt: skip
        if figure.exclude_below is not None and evaluation is not None and not evaluation.empty:
            runs = evaluation[(evaluation["row"] == line.row) & (evaluation["block"] == record["block"])]
            runs = runs[runs["status"] == "done"]
            kept = runs["last10_batch_cvar"] >= figure.exclude_below
            record["mean"], record["mean_ci95"] = t_interval(runs.loc[kept, "last10_batch_cvar"].to_numpy())
            record["excluded"] = " ".join(str(int(seed)) for seed in runs.loc[~kept, "seed"])
        rows.append(record)
    return pd.DataFrame(rows)


def _line_curves(table_row: object, curves: pd.DataFrame) -> pd.DataFrame:
    """A line's curves from its block (its row's ``x_offset`` added to the env steps, its ``excluded`` seeds left out)."""
    line = curves[(curves["row"] == table_row.row) & (curves["block"] == table_row.block)]  # type: ignore[attr-defined]
    if table_row.excluded:  # type: ignore[attr-defined]
        line = line[~line["seed"].isin([int(seed) for seed in table_row.excluded.split()])]  # type: ignore[attr-defined]
    return line.assign(env_steps=line["env_steps"] + ROWS[table_row.row].x_offset)  # type: ignore[attr-defined]


def _steps_to_criterion(table_row: object, curves: pd.DataFrame) -> float:
    """Env steps at which a line's mean curve over seeds reaches its row's criterion (NaN: never)."""
    line = _line_curves(table_row, curves)
    mean = line.groupby("env_steps")["batch_cvar"].mean().sort_index()
    return steps_to_threshold(mean.index.to_numpy(), mean.to_numpy(), ROWS[table_row.row].threshold)  # type: ignore[attr-defined]


def agreement(figure: PaperFigure, table: pd.DataFrame, curves: pd.DataFrame | None = None) -> str:
    """
    Whether the blocks agree with the paper's finding (:attr:`PaperFigure.claim`), in one sentence.

    :param figure: The figure.
    :param table: :func:`figure_table`'s rows.
    :param curves: ``evaluation_curves.csv`` (needed by ``first_faster``).
    :return: ``"Not comparable yet: ..."``, ``"Agrees: ..."`` or ``"Differs: ..."``.
    """
    about = [line for line in figure.lines if not figure.claim_rows or line.row in figure.claim_rows]
    missing = [line.label for line in about if table.empty or line.row not in set(table["row"])]
    unfinished = [] if table.empty else [
        r.label for r in table.itertuples() if r.row in {line.row for line in about} and r.target_met == "(block unfinished)"
    ]  # fmt: skip
    if missing or unfinished:
        return (
            "Not comparable yet: "
            + "; ".join(
                [*(f"{label} has no block" for label in missing), *(f"{label}'s block is unfinished" for label in unfinished)]
            )
            + "."
        )
    order = {line.row: i for i, line in enumerate(about)}
    chosen = table[table["row"].isin(order)].sort_values("row", key=lambda rows: rows.map(order)).reset_index(drop=True)
    if figure.claim in ("lowest_best", "highest_best", "lowest_worst"):
        return _cap_claim(figure.claim, chosen)
    if figure.claim == "insensitive":
        return _insensitive(chosen)
    first, others = chosen.iloc[0], chosen.iloc[1:]
    if figure.claim == "first_best":
        best_other = others.sort_values("mean").iloc[-1]
        verdict = "Agrees" if first["mean"] > others["mean"].max() else "Differs"
        listed = ", ".join(f"{r.label} {r.mean:.2f}" for r in chosen.itertuples())
        apart = first["mean"] - first["mean_ci95"] > best_other["mean"] + best_other["mean_ci95"]
        how = "is above every other line's" if verdict == "Agrees" else "is not above every other line's"
        return (f"{verdict}: {first['label']}'s mean {how} ({listed}); its 95% interval and the next line's "
                f"{'are apart' if apart else 'overlap'}.")  # fmt: skip
    frame = pd.DataFrame(columns=["row", "block", "seed", "env_steps", "batch_cvar"]) if curves is None else curves
    steps = {r.label: _steps_to_criterion(r, frame) for r in chosen.itertuples()}
    first_steps = steps[first["label"]]
    faster = math.isfinite(first_steps) and all(not math.isfinite(s) or first_steps < s for s in list(steps.values())[1:])
    listed = ", ".join(f"{label} {f'{s:.3g}' if math.isfinite(s) else 'never'}" for label, s in steps.items())
    return (f"{'Agrees' if faster else 'Differs'}: {first['label']}'s mean curve reaches the criterion "
            f"{'first' if faster else 'no sooner than every other line'} (env steps: {listed}).")  # fmt: skip


def _cap_claim(claim: str, chosen: pd.DataFrame) -> str:
    means = {r.min_cap: (r.mean, r.mean_ci95) for r in chosen.itertuples()}
    listed = ", ".join(f"{mean:.2f} at {cap:g}" for cap, (mean, _) in sorted(means.items()))
    (low_mean, low_half), (high_mean, high_half) = means[min(means)], means[max(means)]
    if claim == "lowest_best":
        ordered = [mean for _, (mean, _) in sorted(means.items())]
        holds = all(a > b for a, b in itertools.pairwise(ordered))
        how = "the mean falls as the minimum cap rises" if holds else "the mean does not fall as the minimum cap rises"
        apart = math.isfinite(low_half + high_half) and low_mean - low_half > high_mean + high_half
    elif claim == "highest_best":
        holds = all(high_mean > mean for cap, (mean, _) in means.items() if cap != max(means))
        how = f"the highest cap's mean is {'the' if holds else 'not the'} highest"
        apart = math.isfinite(low_half + high_half) and high_mean - high_half > low_mean + low_half
    else:
        holds = all(low_mean < mean for cap, (mean, _) in means.items() if cap != min(means))
        how = f"the lowest cap's mean is {'the' if holds else 'not the'} lowest"
        apart = math.isfinite(low_half + high_half) and low_mean + low_half < high_mean - high_half
    strength = f"the lowest and highest caps' 95% intervals {'are apart' if apart else 'overlap'}"
    return f"{'Agrees' if holds else 'Differs'}: {how} ({listed}); {strength}."


def _insensitive(chosen: pd.DataFrame) -> str:
    values = [(r.label, r.mean, r.mean_ci95) for r in chosen.itertuples()]
    intervals = [(mean - half, mean + half) for _, mean, half in values if math.isfinite(half)]
    pairs = [(a, b) for i, a in enumerate(intervals) for b in intervals[i + 1 :]]
    overlap = len(intervals) == len(values) and all(a[0] <= b[1] and b[0] <= a[1] for a, b in pairs)
    listed = ", ".join(f"{label} {mean:.2f}" for label, mean, _ in values)
    how = "every pair of 95% intervals of the means overlaps" if overlap else "some 95% intervals of the means do not overlap"
    return f"{'Agrees' if overlap else 'Differs'}: {how} ({listed})."


def plot_figure(figure: PaperFigure, table: pd.DataFrame, curves: pd.DataFrame, out_dir: Path) -> Path | None:
    """
    The figure's panel (:func:`benchmarks.analysis.figures.plot_bands`): batch CVaR against env steps, mean and 95%
    band over each line's block.

    :param figure: The figure.
    :param table: :func:`figure_table`'s rows.
    :param curves: ``evaluation_curves.csv`` (``row, block, seed, update, env_steps, batch_cvar``).
    :param out_dir: Folder of the PNG.
    :return: The PNG written (``None`` when no line has a curve yet).
    """
    bands = [(f"{r.label}, block {r.block}", _line_curves(r, curves)) for r in table.itertuples()]
    bands = [(label, line) for label, line in bands if not line.empty]
    if not bands:
        return None
    title = f"{figure.title}\n(mean ± 95% CI over the block's seeds)"
    return plot_bands(bands, str(table.iloc[0]["env"]), title, out_dir / f"{figure.name}.png", legend_fontsize=7)


def markdown(figure: PaperFigure, table: pd.DataFrame, image: Path | None, curves: pd.DataFrame | None = None) -> list[str]:
    """
    :param figure: The figure.
    :param table: :func:`figure_table`'s rows.
    :param image: Its PNG (``None``: not drawn yet).
    :param curves: ``evaluation_curves.csv`` (for a claim on speed).
    :return: The figure's section: the panel, one table row per line, the paper's finding and the agreement.
    """
    lines = [f"### {figure.title}", ""]
    if image is not None:
        lines += [f"![{figure.name}](results/{image.name})", ""]
    excluding = figure.exclude_below is not None
    extra = f" | left out (last 10 < {figure.exclude_below:g})" if excluding else ""
    lines += [f"| line | row | block | seeds meeting the row's criterion | mean (last 10 updates) | per seed | paper{extra} |",
              "|---|---|---|---|---|---|---|" + ("---|" if excluding else "")]  # fmt: skip
    for line in figure.lines:
        found = table[table["row"] == line.row] if not table.empty else table
        paper = "" if line.paper is None else f"{line.paper:g}"
        if found.empty:
            lines.append(f"| {line.label} | {line.row} | (no block yet) | | | | {paper} |" + (" |" if excluding else ""))
            continue
        r = next(found.itertuples())
        mean = format_mean(r.mean, r.mean_ci95)
        cells = f"| {line.label} | {line.row} | {r.block} ({r.runs_done} done) | {r.successes}/{r.n} ({r.criterion}) | "
        lines.append(cells + f"{mean} | {r.per_seed} | {paper} |" + (f" {r.excluded} |" if excluding else ""))
    offsets = [f"{line.label}: +{ROWS[line.row].x_offset:g} steps" for line in figure.lines if ROWS[line.row].x_offset]
    if offsets:
        lines += ["", "Shifted on the x axis by the steps of the run it starts from: " + "; ".join(offsets) + "."]
    lines += ["", f"The paper: {figure.paper}.", "", agreement(figure, table, curves), ""]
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
    evaluation = pd.read_csv(evaluation_csv) if evaluation_csv.is_file() else pd.DataFrame()
    if headline is None:
        blocks = results_dir / "blocks.json"
        manifest = json.loads(blocks.read_text())["blocks"] if blocks.is_file() else []
        headline = summarise(evaluation, manifest) if not evaluation.empty else pd.DataFrame(columns=["row"])
    curves = pd.read_csv(curves_csv) if curves_csv.is_file() else pd.DataFrame(columns=["row", "block"])
    generated = "<!-- Generated by `python -m benchmarks.evaluation.blocks figures`. -->"
    lines = ["# The paper's figures from fresh-seed blocks", "", generated,
             "", "Each line is its evaluation row's latest fresh-seed block, every seed of it (`benchmarks/evaluation.md`).",
             "The paper's findings are from its text (Section 6); the sentence after each is computed from the blocks.",
             ""]  # fmt: skip
    for figure in FIGURES:
        table = figure_table(figure, headline, evaluation)
        image = plot_figure(figure, table, curves, results_dir) if not table.empty else None
        lines += markdown(figure, table, image, curves)
    path = results_dir / "paper_figures.md"
    path.write_text("\n".join(lines))
    return path
