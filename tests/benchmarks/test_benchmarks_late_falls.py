"""The late-falls diagnosis (``benchmarks.diagnoses.late_falls``): falls and the updates before them, from SB3's logs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmarks.diagnoses import late_falls
from benchmarks.evaluation.rows import ROWS
from benchmarks.runner.execute import DONE_MARKER
from tests.benchmarks.test_benchmarks_metrics import _write_sb3_tables


def _log(path: Path, cvars: list[float], kls: list[float | None]) -> Path:
    """A ``train.log`` with one table per update (10k env steps each); the first table has no train/ keys, as SB3's."""
    tables = []
    for index, (cvar, kl) in enumerate(zip(cvars, kls, strict=True)):
        table: dict[str, float] = {"rollout/cvar": cvar, "time/total_timesteps": 10_000 * (index + 1)}
        if kl is not None:
            table["train/approx_kl"] = kl
        tables.append(table)
    path.parent.mkdir(parents=True, exist_ok=True)
    _write_sb3_tables(path, tables)
    return path


def test_a_fall_after_a_held_route_reads_the_update_before_it(tmp_path: Path) -> None:
    # Six batches at -6 (held), then an update with KL 0.3 and a batch at -99: a fall right after a spike.
    cvars = [-100.0, -6.0, -6.0, -6.0, -6.0, -6.0, -99.0, -50.0, -7.0]
    kls = [None, 0.01, 0.02, 0.01, 0.01, 0.01, 0.3, 0.2, 0.01]
    result = late_falls.analyse_run(_log(tmp_path / "train.log", cvars, kls))
    assert result["fell"] and result["fall_after_spike"]
    assert (result["fall_step"], result["held_cvar"], result["fallen_cvar"]) == (70_000, -6.0, -99.0)
    assert result["fall_kl"] == pytest.approx(0.3)
    assert (result["spikes"], result["max_kl"], result["max_kl_step"]) == (2, pytest.approx(0.3), 70_000)
    assert result["median_kl"] == pytest.approx(0.01)
    assert result["last10_batch_cvar"] == pytest.approx(np.mean(cvars))
    assert result["updates"] == len(cvars)


def test_a_spike_one_update_before_the_fall_counts_and_a_quiet_fall_does_not(tmp_path: Path) -> None:
    held = [-8.0] * 6
    one_back = late_falls.analyse_run(_log(tmp_path / "a.log", [*held, -10.0, -45.0], [None, *[0.01] * 5, 0.5, 0.02]))
    assert one_back["fell"] and one_back["fall_after_spike"] and one_back["fall_kl"] == pytest.approx(0.5)
    quiet = late_falls.analyse_run(_log(tmp_path / "b.log", [*held, -161.0], [None, *[0.01] * 6]))
    assert quiet["fell"] and not quiet["fall_after_spike"] and quiet["spikes"] == 0


def test_no_fall_without_a_held_route_first(tmp_path: Path) -> None:
    # On the -32 plateau (below -20) and then lower: not a late fall, though one update spiked.
    result = late_falls.analyse_run(_log(tmp_path / "train.log", [-32.0] * 7 + [-60.0], [None, *[0.01] * 5, 0.4, 0.01]))
    assert not result["fell"] and result["fall_step"] == -1 and np.isnan(result["fall_kl"])
    assert result["spikes"] == 1


def test_runs_on_disk_finds_finished_blocks_and_screen_arms(tmp_path: Path) -> None:
    # A finished run of maze_paper_guard's block 2000 and one of a screen arm on that row; left out: an unfinished run
    # (no done.json) and a warm-started arm's first stage (CVaR-PPO).
    blocks, screen = tmp_path / "blocks", tmp_path / "screen"
    row, first_stage = ROWS["maze_paper_guard"], ROWS["maze_paper_guard_cvar_ppo"]
    logs = [_log(run.directory(root) / "train.log", [-5.0], [None])
            for run, root in ((row.run(2000), blocks), (row.run(2001), blocks), (row.run(3), screen / "ic_16_paper"),
                              (first_stage.run(3), screen / "ic_16_paper"))]  # fmt: skip
    for log in logs[0], logs[2], logs[3]:
        (log.parent / DONE_MARKER).write_text("{}")
    assert late_falls.runs_on_disk(blocks, screen) == [("maze_paper_guard@2000", 2000, logs[0]),
                                                        ("arm:ic_16_paper", 3, logs[2])]  # fmt: skip


def test_markdown_counts_per_source() -> None:
    base = {"updates": 100, "last10_batch_cvar": -7.0, "median_kl": 0.01, "max_kl": 0.02, "max_kl_step": 10_000,
            "spikes": 0, "fell": False, "fall_step": -1, "held_cvar": np.nan, "fallen_cvar": np.nan,
            "fall_kl": np.nan, "fall_after_spike": False}  # fmt: skip
    fall = {"fell": True, "fall_step": 880_000, "held_cvar": -5.8, "fallen_cvar": -99.0, "fall_kl": 0.18,
            "fall_after_spike": True, "spikes": 1, "max_kl": 0.18, "max_kl_step": 880_000,
            "last10_batch_cvar": -38.5}  # fmt: skip
    table = pd.DataFrame([{"source": "a@1000", "seed": 1000, **base, **fall},
                          {"source": "a@1000", "seed": 1001, **base, "spikes": 2, "max_kl": 0.4},
                          {"source": "a@1000", "seed": 1002, **base}])  # fmt: skip
    lines = late_falls.markdown(table)
    assert "| a@1000 | 3 | 1 | 1 | 1 | 0.0100 |" in lines
    assert "| a@1000 | 1000 | -38.50 | 880000 | -5.8 | -99.0 | 0.180 | 1 | 0.180 (880000) |" in lines
    assert sum(line.startswith("| a@1000 | 100") for line in lines) == 2  # seed 1002: neither a fall nor a spike
