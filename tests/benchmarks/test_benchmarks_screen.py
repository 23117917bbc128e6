"""Screens (``benchmarks.studies.screen``): selection seeds only, and a committed record that survives a new machine."""

from pathlib import Path

import pandas as pd
import pytest

from benchmarks.evaluation import rows as evaluation_rows
from benchmarks.studies import screen
from benchmarks.studies.arms import WarmStart


def _screens(arm: str, seeds: list[int], value: float) -> pd.DataFrame:
    return pd.DataFrame({"arm": arm, "row": "discrete_maze", "env": "CappedGuardedMazeDiscrete-v0",
                         "algo": "capped_ppo", "variant": "default", "seed": seeds, "env_steps": 100000,
                         "last10_batch_cvar": value, "final_batch_cvar": value, "success": value > -4.4})  # fmt: skip


def test_screens_refuse_evaluation_seeds(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"selection seeds in \[0, 1000\)"):
        screen.run(screen.ARMS["ff_eps_nomask"], [999, 1000], screen_dir=tmp_path)


def test_a_warm_started_arm_continues_its_first_stage_for_the_rest_of_the_budget(tmp_path: Path) -> None:
    arm = screen.ARMS["cvar_ppo_50k_nomask"]
    source, run = arm.runs(301)
    assert (source.algo, source.seed, source.n_timesteps, source.start_from) == ("cvar_ppo", 301, 50_000, None)
    assert (run.algo, run.n_timesteps, run.start_from) == ("capped_ppo", 50_000, source)  # the row's 1e5 in all
    assert run.variant == "offset_cvar_ppo_50000_steps_50000"
    # The continued run loads the first stage's final model; the first stage takes the second's policy_kwargs.
    model = source.directory(tmp_path) / "cvar_ppo" / f"{source.env}_1" / f"{source.env}.zip"
    model.parent.mkdir(parents=True)
    model.touch()
    command = run.command(tmp_path)
    assert command[command.index("-i") + 1].endswith(f"{source.env}_1/{source.env}.zip")
    assert command[command.index("-n") + 1] == "50000"
    first = source.command(tmp_path, extra_params=arm.warm_start.params)
    assert command[command.index("-n") + 1] == first[first.index("-n") + 1]
    assert any("eps=1e-5" in item for item in first[first.index("-params") + 1 :])
    assert screen.ARMS["ff_eps_nomask"].runs(301)[0] is None
    with pytest.raises(ValueError, match=r"WarmStart n_timesteps must be in \(0, 100000\)"):
        WarmStart("cvar_ppo", 100_000).runs(evaluation_rows.ROWS["discrete_maze"], 301)


def test_collect_keeps_the_committed_record_of_runs_made_elsewhere(tmp_path: Path) -> None:
    # Two arms committed in ARMS order; no run folder is here: the record comes back unchanged.
    old = pd.concat([_screens("ff_eps", [300, 301], -4.0), _screens("ff_eps_nomask", [300], -38.0)], ignore_index=True)
    curves = pd.DataFrame({"arm": ["ff_eps", "ff_eps", "ff_eps_nomask"], "seed": [300, 301, 300], "update": 1,
                           "env_steps": 1000, "batch_cvar": [-9.0, -8.0, -40.0]})  # fmt: skip
    summary, kept = screen.collect(tmp_path, recorded=(old, curves))
    pd.testing.assert_frame_equal(summary, old)
    # Curves recorded before they named their algorithm get their arm's row's (the masked and the unmasked row's).
    algos = ["maskable_capped_ppo", "maskable_capped_ppo", "capped_ppo"]
    pd.testing.assert_frame_equal(kept, curves.assign(algo=algos)[["arm", "algo", "seed", "update", "env_steps",
                                                                     "batch_cvar"]])  # fmt: skip
    # Without the record, nothing: the folders alone are not the record.
    assert screen.collect(tmp_path)[0].empty


def test_a_betting_screen_records_the_exact_cvar_of_each_run_and_of_each_update(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Seed 0 logged ExactCVaRCallback's values at each update; seed 1 did not (its curve's exact columns stay NaN).
    from types import SimpleNamespace

    from tests.benchmarks.test_benchmarks_metrics import _write_sb3_tables

    runs = []
    for seed in (0, 1):
        root = tmp_path / f"seed_{seed}"
        root.mkdir()
        tables = [{"rollout/cvar": -14.7, "rollout/cap": 0.0, "time/total_timesteps": steps} for steps in (20000, 40000)]
        if seed == 0:
            for table, (exact, cap_opt) in zip(tables, ((-14.8, 0.0), (-13.8, 1.5)), strict=True):
                table.update({"exact/cvar": exact, "exact/cvar_greedy": -12.0, "exact/capped_objective": -3.5,
                              "exact/capped_optimum": cap_opt})  # fmt: skip
        _write_sb3_tables(root / "train.log", tables)
        runs.append(SimpleNamespace(algo="capped_ppo", seed=seed, done={}, root=root, zoo_dir=root / "zoo"))
    solved = []
    monkeypatch.setattr(screen, "discover", lambda arm_root: runs)
    monkeypatch.setattr(screen, "exact_columns", lambda env, algo, zoo_dir, kwargs, alpha: solved.append(
        (env, zoo_dir.parent.name, kwargs, alpha)) or {"exact_cvar_final": 4.0, "exact_cvar_greedy": 5.0,
                                                       "exact_cvar_best_model": 3.0})  # fmt: skip
    row = evaluation_rows.ROWS["betting_088"]
    summary = pd.DataFrame({"algo": "capped_ppo", "seed": [0, 1], "last10_batch_cvar": [1.0, 2.0]})
    curve = pd.DataFrame({"algo": "capped_ppo", "seed": [0, 0, 1, 1], "update": [1, 2, 1, 2],
                          "env_steps": [20000, 40000, 20000, 40000], "batch_cvar": -14.0})  # fmt: skip
    summary, curve = screen._with_exact(tmp_path, row, summary, curve)
    assert solved == [("CappedBetting-v0", "seed_0", {"win_prob": "0.88"}, 0.2), ("CappedBetting-v0", "seed_1",
                      {"win_prob": "0.88"}, 0.2)]  # fmt: skip
    assert list(summary["exact_cvar_greedy"]) == [5.0, 5.0] and list(summary["last10_batch_cvar"]) == [1.0, 2.0]
    assert list(curve["exact_cvar"].iloc[:2]) == [-14.8, -13.8] and list(curve["capped_optimum"].iloc[:2]) == [0.0, 1.5]
    assert curve["exact_cvar"].iloc[2:].isna().all() and list(curve["cap"].iloc[:2]) == [0.0, 0.0]


def test_the_screens_record_lists_each_rows_arms_with_their_seeds_and_counts() -> None:
    summary = pd.concat([_screens("eta_0.05_nomask", [310, 311, 312, 315], -4.0),
                         _screens("lr_3e-4_nomask", [311], -40.0),
                         _screens("ff_eps_nomask", [300, 301], -4.2)])  # fmt: skip
    summary.loc[summary["seed"] == 312, ["last10_batch_cvar", "success"]] = (-40.0, False)
    stage = _screens("cvar_ppo_50k_nomask", [340], -100.0).assign(algo="cvar_ppo")  # a first stage: left out
    text = screen.screens_markdown(pd.concat([summary, stage]))
    lines = [line for line in text.splitlines() if line.startswith("| `")]
    # The arms in the order they were written (ff_eps before eta_0.05 before lr_3e-4), not the CSV's.
    assert [line.split("|")[1].strip() for line in lines] == ["`ff_eps_nomask`", "`eta_0.05_nomask`",
                                                              "`lr_3e-4_nomask`"]  # fmt: skip
    cells = [cell.strip() for cell in lines[1].strip("|").split("|")]
    assert cells[2:] == ["310-312, 315", "3/4", "-13.00", "-4.00 -4.00 -40.00 -4.00"]
    assert "## `discrete_maze` (CappedGuardedMazeDiscrete-v0, `capped_ppo`)" in text
    assert "cvar_ppo_50k" not in text and "## `discrete_maze_masked`" not in text


def test_seed_ranges_join_consecutive_seeds() -> None:
    from benchmarks.analysis.summary import seed_ranges

    assert seed_ranges([22, 10, 11, 12, 20, 23, 11]) == "10-12, 20, 22-23"
    assert seed_ranges([5]) == "5" and seed_ranges([]) == ""
