"""``benchmarks.anchor``: the per-update record of our side, the reading of the paper's code's log, the summaries."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import yaml
from stable_baselines3.common.env_util import make_vec_env

import sb3_cvar  # noqa: F401  (registers the environments)
from benchmarks.anchor import (
    CURVE_COLUMNS,
    ENV_ID,
    OUR_ROW,
    REFERENCE_SCALE,
    UpdateLog,
    commit_update,
    our_command,
    parse_reference_log,
    reference_command,
    shipped_row,
    summarise,
    table,
)
from benchmarks.paths import REPO_ROOT
from sb3_cvar import CappedPPO
from sb3_cvar.common.risk import cvar


class _RecordEpisodes(gym.Wrapper):
    """Keeps every finished episode's return and final ``guard_visited``, independently of the callback."""

    def __init__(self, env: gym.Env, sink: list) -> None:
        super().__init__(env)
        self.sink, self.total = sink, 0.0

    def reset(self, **kwargs):  # type: ignore[no-untyped-def]
        self.total = 0.0
        return self.env.reset(**kwargs)

    def step(self, action):  # type: ignore[no-untyped-def]
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.total += float(reward)
        if terminated or truncated:
            self.sink.append((self.total, bool(info["guard_visited"])))
        return obs, reward, terminated, truncated, info


def test_update_log_records_each_rollouts_episodes_cvar_cap_and_guard_fraction(tmp_path: Path) -> None:
    finished: list[tuple[float, bool]] = []
    env = make_vec_env("CappedGuardedMaze-v0", n_envs=2, seed=3, wrapper_class=_RecordEpisodes,
                       wrapper_kwargs={"sink": finished})  # fmt: skip
    # A minimum cap below the random policy's VaR, so that the cap moves.
    model = CappedPPO("MlpPolicy", env, cvar_alpha=0.2, cap_eta=0.5, min_cap=-1000.0, n_steps=1000, batch_size=200,
                      n_epochs=1, seed=0)  # fmt: skip
    path = tmp_path / "updates.csv"
    caps: list[float] = []

    class _Caps(UpdateLog):
        def _on_rollout_end(self) -> None:
            caps.append(self.model.cap)  # type: ignore[attr-defined]
            super()._on_rollout_end()

    model.learn(6000, callback=_Caps(str(path)))
    log = pd.read_csv(path)
    assert list(log.columns) == CURVE_COLUMNS
    assert log["update"].tolist() == [1, 2, 3] and log["env_steps"].tolist() == [2000, 4000, 6000]
    assert log["n_episodes"].sum() == len(finished)
    assert log["cap"].tolist() == caps and caps[1] != caps[0]  # the cap moved, and each row has the rollout's own
    start = 0
    for n, batch_cvar, fraction in zip(log["n_episodes"], log["batch_cvar"], log["guard_fraction"], strict=True):
        returns = np.array([r for r, _ in finished[start : start + n]])
        visited = [v for _, v in finished[start : start + n]]
        start += n
        assert batch_cvar == pytest.approx(cvar(returns, 0.2))
        assert fraction == pytest.approx(np.mean(visited))
    assert 0.0 < log["guard_fraction"].mean() < 1.0  # a random policy takes both routes


_LOG = (
    "[\x1b[36m2026-12-22 12:12:10,286\x1b[0m][\x1b[34m__main__\x1b[0m][\x1b[32mINFO\x1b[0m] - 10000/1000000\x1b[0m\n"
    "[\x1b[36m2026\x1b[0m][__main__][INFO] - {'num_env_steps': 10000, 'num_env_eps': 74, 'num_updates': 1, "
    "'CVaR/CVaR: 0.05': np.float64(-32.0), 'CVaR/CVaR: 0.2': np.float64(-30.5), 'CVaR/CVaR: 1.0': "
    "np.float64(-25.3), 'Policy/Return Cap': np.float64(-127.2), 'Guard fraction': 0.5, 'Episodes': 74}\x1b[0m\n"
    "[x][__main__][INFO] - {'num_env_steps': 20000, 'num_env_eps': 150, 'num_updates': 2, 'CVaR/CVaR: 0.05': "
    "np.float64(-20.25), 'CVaR/CVaR: 0.2': -1.0, 'CVaR/CVaR: 1.0': 2.0, 'Policy/Return Cap': np.float64(-100.0), "
    "'Guard fraction': 0.25, 'Episodes': 76}\n"
)


def test_parse_reference_log_reads_its_dicts_and_shifts_the_cap_to_the_batch_it_applied_to() -> None:
    curve = parse_reference_log(_LOG)
    assert list(curve.columns) == CURVE_COLUMNS
    assert curve["update"].tolist() == [1, 2] and curve["env_steps"].tolist() == [10000, 20000]
    assert curve["n_episodes"].tolist() == [74, 76]
    assert curve["batch_cvar"].tolist() == [-32.0, -20.25]
    assert curve["cap"].tolist() == [-151.0, -127.2]  # printed after each update: the first batch had the initial cap
    assert curve["guard_fraction"].tolist() == [0.5, 0.25]
    assert parse_reference_log("nothing printed yet\n").empty


@pytest.mark.parametrize(
    ("fractions", "expected"),
    [([0.9, 0.8, 0.7], 1), ([0.9, 0.1, 0.6, 0.5], 3), ([0.9, 0.9, 0.4], None), ([], None), ([0.2, 0.5], 2)],
)
def test_commit_update_is_the_first_update_that_stays_on_the_guard_route(fractions: list, expected: int | None) -> None:
    assert commit_update(fractions) == expected


def test_summarise_and_table() -> None:
    curve = pd.DataFrame({"update": range(1, 13), "env_steps": np.arange(1, 13) * 10000, "n_episodes": 70,
                          "batch_cvar": [-100.0, -90.0] + [-60.0] * 10, "cap": -151.0,
                          "guard_fraction": [0.3, 0.6] + [0.9] * 10})  # fmt: skip
    row = summarise(curve)
    assert row["last10_batch_cvar"] == -60.0 and not row["guard_avoiding"]
    assert row["committed_update"] == 2 and row["committed_env_steps"] == 20000
    assert row["last10_guard_fraction"] == pytest.approx(0.9) and row["n_updates"] == 12
    safe = summarise(curve.assign(batch_cvar=-5.0, guard_fraction=0.0))
    assert safe["guard_avoiding"] and safe["committed_update"] is None
    summary = pd.DataFrame([{"side": "reference", "guard": "paper", "seed": 0, "status": "done", **row},
                            {"side": "reference", "guard": "paper", "seed": 1, "status": "unfinished", **safe}])  # fmt: skip
    text = table(summary)
    assert row["early_peak_guard_fraction"] == 0.9 and row["early_peak_update"] == 3  # the first of the highest
    assert "| paper | paper's code | 2 (1) | 1/2 (3) | 1/2 | 1/2 (2: 20k) | -60.0 -5.0 (at 120k) | -32.50 |" in text
    assert not math.isnan(row["final_cap"])


def test_both_sides_run_the_same_row_on_the_same_variant(tmp_path: Path) -> None:
    ours = our_command("reference", 7, tmp_path)
    assert ours[ours.index("--algo") + 1] == "capped_ppo" and ours[ours.index("--seed") + 1] == "7"
    assert ours[ours.index("--env-kwargs") + 1 : ours.index("-params")] == [
        "penalty_steps:32", "guard_prob:0.05", "fixed_guard_cost:64.0"]  # fmt: skip
    assert "--env-kwargs" not in our_command("paper", 7, tmp_path)
    theirs = reference_command("paper", 7, tmp_path, "py")
    assert "policy.seed=7" in theirs and "cap_alpha=0.05" in theirs and "cap_tau=0.2" in theirs
    assert f"minimum_return_cap={-151 / 256}" in theirs and f"initial_return_cap={-151 / 256}" in theirs
    assert {"env.guard_prob=0.2", "env.rand_cost=True", "env.guard_cost=2", "env.deduction_limit=161"} <= set(theirs)
    assert not any(item.startswith("env.") and "=" in item for item in reference_command("reference", 7, tmp_path))


def test_our_side_is_pinned_to_the_same_appendix_row_as_the_reference_command(tmp_path: Path) -> None:
    ours = our_command("paper", 7, tmp_path)
    assert REPO_ROOT / ours[ours.index("--conf-file") + 1] == OUR_ROW
    row = yaml.safe_load(OUR_ROW.read_text())[ENV_ID]
    theirs = dict(item.split("=", 1) for item in reference_command("paper", 7, tmp_path) if "=" in item)
    assert row["n_envs"] * row["n_steps"] == int(theirs["policy.frames_per_batch"])
    assert row["n_epochs"] == int(theirs["policy.epochs_per_batch"])
    assert row["batch_size"] == int(theirs["policy.sub_batch_size"])
    assert row["learning_rate"] == float(theirs["policy.lr"]) and row["ent_coef"] == float(theirs["policy.entropy_eps"])
    assert row["n_timesteps"] == float(theirs["num_steps"]) and row["cvar_alpha"] == float(theirs["cap_alpha"])
    assert row["cap_eta"] == float(theirs["cap_tau"])
    assert row["min_cap"] == float(theirs["minimum_return_cap"]) * REFERENCE_SCALE
    assert set(row) & {"training_options", "vf_coef", "target_kl", "callback", "initial_cap"} == set()  # nothing added


def test_collect_reads_both_sides_and_keeps_recorded_runs_whose_folders_are_elsewhere(tmp_path: Path) -> None:
    from benchmarks.anchor import collect, run_dir

    ours = run_dir("ours", "paper", 3, tmp_path)
    ours.mkdir(parents=True)
    updates = pd.DataFrame({"update": [1, 2], "env_steps": [10000, 20000], "n_episodes": [70, 71],
                            "batch_cvar": [-90.0, -8.0], "cap": [-151.0, -120.0], "guard_fraction": [0.5, 0.1]})  # fmt: skip
    updates.to_csv(ours / "updates.csv", index=False)
    (ours / "done.json").write_text('{"cpu_time_s": 12.5}')
    theirs = run_dir("reference", "paper", 3, tmp_path)
    theirs.mkdir(parents=True)
    (theirs / "train.log").write_text(_LOG)
    summary, curves = collect(tmp_path)
    # The paper's code first, as in the table.
    assert summary[["side", "seed", "status"]].values.tolist() == [["reference", 3, "unfinished"], ["ours", 3, "done"]]
    assert summary["cpu_time_s"].iloc[1] == 12.5 and len(curves) == 4
    old = summary.assign(seed=[3, 8], last10_batch_cvar=[-2.0, -1.0])  # ours' seed 8 ran elsewhere; seed 3 is here again
    merged, merged_curves = collect(tmp_path, (old, curves.assign(seed=[3, 3, 8, 8])))
    assert sorted(zip(merged["side"], merged["seed"], strict=True)) == [("ours", 3), ("ours", 8), ("reference", 3)]
    assert merged.set_index(["side", "seed"]).loc[("reference", 3), "last10_batch_cvar"] == pytest.approx(-26.125)
    assert len(merged_curves) == 6


def test_report_gives_both_commands_the_table_and_every_run() -> None:
    from benchmarks.anchor import report

    curve = pd.DataFrame({"update": [1, 2], "env_steps": [10000, 20000], "n_episodes": 70, "batch_cvar": [-60.0, -6.0],
                          "cap": -151.0, "guard_fraction": [0.6, 0.0]})  # fmt: skip
    summary = pd.DataFrame([{"side": side, "guard": "reference", "seed": 4, "status": "done", **summarise(curve),
                             "cpu_time_s": 99.0} for side in ("reference", "ours")])  # fmt: skip
    text = report(summary)
    assert text.startswith("# The anchor")
    assert "python -m rl_zoo3.train --algo capped_ppo --env CappedGuardedMaze-v0" in text
    assert "main.py env=guarded_maze_cesor" in text and "cap_tau=0.2" in text
    assert table(summary).rstrip("\n") in text
    assert text.count("| reference | ") == 4  # two lines of the side-by-side table, two runs
    assert "| reference | paper's code | 4 | done | 2 | 0.60 (1) | -33.00 | 0.30 | — | -151.0 | 99 |" in text


def test_shipped_row_gives_each_guards_screen_and_latest_block() -> None:
    screens = pd.DataFrame({"arm": ["reference_update_maze_unmasked"] * 2 + ["other"], "seed": [0, 1, 0],
                            "last10_batch_cvar": [-7.0, -30.0, -5.0], "success": [True, False, True]})  # fmt: skip
    evaluation = pd.DataFrame({
        "row": ["maze_paper_guard"] * 3 + ["maze_reference_guard"], "block": [1000, 2000, 2000, 1000],
        "seed": [1000, 2000, 2001, 1000], "status": ["done", "done", "unfinished", "done"],
        "last10_batch_cvar": [-50.0, -8.0, -9.0, -6.0], "success": [False, True, True, True],
    })  # fmt: skip
    lines = shipped_row(screens, evaluation)
    assert "| paper | screen `reference_update_maze_unmasked` (selection) | 0-1 | 1/2 | -7.0 -30.0 | -18.50 |" in lines
    assert "| paper | block 2000 of `maze_paper_guard` | 2000-2000 | 1/1 | -8.0 | -8.00 |" in lines  # the latest, done
    assert "| reference | block 1000 of `maze_reference_guard` | 1000-1000 | 1/1 | -6.0 | -6.00 |" in lines
    assert sum(line.startswith("| paper |") for line in lines) == 2  # the other arm's run is not shown
    assert shipped_row(screens.iloc[2:], evaluation.iloc[:0]) == []
