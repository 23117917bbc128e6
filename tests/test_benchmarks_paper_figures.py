"""benchmarks.paper_figures: each paper figure's lines from the blocks, and the agreement computed, not typed."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from benchmarks import paper_figures
from benchmarks.evaluation_rows import ROWS
from benchmarks.paper_figures import FIGURES, PaperFigure, agreement, figure_table

DISCRETE = next(figure for figure in FIGURES if figure.name == "paper_discrete_maze_min_caps")
VEHICLE = next(figure for figure in FIGURES if figure.name == "paper_vehicle_min_caps")


def test_every_line_is_an_evaluation_row_at_its_minimum_cap() -> None:
    for figure in FIGURES:
        for row, _, min_cap in figure.lines:
            evaluation_row = ROWS[row]
            # the row's own minimum cap is its YAML's (min_cap None); the others run with -params min_cap:X
            assert evaluation_row.min_cap in (None, min_cap)
            variant = "default" if evaluation_row.min_cap is None else f"min_cap_{min_cap:g}"
            assert evaluation_row.run(1000).variant == variant


def _headline(means: dict[str, tuple[float, float]], unfinished: tuple[str, ...] = ()) -> pd.DataFrame:
    return pd.DataFrame([
        {"row": row, "env": ROWS[row].env, "block": 1000, "runs_done": "10/10", "criterion": "c", "successes": 5, "n": 10,
         "mean": mean, "mean_ci95": half, "per_seed": "", "target_met": "(block unfinished)" if row in unfinished else "no"}
        for row, (mean, half) in means.items()
    ])  # fmt: skip


def test_lowest_best_agrees_only_when_the_mean_falls_as_the_cap_rises() -> None:
    rows = [row for row, _, _ in DISCRETE.lines]  # caps -90, -40, -4
    falls = _headline(dict(zip(rows, [(-4.0, 0.1), (-10.0, 2.0), (-30.0, 5.0)], strict=True)))
    assert agreement(DISCRETE, figure_table(DISCRETE, falls)) == (
        "Agrees: the mean falls as the minimum cap rises (-4.00 at -90, -10.00 at -40, -30.00 at -4); "
        "the lowest and highest caps' 95% intervals are apart."
    )
    flat = _headline(dict(zip(rows, [(-4.0, 0.1), (-4.0, 0.1), (-30.0, 5.0)], strict=True)))
    assert agreement(DISCRETE, figure_table(DISCRETE, flat)).startswith("Differs: the mean does not fall")
    close = _headline(dict(zip(rows, [(-4.0, 10.0), (-10.0, 2.0), (-12.0, 5.0)], strict=True)))
    assert agreement(DISCRETE, figure_table(DISCRETE, close)).endswith("95% intervals overlap.")


def test_insensitive_agrees_only_when_every_interval_overlaps() -> None:
    rows = [row for row, _, _ in VEHICLE.lines]
    overlapping = _headline(dict(zip(rows, [(26.4, 0.1), (26.3, 0.2), (26.2, 0.15)], strict=True)))
    assert agreement(VEHICLE, figure_table(VEHICLE, overlapping)).startswith("Agrees: every pair of 95% intervals")
    apart = _headline(dict(zip(rows, [(26.4, 0.1), (26.3, 0.2), (20.0, 0.5)], strict=True)))
    assert agreement(VEHICLE, figure_table(VEHICLE, apart)).startswith("Differs: some 95% intervals")


def test_missing_or_unfinished_blocks_are_not_compared() -> None:
    rows = [row for row, _, _ in DISCRETE.lines]
    partial = _headline({rows[0]: (-4.0, 0.1), rows[1]: (-5.0, 0.1)}, unfinished=(rows[1],))
    assert agreement(DISCRETE, figure_table(DISCRETE, partial)) == (
        "Not comparable yet: C^M = -4 (VaR of the CVaR-optimal policy) has no block; "
        "C^M = -40 (CVaR of the expected-value policy)'s block is unfinished."
    )
    with pytest.raises(ValueError, match="claim must be one of"):
        agreement(PaperFigure("x", "x", (), "x", "best_guess"), partial)


def test_write_draws_each_line_from_its_latest_block(tmp_path: Path) -> None:
    rows = [row for row, _, _ in VEHICLE.lines]
    manifest = [{"row": row, "block": 1000} for row in rows]
    (tmp_path / "blocks.json").write_text(json.dumps({"blocks": manifest}))
    evaluation = pd.DataFrame([
        {"row": row, "block": 1000, "seed": seed, "status": "done", "last10_batch_cvar": 26.0 + 0.1 * seed,
         "success": True, "exact_cvar_final": float("nan"), "exact_cvar_best_model": float("nan")}
        for row in rows for seed in (1000, 1001)
    ])  # fmt: skip
    evaluation.to_csv(tmp_path / "evaluation.csv", index=False)
    curves = pd.DataFrame([
        {"row": row, "block": 1000, "seed": seed, "update": u, "env_steps": 1000 * (u + 1), "batch_cvar": 20.0 + u}
        for row in rows for seed in (1000, 1001) for u in range(3)
    ])  # fmt: skip
    curves.to_csv(tmp_path / "evaluation_curves.csv", index=False)
    text = paper_figures.write(tmp_path).read_text()
    assert (tmp_path / "paper_vehicle_min_caps.png").is_file()
    assert "| C^M = 27 (VaR of the CVaR-optimal policy) | vehicle_masked_min_cap_27 | 1000 (2/2 done) | 2/2" in text
    assert "Agrees: every pair of 95% intervals of the means overlaps" in text
    # the discrete maze's lines have no block here: listed, not drawn
    assert "| C^M = -40 (CVaR of the expected-value policy) | discrete_maze_masked_min_cap_-40 | (no block yet)" in text
    assert not (tmp_path / "paper_discrete_maze_min_caps.png").exists()
