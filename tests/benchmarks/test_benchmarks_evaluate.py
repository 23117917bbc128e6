"""benchmarks.evaluation.blocks: fresh-seed blocks (selection seeds refused, rows frozen per block), the headline table."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmarks import paths
from benchmarks.analysis.stats import wilson_interval
from benchmarks.evaluation import blocks
from benchmarks.evaluation import collect as evaluation_collect
from benchmarks.evaluation import rows as evaluation_rows
from benchmarks.evaluation import table as evaluation_table
from benchmarks.runner import run as run_module


@pytest.mark.parametrize(
    ("successes", "n", "expected"),
    # Independent values: the Wilson score interval, z = 1.959964, computed by hand from its closed form.
    [(9, 10, (0.5958, 0.9821)), (0, 10, (0.0, 0.2775)), (10, 10, (0.7225, 1.0)), (3, 10, (0.1078, 0.6032))],
)
def test_wilson_interval_matches_known_values(successes: int, n: int, expected: tuple[float, float]) -> None:
    low, high = wilson_interval(successes, n)
    assert low == pytest.approx(expected[0], abs=1e-4)
    assert high == pytest.approx(expected[1], abs=1e-4)
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


def test_blocks_start_at_multiples_of_1000_and_never_on_selection_seeds() -> None:
    assert blocks.block_seeds(2000) == list(range(2000, 2010))
    assert blocks.block_seeds(1000, 12) == list(range(1000, 1012))
    for bad in (0, 999, 1500):
        with pytest.raises(ValueError, match="block must be a multiple of 1000"):
            blocks.block_seeds(bad)
    with pytest.raises(ValueError, match="size must be in"):
        blocks.block_seeds(1000, 5)


def test_row_hash_ignores_key_order_and_sees_every_value() -> None:
    assert blocks.row_hash({"a": 1, "b": [1, 2]}) == blocks.row_hash({"b": [1, 2], "a": 1})
    assert blocks.row_hash({"a": 1, "b": [1, 2]}) != blocks.row_hash({"a": 1, "b": [1, 3]})


def test_a_block_freezes_its_row(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    row = evaluation_rows.ROWS["discrete_maze_masked"]
    yaml_row = {"cap_eta": 1.0, "n_timesteps": 100000}
    monkeypatch.setattr(blocks, "yaml_rows", lambda algo: {row.env: dict(yaml_row)})
    monkeypatch.setattr(blocks, "BLOCKS_DIR", tmp_path / "blocks")
    manifest = tmp_path / "blocks.json"
    entry = blocks.start_block(row, None, path=manifest)
    assert entry["block"] == 1000 and entry["seeds"] == list(range(1000, 1010))
    assert json.loads(manifest.read_text())["blocks"][0]["yaml_row"] == yaml_row
    # Unfinished: asking again resumes the same block, with the same row.
    assert blocks.start_block(row, None, path=manifest)["block"] == 1000
    # The row changes: resuming its block is refused, and the error names the next block.
    yaml_row["cap_eta"] = 0.2
    with pytest.raises(ValueError, match=r"has changed since block 1000 started.*next unused block \(2000\)"):
        blocks.start_block(row, 1000, path=manifest)
    with pytest.raises(ValueError, match=r"changed while its block 1000 is unfinished.*--block 2000"):
        blocks.start_block(row, None, path=manifest)
    # The revised row on its own block; the manifest keeps both.
    assert blocks.start_block(row, 2000, path=manifest)["block"] == 2000
    # The same row again: its block, not a new one.
    assert blocks.start_block(row, None, path=manifest)["block"] == 2000
    assert [e["block"] for e in blocks.read_manifest(manifest)] == [1000, 2000]
    assert blocks.next_block(row.name, blocks.read_manifest(manifest)) == 3000
    # Once the latest block is finished, a revised row gets the next unused block without being asked.
    monkeypatch.setattr(blocks, "is_done", lambda run, runs_dir: True)
    yaml_row["cap_eta"] = 0.5
    assert blocks.start_block(row, None, path=manifest)["block"] == 3000
    with pytest.raises(ValueError, match="seeds below it are for selection"):
        blocks.start_block(row, 0, path=manifest)


def _evaluation(row: str, values: list[float], block: int = 1000, not_run: int = 0) -> pd.DataFrame:
    threshold = evaluation_rows.ROWS[row].threshold
    done = [{"row": row, "block": block, "seed": block + i, "status": "done", "last10_batch_cvar": v,
             "success": v >= threshold, "exact_cvar_final": np.nan, "exact_cvar_best_model": np.nan}
            for i, v in enumerate(values)]  # fmt: skip
    missing = [{"row": row, "block": block, "seed": block + len(values) + i, "status": "not run"} for i in range(not_run)]
    return pd.DataFrame(done + missing)


def test_headline_uses_the_latest_block_and_the_rows_target() -> None:
    manifest = [{"row": "discrete_maze_masked", "block": 1000}, {"row": "discrete_maze_masked", "block": 2000}]
    old = _evaluation("discrete_maze_masked", [-40.0] * 10)
    new = _evaluation("discrete_maze_masked", [-4.0] * 9 + [-38.0], block=2000)
    table = evaluation_table.summarise(pd.concat([old, new]), manifest)
    (row,) = table.itertuples()
    assert (row.block, row.successes, row.n, row.target_met, row.blocks_used) == (2000, 9, 10, "yes", "1000 2000")
    assert row.mean == pytest.approx(np.mean([-4.0] * 9 + [-38.0]))
    assert (row.wilson_low, row.wilson_high) == pytest.approx((0.5958, 0.9821), abs=1e-4)
    eight = _evaluation("discrete_maze_masked", [-4.0] * 8 + [-38.0] * 2)
    assert evaluation_table.summarise(eight, manifest[:1]).target_met[0] == "no"
    unfinished = _evaluation("discrete_maze_masked", [-4.0] * 9, not_run=1)
    summary = evaluation_table.summarise(unfinished, manifest[:1])
    assert summary.target_met[0] == "(block unfinished)" and summary.runs_done[0] == "9/10"


def test_every_block_of_a_row_is_judged_and_listed() -> None:
    manifest = [{"row": "discrete_maze_masked", "block": 1000, "yaml_hash": "aaa"},
                {"row": "discrete_maze_masked", "block": 2000, "yaml_hash": "bbb"},
                {"row": "discrete_maze_masked_ppo", "block": 1000, "yaml_hash": "ccc"}]  # fmt: skip
    runs = pd.concat([_evaluation("discrete_maze_masked", [-40.0] * 10),
                      _evaluation("discrete_maze_masked", [-4.0] * 9 + [-38.0], block=2000),
                      _evaluation("discrete_maze_masked_ppo", [-38.0] * 5)])  # fmt: skip
    history = evaluation_table.summarise(runs, manifest, every_block=True)
    assert list(zip(history.row, history.block, history.successes, history.target_met, strict=True)) == [
        ("discrete_maze_masked", 1000, 0, "no"), ("discrete_maze_masked", 2000, 9, "yes"),
        ("discrete_maze_masked_ppo", 1000, 0, "n/a (a figure's line)")]  # fmt: skip
    # The latest-block table is the history's last line of each row.
    latest = evaluation_table.summarise(runs, manifest)
    assert latest.drop(columns="yaml_hash").equals(history.iloc[[1, 2]].reset_index(drop=True).drop(columns="yaml_hash"))
    assert evaluation_table.latest_of(history).equals(latest)
    lines = evaluation_table.history_markdown(history)
    body = [line for line in lines if line.startswith("| discrete")]  # a figure's line is left out
    assert body == ["| discrete_maze_masked | 1000 (10/10 done) | `aaa` | 0/10 | -40.00 ± 0.00 | " + " ".join(
        ["-40.00"] * 10) + " |  | no |", "| discrete_maze_masked | 2000 (10/10 done) | `bbb` | 9/10 | -7.40 ± 7.69 | "
        + " ".join(["-4.00"] * 9 + ["-38.00"]) + " |  | yes |"]  # fmt: skip


def test_a_mean_target_is_checked_beside_the_fraction() -> None:
    manifest = [{"row": "betting_088", "block": 1000}]
    exact = {"exact_cvar_final": 22.0}  # the exact target met, so that only the batch target decides
    every_seed_above_17 = [20.0] * 10  # all >= 17, but the mean is below 20.5
    summarise = evaluation_table.summarise
    assert summarise(_evaluation("betting_088", every_seed_above_17).assign(**exact), manifest).target_met[0] == "no"
    assert summarise(_evaluation("betting_088", [21.0] * 10).assign(**exact), manifest).target_met[0] == "yes"
    one_below_17 = [21.5] * 9 + [16.0]
    assert summarise(_evaluation("betting_088", one_below_17).assign(**exact), manifest).target_met[0] == "no"


def test_the_betting_rows_exact_target_every_seed_and_the_mean() -> None:
    # Issue 44's target on the exact CVaR of the final policies: mean >= 21.5 and every seed >= 20.5 at p = 0.88.
    manifest = [{"row": "betting_088", "block": 1000}]
    runs = _evaluation("betting_088", [21.0] * 10)  # the batch target met

    def verdict(exact: list[float]) -> str:
        return evaluation_table.summarise(runs.assign(exact_cvar_final=exact), manifest).target_met[0]

    assert verdict([21.6] * 10) == "yes"
    assert verdict([21.4] * 10) == "no"  # every seed >= 20.5, the mean below 21.5
    assert verdict([22.5] * 9 + [20.4]) == "no"  # the mean 22.29, one seed below 20.5
    assert verdict([21.6] * 9 + [np.nan]) == "no"  # a run without its exact value cannot meet it
    # A row without an exact target is judged on the batch CVaR alone, and only an exact env may have one.
    assert evaluation_rows.ROWS["discrete_maze_masked"].exact_min_mean is None
    with pytest.raises(ValueError, match="exact target needs an env with an exact solver"):
        evaluation_rows.EvalRow("x", "CappedGuardedMaze-v0", "capped_ppo", 0.0, ">= 0", ">= 9/10", exact_min_mean=1.0)


def test_the_headline_gives_the_exact_cvar_of_the_final_greedy_and_best_models() -> None:
    manifest = [{"row": "betting", "block": 1000}]
    runs = _evaluation("betting", [4.0] * 10).assign(exact_cvar_final=[4.0, 5.0] * 5, exact_cvar_best_model=3.5)
    # Blocks collected before the greedy column: a dash, where its other two means stay.
    line = evaluation_table.headline_markdown(evaluation_table.summarise(runs, manifest))[-1]
    assert line.startswith("| betting |") and "| 4.50 / — / 3.50 |" in line
    greedy = runs.assign(exact_cvar_greedy=[6.0] * 9 + [np.nan])
    line = evaluation_table.headline_markdown(evaluation_table.summarise(greedy, manifest))[-1]
    assert "| 4.50 / 6.00 / 3.50 |" in line


def test_every_row_names_a_shipped_yaml_row() -> None:
    for row in evaluation_rows.ROWS.values():
        assert row.env in run_module.yaml_rows(row.algo), f"{row.name}: hyperparams/{row.algo}.yml has no {row.env}"


@pytest.mark.slow
def test_a_short_block_runs_resumably_and_is_collected(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Ten 2,000-step discrete-maze runs through the command line a user types, then the tables.
    monkeypatch.setattr(blocks, "BLOCKS_DIR", tmp_path / "blocks")
    monkeypatch.setattr(blocks, "MANIFEST", tmp_path / "results" / "blocks.json")
    assert blocks.main(["run", "--rows", "discrete_maze_masked", "-n", "2000", "--workers", "2"]) == 0
    assert blocks.main(["run", "--rows", "discrete_maze_masked", "-n", "2000"]) == 0  # all done: nothing to rerun
    table = blocks.write_outputs(tmp_path / "results")
    evaluation = pd.read_csv(tmp_path / "results" / "evaluation.csv")
    assert list(evaluation["seed"]) == list(range(1000, 1010)) and set(evaluation["status"]) == {"done"}
    assert (evaluation["env_steps"] == 2000).all()
    curves = pd.read_csv(tmp_path / "results" / "evaluation_curves.csv")
    assert len(curves) == 10 * 2  # 2 updates of 1,000 steps per run
    assert table.runs_done[0] == "10/10" and "discrete_maze_masked" in (tmp_path / "results" / "evaluation.md").read_text()


def test_results_md_headline_is_the_evaluation_table(tmp_path: Path) -> None:
    from benchmarks.analysis.report import write_results_md

    manifest = [{"row": "discrete_maze_masked", "block": 1000}]
    table = evaluation_table.summarise(_evaluation("discrete_maze_masked", [-4.0] * 9 + [-38.0]), manifest)
    (tmp_path / "results").mkdir()
    lines = ["# t", "", "<!-- g -->", "", *evaluation_table.headline_markdown(table)]
    (tmp_path / "results" / "evaluation.md").write_text("\n".join(lines))
    summary = pd.read_csv(Path(paths.RESULTS_DIR) / "summary.csv")
    write_results_md(summary, pd.DataFrame(), [], [], tmp_path / "RESULTS.md")
    text = (tmp_path / "RESULTS.md").read_text()
    headline = text.index("## Headline: fresh-seed evaluation blocks")
    assert headline < text.index("| discrete_maze_masked |") < text.index("## Selection runs")
    assert "9/10 | 0.60-0.98 |" in text


def test_exact_cvar_reads_the_rows_env_kwargs_as_the_zoo_does(tmp_path: Path) -> None:
    # The betting game at win_prob 0.88, the kwargs given as on RL Zoo's command line ("0.88", a string).
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_cvar import CappedPPO
    from sb3_cvar.exact import return_distribution

    env = make_vec_env("CappedBetting-v0", n_envs=1, seed=0, env_kwargs={"win_prob": 0.88})
    model = CappedPPO("MlpPolicy", env, seed=0, n_steps=64, batch_size=64, policy_kwargs={"net_arch": [8]})
    model.save(tmp_path / "model.zip")
    value = evaluation_collect.exact_cvar("CappedBetting-v0", "capped_ppo", tmp_path / "model.zip", {"win_prob": "0.88"}, 0.2)
    assert value == pytest.approx(return_distribution("CappedBetting-v0", model, win_prob=0.88).cvar(0.2))
    assert value != pytest.approx(return_distribution("CappedBetting-v0", model, win_prob=0.8).cvar(0.2))
    greedy = evaluation_collect.exact_cvar(
        "CappedBetting-v0", "capped_ppo", tmp_path / "model.zip", {"win_prob": "0.88"}, 0.2, deterministic=True
    )
    assert greedy == pytest.approx(return_distribution("CappedBetting-v0", model, True, win_prob=0.88).cvar(0.2))
    assert greedy != pytest.approx(value)
    assert math.isnan(evaluation_collect.exact_cvar("CappedBetting-v0", "capped_ppo", tmp_path / "absent.zip", {}, 0.2))


@pytest.mark.slow
def test_a_block_runs_on_ray(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(blocks, "BLOCKS_DIR", tmp_path / "blocks")
    monkeypatch.setattr(blocks, "MANIFEST", tmp_path / "results" / "blocks.json")
    assert blocks.main(["run", "--rows", "discrete_maze", "-n", "1000", "--ray", "local"]) == 0
    evaluation, _ = blocks.collect(blocks.read_manifest())
    assert list(evaluation["seed"]) == list(range(1000, 1010)) and set(evaluation["status"]) == {"done"}


def test_runs_recorded_elsewhere_are_kept_and_not_rerun(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # A block half run on another machine: its folders are gone, the committed evaluation.csv holds its runs.
    row = evaluation_rows.ROWS["discrete_maze_masked"]
    monkeypatch.setattr(blocks, "BLOCKS_DIR", tmp_path / "blocks")
    monkeypatch.setattr(blocks, "RESULTS_DIR", tmp_path / "results")
    monkeypatch.setattr(blocks, "MANIFEST", tmp_path / "results" / "blocks.json")
    entry = blocks.start_block(row, None)
    recorded = _evaluation(row.name, [-4.0, -38.0]).assign(env=row.env, algo=row.algo)
    recorded.to_csv(tmp_path / "results" / "evaluation.csv", index=False)
    curves = pd.DataFrame({"row": row.name, "block": 1000, "seed": [1000, 1000, 1001], "update": [1, 2, 1],
                           "env_steps": [1000, 2000, 1000], "batch_cvar": [-9.0, -4.0, -38.0]})  # fmt: skip
    curves.to_csv(tmp_path / "results" / "evaluation_curves.csv", index=False)
    evaluation, kept = blocks.collect([entry], recorded=blocks.recorded_runs())
    assert list(evaluation["status"]) == ["done", "done"] + ["not run"] * 8
    assert list(evaluation["last10_batch_cvar"][:2]) == [-4.0, -38.0] and len(kept) == 3
    ran: list[int] = []
    monkeypatch.setattr(blocks, "run_one", lambda run, *args: ran.append(run.seed) or {"returncode": 0, "wall_time_s": 0})
    assert blocks.main(["run", "--rows", row.name, "--workers", "1"]) == 0
    assert sorted(ran) == list(range(1002, 1010))  # the recorded seeds are not run again


def test_a_recorded_source_is_trained_again_and_must_be_its_record(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # MIX starts from the same seed's risk-neutral PPO. On a fresh clone that PPO's block is recorded but its models are
    # not here: they are trained again, and a MIX run starts only from a rebuild that is the recorded run.
    mix = evaluation_rows.ROWS["lunar_lander_mix"]
    source = mix.start_from
    assert source is not None
    monkeypatch.setattr(blocks, "BLOCKS_DIR", tmp_path / "blocks")
    monkeypatch.setattr(blocks, "RESULTS_DIR", tmp_path / "results")
    monkeypatch.setattr(blocks, "MANIFEST", tmp_path / "results" / "blocks.json")
    blocks.start_block(source, None)
    _evaluation(source.name, [170.0] * 5).assign(env=source.env, algo=source.algo).to_csv(
        tmp_path / "results" / "evaluation.csv", index=False
    )

    def finish(run: object) -> None:
        folder = run.directory(tmp_path / "blocks")  # type: ignore[attr-defined]
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "done.json").write_text(json.dumps({"returncode": 0}))

    finish(source.run(1004))  # trained here before: not trained again, but checked like the others
    ran: list[tuple[str, int]] = []

    def run_one(run: object, *args: object) -> dict:
        ran.append(("mix" if run.start_from is not None else "ppo", run.seed))  # type: ignore[attr-defined]
        finish(run)
        return {"returncode": 0, "wall_time_s": 0}

    checked: list[int] = []
    monkeypatch.setattr(blocks, "run_one", run_one)
    matches = lambda row, entry, seed, *rest: checked.append(seed) or seed != 1001  # noqa: E731
    monkeypatch.setattr(blocks, "rebuilt_matches", matches)
    assert blocks.main(["run", "--rows", mix.name, "--workers", "1"]) == 1  # one MIX run could not start
    assert ran == [("ppo", 1000), ("ppo", 1001), ("ppo", 1002), ("ppo", 1003)] + [("mix", s) for s in (1000, 1002, 1003, 1004)]
    assert sorted(checked) == list(range(1000, 1005))
    folder = source.run(1001).directory(tmp_path / "blocks")
    assert (folder / "done.rebuild_differs.json").exists() and not (folder / "done.json").exists()  # the record stays


@pytest.mark.parametrize("algo", ["ppo_mask", "maskable_cvar_pg"])
def test_exact_cvar_scores_the_baselines_saved_models_too(tmp_path: Path, algo: str) -> None:
    # The vehicle's baseline lines (issue 28) are scored exactly like Return Capping's.
    from rl_zoo3.utils import ALGOS
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_cvar.exact import return_distribution

    env = make_vec_env("CappedAutonomousVehicle-v0", n_envs=1, seed=0)
    kwargs = {"n_steps": 64, "batch_size": 64} if "pg" not in algo else {"n_steps": 64}
    model = ALGOS[algo]("MlpPolicy", env, seed=0, policy_kwargs={"net_arch": [8]}, **kwargs)
    model.save(tmp_path / "model.zip")
    value = evaluation_collect.exact_cvar("CappedAutonomousVehicle-v0", algo, tmp_path / "model.zip", {}, 0.05)
    assert value == pytest.approx(return_distribution("CappedAutonomousVehicle-v0", model).cvar(0.05))


def test_blocks_started_at_once_are_all_recorded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Two `run` commands started together each write blocks.json; neither entry may be lost.
    from concurrent.futures import ThreadPoolExecutor

    monkeypatch.setattr(blocks, "BLOCKS_DIR", tmp_path / "blocks")
    manifest = tmp_path / "blocks.json"
    original = blocks.read_manifest
    monkeypatch.setattr(blocks, "read_manifest", lambda path=None: (time.sleep(0.05), original(path))[1])
    names = ["discrete_maze_masked", "discrete_maze", "vehicle_masked", "lunar_lander"]
    with ThreadPoolExecutor(max_workers=4) as pool:
        list(pool.map(lambda name: blocks.start_block(evaluation_rows.ROWS[name], None, path=manifest), names))
    assert sorted(entry["row"] for entry in original(manifest)) == sorted(names)


def test_collect_reuses_a_recorded_exact_cvar_and_solves_a_changed_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The exact solve of a betting model costs tens of CPU seconds: `collect` takes it from the recorded row of the
    # same run, and solves again only when the run's logs no longer match that row.
    row = evaluation_rows.ROWS["betting"]
    entry = {"row": row.name, "block": 1000, "seeds": [1000, 1001], "yaml_hash": "abc"}
    for seed in entry["seeds"]:
        folder = row.run(seed).directory(tmp_path)
        folder.mkdir(parents=True)
        (folder / "done.json").write_text(json.dumps({"cpu_time_s": 1.0}))
    last10 = {1000: 4.07, 1001: 3.95}

    class Logs:
        def __init__(self, folder: Path, *args: object) -> None:
            self.seed, self.zoo_dir = args[3], folder

    def analysed(logs: Logs) -> tuple[dict, pd.DataFrame]:
        summary = {"env_steps": 1000, "last10_batch_cvar": last10[logs.seed], "final_batch_cvar": 0.0, "optimum": 8.0}
        return summary, pd.DataFrame({"seed": [logs.seed], "update": [1], "env_steps": [1000], "batch_cvar": [0.0]})

    solved: list[tuple[str, bool]] = []
    monkeypatch.setattr(evaluation_collect, "is_done", lambda run, runs_dir: True)
    monkeypatch.setattr(evaluation_collect, "RunLogs", Logs)
    monkeypatch.setattr(evaluation_collect, "analyse_run", analysed)
    monkeypatch.setattr(evaluation_collect, "exact_cvar", lambda *args: solved.append((args[2].name, args[5])) or 1.5)
    recorded = pd.DataFrame({"row": row.name, "block": 1000, "seed": [1000, 1001], "yaml_hash": "abc",
                             "env_steps": 1000, "last10_batch_cvar": [4.07, 3.0], "status": "done",
                             "exact_cvar_final": [4.5, 2.5], "exact_cvar_greedy": [4.9, 2.9],
                             "exact_cvar_best_model": [4.6, 2.6], "cpu_time_s": [7.0, 8.0]})  # fmt: skip
    evaluation, _ = evaluation_collect.collect([entry], tmp_path, (recorded, pd.DataFrame()))
    assert list(evaluation["exact_cvar_final"]) == [4.5, 1.5] and list(evaluation["exact_cvar_best_model"]) == [4.6, 1.5]
    assert list(evaluation["exact_cvar_greedy"]) == [4.9, 1.5]
    assert list(evaluation["cpu_time_s"]) == [7.0, 1.0]  # the same run keeps its first training's CPU time
    # seed 1001's logs differ from its recorded row: its three values solved (the final model twice: stochastic and
    # greedy, and the best model), seed 1000's none
    assert sorted(solved) == [("CappedBetting-v0.zip", False), ("CappedBetting-v0.zip", True), ("best_model.zip", False)]
    solved.clear()
    evaluation_collect.collect([{**entry, "yaml_hash": "new"}], tmp_path, (recorded, pd.DataFrame()))
    assert len(solved) == 6  # another frozen row: nothing reused
    solved.clear()
    # A row recorded before the greedy column (NaN there): only the greedy value is solved.
    evaluation, _ = evaluation_collect.collect(
        [entry], tmp_path, (recorded.assign(exact_cvar_greedy=[math.nan, 2.9]), pd.DataFrame())
    )
    assert ("CappedBetting-v0.zip", True) in solved and len(solved) == 4 and evaluation["exact_cvar_final"].iloc[0] == 4.5


def test_plan_counts_the_runs_left_and_prices_them_from_recorded_cpu_time() -> None:
    from benchmarks.evaluation.plan import budget, remaining, remaining_markdown
    from benchmarks.evaluation.rows import ROWS

    def record(row: str, block: int, seed: int, cpu: float, steps: float, status: str = "done") -> dict:
        return {"row": row, "env": ROWS[row].env, "algo": ROWS[row].algo, "block": block, "seed": seed,
                "status": status, "cpu_time_s": cpu, "env_steps": steps}  # fmt: skip

    manifest = [{"row": "lunar_lander", "block": 1000, "seeds": list(range(1000, 1010))},
                {"row": "lunar_lander", "block": 2000, "seeds": list(range(2000, 2010))},
                {"row": "discrete_maze_masked", "block": 1000, "seeds": list(range(1000, 1010))}]  # fmt: skip
    runs = [record("lunar_lander", 2000, seed, cpu, 1.5e6) for seed, cpu in ((2000, 300.0), (2001, 600.0), (2002, 450.0))]
    runs += [record("lunar_lander", 2000, 2003, np.nan, np.nan, "not run")]
    runs += [record("lunar_lander", 1000, seed, 500.0, 1.5e6) for seed in range(1000, 1010)]  # an old block prices too
    runs += [record("discrete_maze_masked", 1000, seed, 130.0, 1e5) for seed in range(1000, 1010)]
    # Selection runs price only the pairs no block has run: MIX has none; Lunar Lander's Return Capping ignores its.
    selection = pd.DataFrame({"env": ["CappedLunarLander-v0"] * 3, "algo": ["mix_cvar_pg", "mix_cvar_pg", "capped_ppo"],
                              "steps_per_cpu_s": [1000.0, 3000.0, 1.0]})  # fmt: skip
    plan = remaining(manifest, pd.DataFrame(runs), selection).set_index("row")
    mix = plan.loc["lunar_lander_mix"]
    assert mix["priced_from"] == "selection runs"
    assert mix["cpu_s_per_run"] == pytest.approx(np.median([1 / 1000.0, 1 / 3000.0]) * budget(ROWS["lunar_lander_mix"]))
    assert "(rough: from selection runs" in "\n".join(remaining_markdown(plan.reset_index()))
    plan = remaining(manifest, pd.DataFrame(runs)).set_index("row")

    assert "discrete_maze_masked" not in plan.index  # its block is finished
    lander = plan.loc["lunar_lander"]
    assert (lander["block"], lander["runs_left"]) == (2000, 7)  # the latest block; a 'not run' seed is left
    # The median CPU s per env step over the recorded runs of (env, algo), times the row's budget.
    rate = np.median([300.0, 600.0, 450.0] + [500.0] * 10) / 1.5e6
    assert budget(ROWS["lunar_lander"]) == 1_500_000
    assert lander["cpu_s_per_run"] == pytest.approx(rate * 1.5e6)
    assert lander["cpu_s_left"] == pytest.approx(7 * rate * 1.5e6) and lander["priced_from"] == "blocks"
    # Same env and algorithm, its own budget: the offset line runs 1.1M steps.
    assert budget(ROWS["lunar_lander_offset"]) == 1_100_000
    assert plan.loc["lunar_lander_offset", "cpu_s_per_run"] == pytest.approx(rate * 1.1e6)
    assert plan.loc["lunar_lander_offset", "runs_left"] == ROWS["lunar_lander_offset"].block_size
    assert math.isnan(plan.loc["lunar_lander_mix", "cpu_s_per_run"])  # no MIX run recorded: no estimate
    text = remaining_markdown(plan.reset_index())
    assert "lunar_lander_mix (CappedLunarLander-v0 mix_cvar_pg, no block yet): 5 runs left; no recorded run" in "\n".join(text)
    assert text[-1].startswith(f"total: {int(plan['runs_left'].sum())} runs")
