"""benchmarks.evaluation.paper_figures: each paper figure's lines from the blocks, and the agreement computed, not typed."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from benchmarks.evaluation import paper_figures
from benchmarks.evaluation.paper_figures import FIGURES, PaperFigure, agreement, figure_table
from benchmarks.evaluation.rows import ROWS

DISCRETE = next(figure for figure in FIGURES if figure.name == "paper_discrete_maze_min_caps")
VEHICLE = next(figure for figure in FIGURES if figure.name == "paper_vehicle_min_caps")


def test_every_line_is_an_evaluation_row_at_its_minimum_cap() -> None:
    for figure in FIGURES:
        for line in figure.lines:
            evaluation_row = ROWS[line.row]
            if line.min_cap is None:
                continue
            # the row's own minimum cap is its YAML's (min_cap None); the others run with -params min_cap:X
            assert evaluation_row.min_cap in (None, line.min_cap)
            kwargs = "".join(f"_{key}_{value}" for key, value in evaluation_row.env_kwargs)
            variant = "default" if evaluation_row.min_cap is None else f"min_cap_{line.min_cap:g}"
            assert evaluation_row.run(1000).variant in (variant, variant + kwargs, kwargs[1:])


def test_every_paper_figure_has_its_panel() -> None:
    # Ten result figures (five envs x baselines and minimum caps), the vehicle's appendix figure and the continuous
    # maze's baselines at the paper's own, unmasked setting.
    names = {figure.name for figure in FIGURES}
    for env in ("betting", "vehicle", "maze", "discrete_maze", "lunar_lander"):
        assert {f"paper_{env}_baselines", f"paper_{env}_min_caps"} <= names
    assert {"paper_vehicle_appendix", "paper_maze_unmasked"} <= names and len(FIGURES) == 12
    lander = next(figure for figure in FIGURES if figure.name == "paper_lunar_lander_baselines")
    assert [line.row for line in lander.lines] == ["lunar_lander", "lunar_lander_offset", "lunar_lander_cvar_ppo",
                                                   "lunar_lander_mix", "lunar_lander_ppo"]  # fmt: skip
    # the paper's values read from its figures, for its baseline lines only
    assert [line.paper for line in lander.lines] == [265.0, None, 140.0, None, 200.0]


def _headline(means: dict[str, tuple[float, float]], unfinished: tuple[str, ...] = ()) -> pd.DataFrame:
    return pd.DataFrame([
        {"row": row, "env": ROWS[row].env, "block": 1000, "runs_done": "10/10", "criterion": "c", "successes": 5, "n": 10,
         "mean": mean, "mean_ci95": half, "per_seed": "", "target_met": "(block unfinished)" if row in unfinished else "no"}
        for row, (mean, half) in means.items()
    ])  # fmt: skip


def test_lowest_best_agrees_only_when_the_mean_falls_as_the_cap_rises() -> None:
    rows = [line.row for line in DISCRETE.lines]  # caps -90, -40, -4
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
    rows = [line.row for line in VEHICLE.lines]
    overlapping = _headline(dict(zip(rows, [(26.4, 0.1), (26.3, 0.2), (26.2, 0.15)], strict=True)))
    assert agreement(VEHICLE, figure_table(VEHICLE, overlapping)).startswith("Agrees: every pair of 95% intervals")
    apart = _headline(dict(zip(rows, [(26.4, 0.1), (26.3, 0.2), (20.0, 0.5)], strict=True)))
    assert agreement(VEHICLE, figure_table(VEHICLE, apart)).startswith("Differs: some 95% intervals")


def test_missing_or_unfinished_blocks_are_not_compared() -> None:
    rows = [line.row for line in DISCRETE.lines]
    partial = _headline({rows[0]: (-4.0, 0.1), rows[1]: (-5.0, 0.1)}, unfinished=(rows[1],))
    assert agreement(DISCRETE, figure_table(DISCRETE, partial)) == (
        "Not comparable yet: C^M = -4 (VaR of the CVaR-optimal policy) has no block; "
        "C^M = -40 (CVaR of the expected-value policy)'s block is unfinished."
    )
    with pytest.raises(ValueError, match="claim must be one of"):
        PaperFigure("x", "x", (), "x", "best_guess")


def test_write_draws_each_line_from_its_latest_block(tmp_path: Path) -> None:
    rows = [line.row for line in VEHICLE.lines]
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


def _figure(name: str) -> PaperFigure:
    return next(figure for figure in FIGURES if figure.name == name)


def test_first_best_and_the_cap_claims_read_the_means() -> None:
    betting = _figure("paper_betting_baselines")
    rows = [line.row for line in betting.lines]  # Return Capping, CVaR-PPO, CVaR-PG, PPO
    best = _headline(dict(zip(rows, [(4.5, 0.5), (1.1, 1.0), (0.3, 1.0), (-16.0, 0.0)], strict=True)))
    assert agreement(betting, figure_table(betting, best)) == (
        "Agrees: Return Capping (C^M = 0)'s mean is above every other line's (Return Capping (C^M = 0) 4.50, CVaR-PPO "
        "1.10, CVaR-PG 0.30, Expected value (PPO) -16.00); its 95% interval and the next line's are apart."
    )
    beaten = _headline(dict(zip(rows, [(1.0, 0.5), (1.1, 1.0), (0.3, 1.0), (-16.0, 0.0)], strict=True)))
    assert agreement(betting, figure_table(betting, beaten)).startswith("Differs: Return Capping (C^M = 0)'s mean is not")
    caps = _figure("paper_betting_min_caps")  # caps 0, -16, 16: the paper finds 16 best
    rows = [line.row for line in caps.lines]
    highest = _headline(dict(zip(rows, [(4.5, 0.5), (3.0, 0.5), (5.5, 0.4)], strict=True)))
    assert agreement(caps, figure_table(caps, highest)).startswith(
        "Agrees: the highest cap's mean is the highest (3.00 at -16, 4.50 at 0, 5.50 at 16)"
    )
    middle = _headline(dict(zip(rows, [(4.5, 0.5), (3.0, 0.5), (4.0, 0.4)], strict=True)))
    assert agreement(caps, figure_table(caps, middle)).startswith("Differs: the highest cap's mean is not the highest")
    lander = _figure("paper_lunar_lander_min_caps")  # -128, 200, 270: the paper finds -128 worst
    rows = [line.row for line in lander.lines]
    worst = _headline(dict(zip(rows, [(50.0, 80.0), (232.0, 20.0), (240.0, 10.0)], strict=True)))
    assert agreement(lander, figure_table(lander, worst)).startswith("Agrees: the lowest cap's mean is the lowest")


def test_first_faster_compares_when_each_mean_curve_reaches_the_criterion() -> None:
    figure = _figure("paper_discrete_maze_baselines")  # the claim is about Return Capping and CVaR-PPO only
    rows = ["discrete_maze_masked", "discrete_maze_masked_cvar_ppo"]
    table = figure_table(figure, _headline({row: (-4.0, 0.1) for row in rows}))

    def curves(reach: dict[str, int]) -> pd.DataFrame:
        return pd.DataFrame([
            {"row": row, "block": 1000, "seed": seed, "env_steps": 1000 * u, "batch_cvar": -4.0 if u >= reach[row] else -40.0}
            for row in rows for seed in (1000, 1001) for u in range(1, 21)
        ])  # fmt: skip

    assert agreement(figure, table, curves({rows[0]: 5, rows[1]: 10})) == (
        "Agrees: Return Capping, masked (C^M = -90)'s mean curve reaches the criterion first (env steps: Return "
        "Capping, masked (C^M = -90) 7e+03, CVaR-PPO, masked 1.2e+04)."  # 3 updates' trailing mean
    )
    assert agreement(figure, table, curves({rows[0]: 10, rows[1]: 5})).startswith("Differs")


def test_the_vehicle_panel_leaves_out_seeds_that_never_reach_the_goal_and_the_appendix_keeps_them() -> None:
    rows = ["vehicle_masked", "vehicle_masked_cvar_ppo"]
    values = {"vehicle_masked": [26.4] * 8, "vehicle_masked_cvar_ppo": [26.3] * 6 + [-238.0, -250.0]}
    evaluation = pd.DataFrame([
        {"row": row, "block": 1000, "seed": 1000 + i, "status": "done", "last10_batch_cvar": v}
        for row in rows for i, v in enumerate(values[row])
    ])  # fmt: skip
    headline = _headline({row: (sum(values[row]) / 8, 30.0) for row in rows})
    main, appendix = _figure("paper_vehicle_baselines"), _figure("paper_vehicle_appendix")
    table = figure_table(main, headline, evaluation)
    cvar_ppo = table[table["row"] == "vehicle_masked_cvar_ppo"].iloc[0]
    assert cvar_ppo["excluded"] == "1006 1007" and cvar_ppo["mean"] == pytest.approx(26.3)
    assert agreement(main, table).startswith("Differs: some 95% intervals")  # 26.4 ± 0 and 26.3 ± 0 do not overlap
    text = "\n".join(paper_figures.markdown(main, table, None))
    assert "| left out (last 10 < 0) |" in text and "| 1006 1007 |" in text
    full = figure_table(appendix, headline, evaluation)
    assert (full["excluded"] == "").all() and agreement(appendix, full).startswith("Agrees: Return Capping, masked")


def test_the_offset_line_is_drawn_shifted_by_the_steps_it_started_from(tmp_path: Path) -> None:
    figure = _figure("paper_lunar_lander_baselines")
    headline = _headline({"lunar_lander": (250.0, 10.0), "lunar_lander_offset": (255.0, 10.0)})
    curves = pd.DataFrame([
        {"row": row, "block": 1000, "seed": 1000, "update": u, "env_steps": 10_000 * u, "batch_cvar": 100.0}
        for row in ("lunar_lander", "lunar_lander_offset") for u in range(1, 4)
    ])  # fmt: skip
    offset = figure_table(figure, headline).iloc[1]
    assert list(paper_figures._line_curves(offset, curves)["env_steps"]) == [410_000, 420_000, 430_000]
    assert paper_figures.plot_figure(figure, figure_table(figure, headline), curves, tmp_path).is_file()
    text = "\n".join(paper_figures.markdown(figure, figure_table(figure, headline), None))
    assert "+400000 steps" in text and "Not comparable yet: CVaR-PPO has no block" in text
