"""benchmarks.diagnoses.betting_gap: the per-seed table extends the committed one with the runs on disk."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from benchmarks.diagnoses import betting_gap


def _gap_row(runs: str, seed: int, win_prob: float, cvar: float) -> dict:
    numbers = dict.fromkeys(("cvar_greedy", "var_stochastic", "mean_stochastic", "final_cap", "cvar_capped_optimum",
                             "optimal_var", "optimal_cvar"), 1.0)  # fmt: skip
    return {"runs": runs, "variant": "default", "seed": seed, "win_prob": win_prob, "cvar_stochastic": cvar, **numbers}


def test_update_results_adds_new_runs_to_the_committed_table(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    committed = [_gap_row("old_arm", 0, 0.8, 4.0), _gap_row("new_arm", 0, 0.88, 10.0), _gap_row("new_arm", 0, 0.8, 3.0)]
    pd.DataFrame(committed).to_csv(tmp_path / "betting_gap.csv", index=False)
    on_disk = pd.DataFrame([_gap_row("new_arm", 0, 0.88, 20.0), _gap_row("new_arm", 1, 0.88, 21.0)])
    on_disk["capped_value_greedy"] = [44.0, 45.0]  # a column the committed CSV does not have yet
    caps = pd.DataFrame([{"win_prob": 0.8, "cap": cap, "cap_is_optimal_var": False, "var": cap + step, "cvar": 0.0,
                          "mean": 0.0, "var_minus_cap": step, "capped_value": 0.0, "p_below_cap": below,
                          "ru_slope": 1 - below / 0.2, "optimal_var": 25.0, "optimal_cvar": 6.9}
                         for cap, step, below in ((0.0, 0.0, 0.0), (10.0, 0.1, 0.05), (30.0, -1.0, 0.3))])  # fmt: skip
    monkeypatch.setattr(betting_gap, "RESULTS_DIR", tmp_path)
    monkeypatch.setattr(betting_gap, "analyse", lambda roots: on_disk)
    monkeypatch.setattr(betting_gap, "cap_map", lambda: caps)
    assert betting_gap.main([str(tmp_path / "new_arm"), "--update-results"]) == 0
    table = pd.read_csv(tmp_path / "betting_gap.csv")
    # The re-run (new_arm, 0.88, seed 0) is replaced; the other win probability's row of the same seed is kept.
    expected = {("new_arm", 0.8, 0): 3.0, ("new_arm", 0.88, 0): 20.0, ("new_arm", 0.88, 1): 21.0, ("old_arm", 0.8, 0): 4.0}
    assert table.set_index(["runs", "win_prob", "seed"])["cvar_stochastic"].to_dict() == expected
    # The new column is kept for the new rows and blank for the committed ones.
    greedy = table.set_index(["runs", "win_prob", "seed"])["capped_value_greedy"]
    assert greedy[("new_arm", 0.88, 1)] == 45.0 and pd.isna(greedy[("old_arm", 0.8, 0)])
    text = (tmp_path / "betting_gap.md").read_text()
    assert "| old_arm | 0.8 | 0 | 4.00 |" in text and "| new_arm | 0.88 | 1 | 21.00 |" in text
    # Below the optimal VaR (cap 10 alone: caps above 0) the rule's step against the objective's slope in the cap.
    assert "at p = 0.8 VaR − cap is in [+0.10, +0.10] while 1 − P(R < C)/0.2 is in [0.75, 0.75]" in text
    assert "| 0.8 | 10 | 10.10 | 0.00 | 0.00 | +0.10 | 0.050 | +0.75 |" in text


def test_markdown_shows_the_capped_values_and_a_dash_for_rows_analysed_before_them() -> None:
    old = _gap_row("old_arm", 0, 0.88, 19.0)
    new = {**_gap_row("new_arm", 1, 0.88, 20.0), "capped_value_stochastic": 43.67, "capped_value_greedy": 44.16,
           "capped_value_optimum": 44.41}  # fmt: skip
    lines = betting_gap.markdown(pd.DataFrame([old, new]))
    assert any(line.startswith("| new_arm | 0.88 | 1 | 20.00 |") and "| 43.67 / 44.16 / 44.41 |" in line for line in lines)
    assert any(line.startswith("| old_arm | 0.88 | 0 | 19.00 |") and "| — / — / — |" in line for line in lines)
