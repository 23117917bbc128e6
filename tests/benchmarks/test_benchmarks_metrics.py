"""benchmarks.analysis and benchmarks.runner: grouping Monitor episodes into updates, CIs, the grid's bookkeeping."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

import sb3_cvar
from benchmarks.analysis import figures, logs, metrics, report, stats
from benchmarks.analysis import summary as summaries
from benchmarks.runner import grid as run_grid
from benchmarks.runner import run as run_module
from benchmarks.runner.execute import DONE_MARKER
from benchmarks.runner.run import Run
from sb3_cvar import CappedPPO


def _fake_exact_optimum(monkeypatch: pytest.MonkeyPatch, fake: object) -> None:
    """Replace the exact optimum where it is used: the summary rows and the figures' optimum line."""
    for module in (summaries, figures):
        monkeypatch.setattr(module, "exact_optimum", fake)


def _write_monitor(path: Path, returns: list[float], lengths: list[int]) -> None:
    header = json.dumps({"t_start": 0.0, "env_id": "CappedBetting-v0"})
    rows = "".join(f"{r},{length},{i * 0.1:.1f}\n" for i, (r, length) in enumerate(zip(returns, lengths, strict=True)))
    path.write_text(f"#{header}\nr,l,t\n{rows}")


def test_episode_belongs_to_the_update_in_which_it_ends() -> None:
    # n_steps = 10: cumulative ends 4, 10, 11, 20, 25 -> updates 0, 0, 1, 1, 2
    np.testing.assert_array_equal(stats.update_index([4, 6, 1, 9, 5], n_steps=10), [0, 0, 1, 1, 2])


def test_update_index_rejects_non_positive_n_steps() -> None:
    with pytest.raises(ValueError, match="n_steps"):
        stats.update_index([1, 2], n_steps=0)


def test_batch_curve_pools_env_copies_and_uses_the_package_cvar(tmp_path: Path) -> None:
    _write_monitor(tmp_path / "0.monitor.csv", [1.0, 2.0, 3.0, 4.0], [5, 5, 5, 5])  # updates 0, 0, 1, 1
    _write_monitor(tmp_path / "1.monitor.csv", [-1.0, 10.0], [10, 10])  # updates 0, 1
    monitors = [logs.read_monitor(tmp_path / f"{i}.monitor.csv") for i in range(2)]
    curve = stats.batch_curve(monitors, n_envs=2, n_steps=10, alpha=0.5)
    assert curve["update"].tolist() == [0, 1]
    assert curve["env_steps"].tolist() == [20, 40]
    assert curve["n_episodes"].tolist() == [3, 3]
    assert curve["batch_cvar"].tolist() == pytest.approx([sb3_cvar.cvar([1, 2, -1], 0.5), sb3_cvar.cvar([3, 4, 10], 0.5)])
    assert curve["batch_mean"].tolist() == pytest.approx([2 / 3, 17 / 3])


def test_update_without_finished_episodes_is_absent(tmp_path: Path) -> None:
    _write_monitor(tmp_path / "0.monitor.csv", [5.0, 7.0], [3, 25])  # ends at 3 (update 0) and 28 (update 2)
    curve = stats.batch_curve([logs.read_monitor(tmp_path / "0.monitor.csv")], n_envs=1, n_steps=10, alpha=1.0)
    assert curve["update"].tolist() == [0, 2]
    assert curve["env_steps"].tolist() == [10, 30]


def test_rollout_ends_follow_an_n_steps_schedule() -> None:
    # 2 env copies, 2 steps each until 8 env steps, then 4 each: per copy 2, 4 (8 env steps), 8, 12.
    np.testing.assert_array_equal(stats.rollout_ends(2, 2, {8: 4}, 12), [2, 4, 8, 12])
    np.testing.assert_array_equal(stats.rollout_ends(2, 2, {8: 4}, 9), [2, 4, 8, 12])
    # YAML's whole floats, and a schedule given as the run's config.yml has it.
    np.testing.assert_array_equal(stats.rollout_ends(1, 5, {10.0: 1.0}, 13), [5, 10, 11, 12, 13])
    with pytest.raises(ValueError, match="n_steps_schedule"):
        stats.rollout_ends(1, 5, {10: 0}, 13)


def test_batch_curve_groups_episodes_by_a_scheduled_rollout_size(tmp_path: Path) -> None:
    for i in range(2):
        _write_monitor(tmp_path / f"{i}.monitor.csv", [float(10 * i + k) for k in range(12)], [1] * 12)
    monitors = [logs.read_monitor(tmp_path / f"{i}.monitor.csv") for i in range(2)]
    curve = stats.batch_curve(monitors, n_envs=2, n_steps=2, alpha=1.0, schedule={8: 4})
    assert curve["update"].tolist() == [0, 1, 2, 3]
    assert curve["n_episodes"].tolist() == [4, 4, 8, 8]
    assert curve["env_steps"].tolist() == [4, 8, 16, 24]
    assert curve["batch_mean"].tolist() == pytest.approx([5.5, 7.5, 10.5, 14.5])  # episodes 0-1, 2-3, 4-7, 8-11
    fixed = stats.batch_curve(monitors, n_envs=2, n_steps=2, alpha=1.0)
    assert fixed["n_episodes"].tolist() == [4] * 6


def test_rollout_ends_match_the_rollouts_the_algorithm_collects() -> None:
    # An independent check of the reconstruction: the rollout sizes a CappedPPO run actually has (a fixed n_steps:
    # the n_steps schedule was removed from the package in issue 27; the test above covers recorded runs with one).
    sizes: list[int] = []

    class Sizes(BaseCallback):
        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            sizes.append(self.model.rollout_buffer.buffer_size)

    env = make_vec_env("CappedBetting-v0", n_envs=3, seed=0)
    model = CappedPPO("MlpPolicy", env, n_steps=4, batch_size=12, n_epochs=1, policy_kwargs={"net_arch": [8]},
                      device="cpu", seed=0)  # fmt: skip
    model.learn(120, callback=Sizes())
    np.testing.assert_array_equal(stats.rollout_ends(3, 4, None, sum(sizes)), np.cumsum(sizes))


def test_t_interval_matches_the_textbook_formula() -> None:
    values = [1.0, 2.0, 4.0]
    mean, half = stats.t_interval(values)
    assert mean == pytest.approx(7 / 3)
    # t_{0.975, 2} = 4.302652729911275
    assert half == pytest.approx(4.302652729911275 * np.std(values, ddof=1) / math.sqrt(3))


def test_t_interval_of_one_seed_has_no_width_and_nans_are_dropped() -> None:
    assert stats.t_interval([3.0, math.nan])[0] == 3.0
    assert math.isnan(stats.t_interval([3.0])[1])
    assert all(math.isnan(v) for v in stats.t_interval([]))


def test_reach_threshold_is_ninety_percent_for_positive_and_within_ten_percent_for_negative_optima() -> None:
    assert stats.reach_threshold(10.0) == pytest.approx(9.0)
    assert stats.reach_threshold(-10.0) == pytest.approx(-11.0)


def test_steps_to_threshold_needs_a_smoothed_crossing() -> None:
    steps = np.array([10, 20, 30, 40, 50, 60])
    cvars = np.array([0.0, 9.0, 0.0, 9.0, 9.0, 9.0])  # one lucky batch at 20 does not count
    assert stats.steps_to_threshold(steps, cvars, threshold=8.0, window=3) == 60
    assert stats.steps_to_threshold(steps, cvars, threshold=8.0, window=1) == 20
    assert math.isnan(stats.steps_to_threshold(steps, cvars, threshold=100.0))


def _fake_run(
    runs_dir: Path,
    algo: str,
    seed: int,
    variant: str = "default",
    min_cap: float | None = None,
    env_kwargs: dict | None = None,
    cpu_time_s: float | None = None,
) -> None:
    root = runs_dir / "CappedBetting-v0" / algo / variant / f"seed_{seed}"
    zoo = root / algo / "CappedBetting-v0_1"
    (zoo / "CappedBetting-v0").mkdir(parents=True)
    config = {"n_envs": 2, "n_steps": 6, "cvar_alpha": 0.2}
    if min_cap is not None:
        config["min_cap"] = min_cap
    (zoo / "CappedBetting-v0" / "config.yml").write_text(yaml.dump(config))
    rng = np.random.default_rng(seed)
    for i in range(2):
        returns = list(rng.normal(size=8) + seed)
        _write_monitor(zoo / f"{i}.monitor.csv", returns, [6] * 8)  # one episode per update per env copy
    if env_kwargs is not None:  # as RL Zoo writes args.yml: a list of [key, value] pairs
        (zoo / "CappedBetting-v0" / "args.yml").write_text(yaml.dump({"env_kwargs": env_kwargs, "seed": seed}))
    done = {"returncode": 0, "wall_time_s": 2.0}
    if cpu_time_s is not None:
        done["cpu_time_s"] = cpu_time_s
    (root / DONE_MARKER).write_text(json.dumps(done))


def test_collect_writes_the_summary_columns_from_finished_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _fake_exact_optimum(monkeypatch, lambda env, alpha, env_kwargs=(): 1.0)
    for seed in (0, 1):
        _fake_run(tmp_path, "ppo", seed)
    _fake_run(tmp_path, "capped_ppo", 0, min_cap=0.0)
    (tmp_path / "CappedBetting-v0" / "ppo" / "default" / "seed_2").mkdir()  # started, unfinished: ignored
    (tmp_path / "CappedBetting-v0" / "ppo" / "default" / "seed_2.lock").write_text("1")  # run_grid's lock: not a run
    summary, curves = summaries.collect(tmp_path)
    assert list(summary.columns[: len(summaries.SUMMARY_COLUMNS)]) == summaries.SUMMARY_COLUMNS
    assert len(summary) == 3
    assert summary["env_steps"].tolist() == [96, 96, 96]  # 8 updates of 2 * 6 steps
    assert summary["steps_per_s"].tolist() == [48.0, 48.0, 48.0]
    assert summary["final_eval_cvar"].isna().all()
    assert math.isnan(summary.loc[summary["algo"] == "ppo", "min_cap"].iloc[0])
    assert len(curves) == 3 * 8
    last = curves[(curves["algo"] == "ppo") & (curves["seed"] == 1)].iloc[-1]
    assert summary.loc[(summary["algo"] == "ppo") & (summary["seed"] == 1), "final_batch_cvar"].item() == last["batch_cvar"]
    table = summaries.aggregate(summary)
    ppo = table[table["algo"] == "ppo"].iloc[0]
    assert ppo["n_seeds"] == 2
    assert ppo["paper"] == -16.0
    assert ppo["final_batch_cvar_mean"] == pytest.approx(summary.loc[summary["algo"] == "ppo", "final_batch_cvar"].mean())


def test_main_writes_results_and_a_generated_results_md(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _fake_exact_optimum(monkeypatch, lambda env, alpha, env_kwargs=(): math.nan)
    runs, results, md = tmp_path / "runs", tmp_path / "results", tmp_path / "RESULTS.md"
    _fake_run(runs, "ppo", 0)
    assert metrics.main(["--runs-dir", str(runs), "--results-dir", str(results), "--results-md", str(md)]) == 0
    assert pd.read_csv(results / "summary.csv").shape[0] == 1
    assert (results / "CappedBetting-v0_algorithms.png").is_file()
    text = md.read_text()
    assert "do not edit by hand" in text
    assert "| CappedBetting-v0 |" in text


def test_grid_runs_default_variants_first_and_never_the_yaml_cap_twice(tmp_path: Path) -> None:
    (tmp_path / "capped_ppo.yml").write_text("CappedBetting-v0: {min_cap: 0.0}\n")
    (tmp_path / "ppo.yml").write_text("CappedBetting-v0: {}\n")
    grid = run_grid.build_grid(["CappedBetting-v0"], ["capped_ppo", "ppo", "cvar_pg"], [0, 1], "all", tmp_path, log=False)
    assert [(r.algo, r.seed, r.variant) for r in grid] == [
        ("capped_ppo", 0, "default"),
        ("ppo", 0, "default"),
        ("capped_ppo", 1, "default"),
        ("ppo", 1, "default"),
        ("capped_ppo", 0, "min_cap_16"),
        ("capped_ppo", 0, "min_cap_-16"),
        ("capped_ppo", 1, "min_cap_16"),
        ("capped_ppo", 1, "min_cap_-16"),
    ]  # cvar_pg has no YAML file here, so it is left out


def test_run_command_is_an_ordinary_zoo_command(tmp_path: Path) -> None:
    cmd = Run("CappedBetting-v0", "capped_ppo", 3, -16.0).command(tmp_path)
    assert cmd[1:3] == ["-m", "rl_zoo3.train"]
    for flag, value in [("--seed", "3"), ("--eval-freq", "-1"), ("--vec-env", "dummy"), ("--num-threads", "1")]:
        assert cmd[cmd.index(flag) + 1] == value
    assert cmd[cmd.index("-params") + 1] == "min_cap:-16.0"
    assert cmd[cmd.index("-f") + 1] == str(tmp_path / "CappedBetting-v0" / "capped_ppo" / "min_cap_-16" / "seed_3")


def test_finished_runs_are_detected_by_their_marker(tmp_path: Path) -> None:
    run = Run("CappedBetting-v0", "ppo", 0)
    assert not run_module.is_done(run, tmp_path)
    run.directory(tmp_path).mkdir(parents=True)
    (run.directory(tmp_path) / DONE_MARKER).write_text(json.dumps({"returncode": 1}))
    assert not run_module.is_done(run, tmp_path)
    (run.directory(tmp_path) / DONE_MARKER).write_text(json.dumps({"returncode": 0}))
    assert run_module.is_done(run, tmp_path)


def test_a_run_is_locked_against_a_second_grid_process_but_stale_locks_are_taken_over(tmp_path: Path) -> None:
    directory = tmp_path / "seed_0"
    lock = run_module._acquire_lock(directory)
    assert lock is not None and lock.read_text() == str(os.getpid())
    assert run_module._acquire_lock(directory) is None  # held by a live process (this one)
    lock.write_text("999999999")  # no such process: a stopped grid's lock
    assert run_module._acquire_lock(directory) == lock


def _guard_route_returns(n_episodes: int, **env_kwargs: float) -> np.ndarray:
    """Returns of a closed-loop policy that walks the short route through the guard: down column 1, then right."""
    import gymnasium as gym

    import sb3_cvar  # noqa: F401  (registers the envs)

    env = gym.make("CappedGuardedMaze-v0", **env_kwargs).unwrapped
    returns = []
    for episode in range(n_episodes):
        env.reset(seed=episode)
        total, done = 0.0, False
        while not done:
            i, j = np.rint(env.position)
            if i < 6:  # down column 1 (re-centring when noise pushed the agent off it), then right
                action = 1 if j == 1 else 2 if j > 1 else 3
            else:
                action = 3 if j < 2 else 2
            _, reward, terminated, truncated, _ = env.step(action)
            total, done = total + reward, terminated or truncated
        returns.append(total)
    return np.array(returns)


@pytest.mark.parametrize("env_kwargs", [{}, {"guard_prob": 0.05, "fixed_guard_cost": 64.0}])
def test_guard_route_bound_holds_for_a_simulated_guard_route_policy(env_kwargs: dict) -> None:
    from benchmarks.analysis.stats import guard_route_cvar_bound, route_threshold
    from sb3_cvar import cvar

    bound = guard_route_cvar_bound(0.05, env_kwargs)
    simulated = cvar(_guard_route_returns(3000, **env_kwargs), 0.05)
    assert simulated <= bound + 4  # a bound, up to sampling noise in the tail ...
    assert simulated >= bound - 12  # ... and a tight one (noise costs a few extra steps)
    assert route_threshold("CappedGuardedMaze-v0", 0.05, env_kwargs) == pytest.approx(bound / 2)
    assert np.isnan(route_threshold("CappedBetting-v0", 0.2))


@pytest.mark.slow
def test_run_one_trains_a_zoo_run_and_records_its_own_cpu_time(tmp_path: Path) -> None:
    run = Run("CappedBetting-v0", "ppo", 0)
    small = ["n_envs:2", "n_steps:64", "batch_size:64", "n_epochs:1", "policy_kwargs:dict(net_arch=[8])"]
    record = run_module.run_one(run, tmp_path, n_timesteps=256, extra_params=small)
    assert record["returncode"] == 0 and run_module.is_done(run, tmp_path)
    assert 0 < record["cpu_time_s"] and record["wall_time_s"] > 0
    assert json.loads((run.directory(tmp_path) / DONE_MARKER).read_text())["cpu_time_s"] == record["cpu_time_s"]


def test_env_kwargs_variants_get_their_own_optimum_and_paper_code_comparison(tmp_path: Path, monkeypatch) -> None:
    calls = []

    def fake_optimum(env: str, alpha: float, env_kwargs: tuple = ()) -> float:
        calls.append(env_kwargs)
        return 30.0 if env_kwargs else 1.0

    _fake_exact_optimum(monkeypatch, fake_optimum)
    _fake_run(tmp_path, "capped_ppo", 0, variant="win_prob_0.88", min_cap=0.0, env_kwargs={"win_prob": 0.88}, cpu_time_s=0.5)
    _fake_run(tmp_path, "capped_ppo", 1, min_cap=0.0)
    summary, _ = summaries.collect(tmp_path)
    assert (("win_prob", 0.88),) in calls and () in calls
    by_variant = summary.set_index("variant")
    assert by_variant.loc["win_prob_0.88", "optimum"] == 30.0 and by_variant.loc["default", "optimum"] == 1.0
    assert by_variant.loc["win_prob_0.88", "steps_per_cpu_s"] == 96 / 0.5
    assert math.isnan(by_variant.loc["default", "steps_per_cpu_s"])  # a run finished before CPU time was recorded
    table = summaries.aggregate(summary).set_index("variant")
    assert table.loc["win_prob_0.88", "paper_code"] == 20.5 and table.loc["default", "paper_code"] == 3.75
    assert table.loc["win_prob_0.88", "seeds_above_paper_code"] == "0/1"  # fake returns are about N(0, 1)
    speed = "\n".join(report.speed_lines(summary))
    assert "| win_prob_0.88 | 0 | 96 | 192 | 0.38 |" in speed and "| default |" not in speed
    # The text states the shipped row's steps per update and epochs, against the paper code's 5 epochs.
    row = run_module.yaml_rows("capped_ppo")["CappedBetting-v0"]
    epochs = row["n_epochs"]
    assert f"({row['n_envs'] * row['n_steps']} steps per update, batch {row['batch_size']}," in speed
    assert f"\n{epochs} epochs" in speed and ("as the paper's code" in speed) == (epochs == 5)


def test_env_kwargs_name_the_variant_and_reach_the_zoo_command(tmp_path: Path) -> None:
    run = Run("CappedBetting-v0", "capped_ppo", 0, 16.0, (("win_prob", "0.88"),))
    assert run.variant == "min_cap_16_win_prob_0.88"
    assert Run("CappedBetting-v0", "ppo", 0, env_kwargs=(("win_prob", "0.88"),)).variant == "win_prob_0.88"
    cmd = run.command(tmp_path)
    assert cmd[cmd.index("--env-kwargs") + 1] == "win_prob:0.88"
    grid = run_grid.build_grid(["CappedBetting-v0"], ["ppo"], [0], "default", log=False, env_kwargs=[("win_prob", "0.88")])
    assert [r.variant for r in grid] == ["win_prob_0.88"]


def test_results_md_can_be_rebuilt_from_the_committed_csvs_alone(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _fake_exact_optimum(monkeypatch, lambda env, alpha, env_kwargs=(): math.nan)
    runs, results = tmp_path / "runs", tmp_path / "results"
    for seed in (0, 1):
        _fake_run(runs, "ppo", seed)
    assert metrics.main(["--runs-dir", str(runs), "--results-dir", str(results), "--results-md", str(tmp_path / "a.md")]) == 0
    fresh = tmp_path / "fresh_clone_has_no_runs"
    argv = ["--runs-dir", str(fresh), "--results-dir", str(results), "--results-md", str(tmp_path / "b.md"), "--from-results"]
    assert metrics.main(argv) == 0
    first, second = ((tmp_path / name).read_text() for name in ("a.md", "b.md"))
    table = [line for line in first.splitlines() if line.startswith("| CappedBetting-v0 |")]
    assert table and table == [line for line in second.splitlines() if line.startswith("| CappedBetting-v0 |")]
    assert (results / "CappedBetting-v0_algorithms.png").is_file()


def test_merge_rows_replaces_rerun_runs_and_keeps_the_rest() -> None:
    from benchmarks.analysis.summary import merge_rows

    committed = pd.DataFrame({"env": ["E", "E", "F"], "algo": ["a", "a", "a"], "variant": ["default"] * 3,
                              "seed": [0, 1, 0], "last10_batch_cvar": [1.0, 2.0, 3.0]})  # fmt: skip
    new = pd.DataFrame({"env": ["E", "E"], "algo": ["a", "a"], "variant": ["default"] * 2, "seed": [1, 2],
                        "last10_batch_cvar": [20.0, 30.0], "extra": [0, 0]})  # fmt: skip
    merged = merge_rows(committed, new)
    assert list(merged.columns) == list(committed.columns)
    assert merged.set_index(["env", "seed"])["last10_batch_cvar"].to_dict() == {
        ("E", 0): 1.0, ("E", 1): 20.0, ("E", 2): 30.0, ("F", 0): 3.0}  # fmt: skip


def test_run_one_leaves_a_run_another_grid_finished_alone(tmp_path: Path) -> None:
    run = Run("CappedBetting-v0", "capped_ppo", 0)
    directory = run.directory(tmp_path)
    directory.mkdir(parents=True)
    (directory / DONE_MARKER).write_text(json.dumps({"returncode": 0}))
    (directory / "result.txt").write_text("kept")
    record = run_module.run_one(run, tmp_path)
    assert record["skipped"] == "finished by another grid process"
    assert (directory / "result.txt").read_text() == "kept"


def test_paper_figure_sits_on_the_variant_the_paper_ran() -> None:
    # Lunar Lander's figure came from the reference code's fixed reset seed 4, not from random starts.
    rows = [{"env": env, "algo": "capped_ppo", "variant": variant, "min_cap": 0.0, "seed": 0, "alpha": 0.2,
             "final_batch_cvar": 1.0, "last10_batch_cvar": 1.0, "final_eval_cvar": math.nan, "optimum": math.nan,
             "reached_optimum": math.nan, "steps_to_90pct": math.nan, "steps_per_s": 1.0, "steps_per_cpu_s": 1.0}
            for env, variant in (("CappedLunarLander-v0", "default"), ("CappedLunarLander-v0", "fixed_reset_seed_4"),
                                 ("CappedBetting-v0", "default"), ("CappedBetting-v0", "win_prob_0.88"))]  # fmt: skip
    table = summaries.aggregate(pd.DataFrame(rows)).set_index(["env", "variant"])["paper"]
    assert table[("CappedLunarLander-v0", "fixed_reset_seed_4")] == 265.0
    assert math.isnan(table[("CappedLunarLander-v0", "default")])
    assert table[("CappedBetting-v0", "default")] == 2.9
    assert math.isnan(table[("CappedBetting-v0", "win_prob_0.88")])


def _write_sb3_tables(path: Path, tables: list[dict[str, float]]) -> None:
    """Logger tables as SB3 prints them (its HumanOutputFormat, RL Zoo's ``verbose=1`` stdout)."""
    from stable_baselines3.common.logger import HumanOutputFormat

    with path.open("w") as stream:
        stream.write("Using cpu device\n")
        writer = HumanOutputFormat(stream)
        for table in tables:
            writer.write(table, {key: None for key in table})


def test_sb3_log_rows_keeps_each_key_under_its_section(tmp_path: Path) -> None:
    # rollout/cvar and exact/cvar share their key: each keeps its own value, under the logger's own name.
    log = tmp_path / "train.log"
    _write_sb3_tables(log, [
        {"rollout/cvar": -14.7, "exact/cvar": -14.8, "exact/cvar_greedy": -12.0, "time/total_timesteps": 20000},
        {"rollout/cvar": 3.25, "exact/cvar": 4.125, "rollout/cap": 8.22, "time/total_timesteps": 40000},
        {"train/loss": 1.0},  # a table without time/total_timesteps is left out
    ])  # fmt: skip
    rows = logs.sb3_log_rows(log)
    assert [row["time/total_timesteps"] for row in rows] == [20000, 40000]
    assert (rows[0]["rollout/cvar"], rows[0]["exact/cvar"], rows[0]["exact/cvar_greedy"]) == (-14.7, -14.8, -12.0)
    assert (rows[1]["rollout/cvar"], rows[1]["exact/cvar"], rows[1]["rollout/cap"]) == (3.25, 4.12, 8.22)
    assert "exact/cvar_greedy" not in rows[1] and "cvar" not in rows[0]
