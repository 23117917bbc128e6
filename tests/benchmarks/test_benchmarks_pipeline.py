"""One results pipeline: blocks and selection runs go through the same statistics over seeds and the same figure code,
the blocks are RESULTS.md's results, and every section built from selection runs says so."""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from benchmarks import paths
from benchmarks.analysis import figures
from benchmarks.analysis.report import SELECTION_HEADING, SELECTION_NOTE, write_results_md
from benchmarks.analysis.stats import wilson_interval
from benchmarks.analysis.summary import aggregate, over_seeds
from benchmarks.evaluation import paper_figures
from benchmarks.evaluation.paper_figure_data import FIGURES
from benchmarks.evaluation.rows import ROWS
from benchmarks.evaluation.table import summarise

ROW = "discrete_maze_masked"
VALUES = [-4.0, -4.3, -39.0, -4.1]


def _block_runs(values: list[float]) -> pd.DataFrame:
    """``evaluation.csv``'s lines of one finished block of :data:`ROW`."""
    threshold = ROWS[ROW].threshold
    return pd.DataFrame([{"row": ROW, "block": 1000, "seed": 1000 + i, "status": "done", "last10_batch_cvar": v,
                          "success": v >= threshold, "exact_cvar_final": np.nan, "exact_cvar_best_model": np.nan}
                         for i, v in enumerate(values)])  # fmt: skip


def _grid_runs(values: list[float]) -> pd.DataFrame:
    """``summary.csv``'s lines of the same row's selection runs (the grid's columns)."""
    row = ROWS[ROW]
    return pd.DataFrame([{"env": row.env, "algo": row.algo, "variant": "default", "min_cap": -90.0, "alpha": 0.2,
                          "seed": i, "env_steps": 100000, "final_batch_cvar": v, "last10_batch_cvar": v,
                          "final_eval_cvar": np.nan, "optimum": -4.0, "reached_optimum": v >= row.threshold,
                          "steps_to_90pct": np.nan, "steps_per_s": 100.0, "steps_per_cpu_s": 100.0}
                         for i, v in enumerate(values)])  # fmt: skip


def test_a_line_has_the_same_statistics_from_either_source() -> None:
    headline = summarise(_block_runs(VALUES), [{"row": ROW, "block": 1000}]).iloc[0]
    grid = aggregate(_grid_runs(VALUES)).iloc[0]
    # Independent of the code under test: the textbook t-interval and the row's criterion counted by hand.
    mean = float(np.mean(VALUES))
    half = float(stats.t.ppf(0.975, len(VALUES) - 1) * np.std(VALUES, ddof=1) / math.sqrt(len(VALUES)))
    hits = sum(v >= ROWS[ROW].threshold for v in VALUES)
    assert headline["mean"] == pytest.approx(mean) and headline["mean_ci95"] == pytest.approx(half)
    assert (grid["last10_batch_cvar_mean"], grid["last10_batch_cvar_ci95"]) == (headline["mean"], headline["mean_ci95"])
    assert headline["successes"] == hits and grid["seeds_reaching_optimum"] == f"{hits}/{len(VALUES)}"
    assert (headline["wilson_low"], headline["wilson_high"]) == wilson_interval(hits, len(VALUES))
    assert headline["per_seed"] == "-4.00 -4.30 -39.00 -4.10"


def test_over_seeds_counts_only_the_runs_it_can_judge() -> None:
    runs = pd.DataFrame({"seed": [3, 1, 2], "value": [1.0, np.nan, 3.0], "ok": [True, np.nan, False]})
    line = over_seeds(runs, "value", success="ok")
    assert (line.n, line.successes, line.judged, line.seeds) == (3, 1, 2, (3, 1, 2))
    assert line.wilson == wilson_interval(1, 2)
    assert line.mean == 2.0 and line.ci95 == pytest.approx(stats.t.ppf(0.975, 1) * math.sqrt(2) / math.sqrt(2))
    assert line.per_seed(digits=1) == "1.0 nan 3.0" and line.per_seed(with_seeds=True) == "3: 1.00, 1: nan, 2: 3.00"
    assert over_seeds(runs, "value").judged == 0 and math.isnan(over_seeds(runs, "value").wilson[0])


def test_both_sources_draw_their_curves_through_plot_bands(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    drawn: list[tuple[str, list[str], pd.DataFrame]] = []

    def record(bands: list, env: str, title: str, path: Path, legend_fontsize: float = 8) -> Path:
        drawn.append((env, [label for label, _ in bands], pd.concat([curve for _, curve in bands])))
        return path

    monkeypatch.setattr(figures, "plot_bands", record)
    monkeypatch.setattr(paper_figures, "plot_bands", record)
    row = ROWS[ROW]
    curve = pd.DataFrame([{"seed": s, "update": u, "env_steps": 1000 * (u + 1), "batch_cvar": -10.0 + u + s}
                          for s in (0, 1) for u in range(3)])  # fmt: skip
    grid = curve.assign(env=row.env, algo=row.algo, variant="default", min_cap=-90.0)
    figures.plot_env(row.env, grid, tmp_path)
    figure = next(figure for figure in FIGURES if any(line.row == ROW for line in figure.lines))
    headline = summarise(_block_runs(VALUES), [{"row": ROW, "block": 1000}])
    table = paper_figures.figure_table(figure, headline)
    paper_figures.plot_figure(figure, table, curve.assign(row=ROW, block=1000), tmp_path)
    (grid_env, _, grid_band), *_, (block_env, block_labels, block_band) = drawn
    assert grid_env == block_env == row.env and block_labels == [f"{table.iloc[0]['label']}, block 1000"]
    columns = ["seed", "env_steps", "batch_cvar"]
    pd.testing.assert_frame_equal(grid_band[columns].reset_index(drop=True), block_band[columns].reset_index(drop=True))


def test_plot_bands_draws_a_panel(tmp_path: Path) -> None:
    curve = pd.DataFrame({"seed": [0, 0, 1, 1], "env_steps": [1, 2, 1, 2], "batch_cvar": [-5.0, -4.0, -6.0, -4.5]})
    path = figures.plot_bands([("a line", curve)], "CappedGuardedMaze-v0", "title", tmp_path / "panel.png")
    assert path.is_file() and path.read_bytes().startswith(b"\x89PNG")


def _sections(text: str) -> list[tuple[str, list[str]]]:
    """``(heading, lines up to the next level-2 heading)`` of every level-2 section."""
    parts = re.split(r"^(## .*)$", text, flags=re.MULTILINE)
    return [(heading, body.splitlines()) for heading, body in zip(parts[1::2], parts[2::2], strict=True)]


#: RESULTS.md's two sections that are results: both from the fresh-seed blocks, first.
BLOCK_SECTIONS = ["## Headline: fresh-seed evaluation blocks", "## The paper's figures from fresh-seed blocks"]


def _check_labelled(text: str) -> None:
    sections = _sections(text)
    assert [heading for heading, _ in sections[:2]] == BLOCK_SECTIONS
    for heading, body in sections[2:]:
        assert heading.startswith(SELECTION_HEADING), f"{heading!r} is built from selection runs and must say so"
        first = next(line for line in body if line.strip())
        assert first == SELECTION_NOTE or first.startswith("The runs below (seeds 0-5"), heading


def test_every_results_md_section_built_from_selection_runs_says_so(tmp_path: Path) -> None:
    _check_labelled(paths.RESULTS_MD.read_text())  # the committed page
    # And a page written now from the committed results, with every included file present.
    shutil.copytree(paths.RESULTS_DIR, tmp_path / "results")
    shutil.copy(paths.RESULTS_MD.parent / "study_findings.md", tmp_path / "study_findings.md")
    summary = pd.read_csv(paths.RESULTS_DIR / "summary.csv")
    figure = [paths.RESULTS_DIR / "CappedBetting-v0_algorithms.png"]
    write_results_md(summary, aggregate(summary), figure, [], tmp_path / "RESULTS.md")
    text = (tmp_path / "RESULTS.md").read_text()
    _check_labelled(text)
    assert {heading for heading, _ in _sections(text)} == {heading for heading, _ in _sections(paths.RESULTS_MD.read_text())}


def test_the_headline_is_the_blocks_and_the_selection_tables_hold_no_block_seed() -> None:
    text = paths.RESULTS_MD.read_text()
    headline = dict(_sections(text))[BLOCK_SECTIONS[0]]
    evaluation_md = (paths.RESULTS_DIR / "evaluation.md").read_text().splitlines()
    table = [line for line in evaluation_md if line.startswith("|")]
    assert table and table == [line for line in headline if line.startswith("|")]
    assert (pd.read_csv(paths.RESULTS_DIR / "evaluation.csv")["seed"] >= 1000).all()
    for name in ("summary.csv", "study.csv", "screens.csv", "anchor.csv"):  # the selection sections' per-run rows
        assert (pd.read_csv(paths.RESULTS_DIR / name)["seed"] < 1000).all(), name
