"""benchmarks.studies.study: arms are valid RL Zoo -params, and the table counts the seeds at the env's target."""

from __future__ import annotations

import argparse
import ast
import hashlib
import inspect
import json
from pathlib import Path

import pandas as pd
import pytest
import yaml
from rl_zoo3.utils import StoreDict
from stable_baselines3 import PPO

from benchmarks.runner.run import yaml_rows
from benchmarks.studies.study import arm_params, config_mismatch, promote
from benchmarks.studies.study_arms import ARMS
from benchmarks.studies.study_report import (
    STUDY_COLUMNS,
    TARGETS,
    committed_collapse_section,
    committed_tables,
    markdown,
)
from sb3_cvar.capped_ppo import CapArguments
from sb3_cvar.common.training import TrainingOptions


def test_table_counts_seeds_at_target_and_ranks_arms_by_them() -> None:
    env = "CappedGuardedMazeDiscrete-v0"
    rows = [("sb3_default", s, v) for s, v in enumerate([-4.0, -40.0, -38.0])]
    rows += [("reference_floor_kl", s, v) for s, v in enumerate([-4.0, -4.3, -39.0])]
    summary = pd.DataFrame(
        [
            {"arm": arm, "env": env, "variant": "default", "algo": "capped_ppo", "seed": seed, "last10_batch_cvar": value}
            for arm, seed, value in rows
        ]
    )
    lines = [line for line in markdown(summary) if line.startswith("| ") and "arm" not in line]
    assert lines[0].startswith("| reference_floor_kl |") and "| 2/3 |" in lines[0]
    assert lines[1].startswith("| sb3_default |") and "| 1/3 |" in lines[1]
    assert TARGETS[env][0] == -4.4


def test_arm_params_name_real_constructor_arguments() -> None:
    known = {*inspect.signature(PPO).parameters, "training_options", "callback"}
    known |= set(CapArguments.defaults())
    known.add("n_timesteps")  # RL Zoo's budget key (a diagnosis arm's), which it takes out before the constructor
    for name, arm in ARMS.items():
        if arm.retired is not None:
            with pytest.raises(ValueError, match=f"arm {name} cannot be run again"):
                arm_params(arm)
            continue
        for item in arm_params(arm):
            key, _, value = item.partition(":")
            assert key in known, item
            if key == "training_options":
                TrainingOptions(**ast.literal_eval(value))


#: SHA-256 of the arms (names, order, descriptions, ``-params``) as JSON, ``{name: [purpose, params]}`` (the shape
#: the arms had before they were :class:`~benchmarks.studies.arms.Arm`). A refactor must not change it; adding or
#: changing an arm does, on purpose: then update it with the change.
ARMS_SHA256 = "a394d9ea1034ac60420b4aefbf38bf6f7fdc70e6599dedb80b6e8b61f9d1fe14"


def test_arms_are_unchanged() -> None:
    # Issue 43 wrote the arms in today's words (training_options items, entropy callbacks), then made each an Arm:
    # same 76 arms, in the same order (the one --arms all runs), with the same RL Zoo command for every run.
    record = {name: [arm.purpose, list(arm.params)] for name, arm in ARMS.items()}
    digest = hashlib.sha256(json.dumps(record, ensure_ascii=False).encode()).hexdigest()
    assert digest == ARMS_SHA256
    assert all(name == arm.name and arm.row is None and arm.algo is None for name, arm in ARMS.items())
    # The arms that name a setting the package no longer has (kept as the record, never run again).
    retired = {name for name, arm in ARMS.items() if arm.retired is not None}
    assert retired == {"rfk_ic_0_down_0.5_20k_late", "rfk_ic_0_down_0.5_300k", "eta_1_lin_lr_ep_10_5k_20k",
                       "eta_1_lin_lr_ep_10_5k_20k_100k"}  # fmt: skip


def test_every_arm_starts_from_sb3_training_whatever_the_yaml_row_sets() -> None:
    # RL Zoo's -params parser: later items win, so an arm's own items override SB3_TRAINING, and SB3_TRAINING
    # overrides a YAML row that ships training options.
    parser = argparse.ArgumentParser()
    parser.add_argument("-params", nargs="+", action=StoreDict, default={})
    # The items as a run passes them, on top of a row (the maze's ships training options, the betting row an entropy
    # schedule).
    maze = yaml_rows("maskable_capped_ppo")["CappedGuardedMaze-v0"]
    betting = yaml_rows("capped_ppo")["CappedBetting-v0"]
    assert maze["training_options"] and betting["callback"]

    def parsed(arm: str, row: dict) -> dict:
        return parser.parse_args(["-params", *arm_params(ARMS[arm])]).params

    for row in (maze, betting):
        plain = parsed("sb3_default", row)
        assert plain["training_options"] == TrainingOptions().as_dict()
        assert plain["target_kl"] is None and plain["vf_coef"] == 0.5 and "ortho_init" not in plain["policy_kwargs"]
        # The schedules too: an arm means the same whether or not the row ships one.
        assert plain["callback"] == []
        assert not set(plain) & set(TrainingOptions().as_dict())
    penalised = parsed("rfk_ic_0_down_0.5_sharpen_0.02_after_cvar_-20", betting)
    assert penalised["callback"] == [
        {"sb3_cvar.callbacks.EntropyCoefficientOnCVaR": {"levels": {-20: -0.02}, "start": 700000}}
    ]
    winner = parsed("reference_floor_kl", maze)
    assert winner["training_options"]["advantage_std_floor"] == 1.0 and winner["target_kl"] == 0.02
    assert "ortho_init=False" in winner["policy_kwargs"]


class _Run:
    """A finished study run as :func:`promote` sees it (RunLogs' fields it reads)."""

    def __init__(self, root: Path, config: dict) -> None:
        self.root, self._config = root, config

    def config(self) -> dict:
        return self._config


def test_config_mismatch_makes_implicit_defaults_explicit() -> None:
    row = {"n_steps": 250, "policy_kwargs": "dict(a=1,  b=2)"}
    config = {"n_steps": 250, "training_options": {"reward_scale": 1.0}, "vf_coef": 0.5, "policy_kwargs": "dict(a=1, b=2)"}
    assert config_mismatch(_Run(Path("x"), config), row) == {}  # type: ignore[arg-type]
    config = {"n_steps": 250, "training_options": {"reward_scale": 0.5}, "policy_kwargs": "dict(a=1, b=2)"}
    mismatch = config_mismatch(_Run(Path("x"), config), row)  # type: ignore[arg-type]
    sb3 = TrainingOptions().as_dict()
    assert mismatch == {"training_options": ({**sb3, "reward_scale": 0.5}, sb3)}


def _write_run(root: Path, env: str, algo: str, config: dict) -> None:
    zoo = root / algo / f"{env}_1" / env
    zoo.mkdir(parents=True)
    (zoo / "config.yml").write_text(yaml.dump(config))
    (root / "done.json").write_text(json.dumps({"returncode": 0}))


def test_promote_copies_only_runs_of_the_shipped_row(tmp_path: Path) -> None:
    env, algo = "CappedGuardedMazeDiscrete-v0", "capped_ppo"
    row = {"n_steps": 250, "training_options": {"reward_scale": 0.5}}
    study_dir, runs_dir = tmp_path / "study", tmp_path / "runs"
    _write_run(study_dir / "arm" / env / algo / "default" / "seed_0", env, algo, dict(row))
    _write_run(study_dir / "arm" / env / algo / "default" / "seed_1", env, algo, {"n_steps": 250})
    stale = runs_dir / env / algo / "default" / "seed_0"
    stale.mkdir(parents=True)
    (stale / "old.txt").write_text("old")
    written = promote("arm", [env], algo, runs_dir=runs_dir, study_dir=study_dir, rows={env: row})
    assert written == [stale]
    assert (stale / "done.json").is_file() and not (stale / "old.txt").exists()
    assert not (runs_dir / env / algo / "default" / "seed_1").exists()


def _study_row(arm: str, seed: int, value: float) -> dict:
    row = {column: 0.0 for column in STUDY_COLUMNS}
    return {**row, "arm": arm, "env": "E", "variant": "default", "algo": "a", "seed": seed, "last10_batch_cvar": value}


def test_committed_tables_extend_the_committed_study_with_the_runs_on_disk(tmp_path: Path) -> None:
    # A fresh clone has no runs: its session's runs must add to the committed rows, not replace the table.
    pd.DataFrame([_study_row("x", 0, 1.0), _study_row("x", 1, 2.0), _study_row("y", 0, 3.0)]).to_csv(
        tmp_path / "study.csv", index=False
    )
    curve = {"env": "E", "algo": "a", "variant": "default", "seed": 0, "update": 0, "batch_cvar": 1.0}
    pd.DataFrame([{**curve, "arm": "x"}]).to_csv(tmp_path / "study_curves.csv", index=False)
    on_disk = pd.DataFrame([{**_study_row("x", 1, 20.0), "not_a_study_column": 5}, _study_row("z", 0, 30.0)])
    curves = pd.DataFrame([{**curve, "arm": "z", "batch_cvar": 30.0}])
    summary, merged_curves, collapse_rows = committed_tables(tmp_path, on_disk, curves, pd.DataFrame())
    assert list(summary.columns) == STUDY_COLUMNS
    assert summary.set_index(["arm", "seed"])["last10_batch_cvar"].to_dict() == {
        ("x", 0): 1.0, ("x", 1): 20.0, ("y", 0): 3.0, ("z", 0): 30.0}  # fmt: skip
    assert merged_curves.set_index("arm")["batch_cvar"].to_dict() == {"x": 1.0, "z": 30.0}
    assert collapse_rows.empty


def test_committed_collapse_section_is_kept_when_its_runs_are_gone(tmp_path: Path) -> None:
    text = "# Study\n\n## E (default), a\n\n| row |\n\n## Where runs lose the optimal route (E)\n\n| arm |\n| x |\n"
    (tmp_path / "study.md").write_text(text)
    section = committed_collapse_section(tmp_path / "study.md")
    assert section == ["## Where runs lose the optimal route (E)", "", "| arm |", "| x |", ""]
    assert "\n".join(["# Study", *section]).endswith("| x |\n")
    (tmp_path / "none.md").write_text("# Study\n")
    assert committed_collapse_section(tmp_path / "none.md") == []


def test_betting_seeds_at_p_0_8_count_against_the_p_0_8_target() -> None:
    # The betting game's env target (20.5) is for p = 0.88; at the paper's p = 0.8 the paper code's run scored 3.75.
    rows = [{"arm": "eta_1", "env": "CappedBetting-v0", "variant": variant, "algo": "capped_ppo", "seed": seed,
             "last10_batch_cvar": value} for variant, values in (("default", [4.0, 3.0]), ("win_prob_0.88", [21.0, 4.0]))
            for seed, value in enumerate(values)]  # fmt: skip
    lines = markdown(pd.DataFrame(rows))
    counts = [line.split(" | ")[2] for line in lines if line.startswith("| eta_1 |")]
    assert counts == ["1/2", "1/2"]
    assert any("≥ 3.75 at p = 0.8" in line for line in lines) and any("≥ 20.5 at p = 0.88" in line for line in lines)


def test_study_writes_its_tables_after_every_finished_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # A machine stopped mid-study must lose only the runs in progress: with --update-results the committed tables are
    # rewritten after each finished run, not once at the end.
    import benchmarks.studies.study as study
    import benchmarks.studies.study_report as study_report

    pd.DataFrame([_study_row("x", 0, 1.0)]).to_csv(tmp_path / "study.csv", index=False)
    finished: list[pd.DataFrame] = []
    written: list[list[float]] = []

    def fake_run_one(run: object, *args: object) -> dict:
        finished.append(pd.DataFrame([_study_row("z", len(finished), 10.0 + len(finished))]))
        return {"returncode": 0, "wall_time_s": 1.0}

    def on_disk() -> tuple[pd.DataFrame, pd.DataFrame]:
        summary = pd.concat(finished) if finished else pd.DataFrame(columns=STUDY_COLUMNS)
        curve = {"env": "E", "algo": "a", "variant": "default", "update": 0, "batch_cvar": 1.0, "arm": "z"}
        return summary, pd.DataFrame([{**curve, "seed": seed} for seed in range(len(finished))] or [curve | {"seed": 9}])

    real_write = study.write_tables

    def recording_write(results_dir: Path, write: bool) -> str | None:
        text = real_write(results_dir, write)
        written.append(sorted(pd.read_csv(results_dir / "study.csv")["last10_batch_cvar"]))
        return text

    monkeypatch.setattr(study, "RESULTS_DIR", tmp_path)
    monkeypatch.setattr(study, "run_one", fake_run_one)
    monkeypatch.setattr(study, "is_done", lambda *args: False)
    # write_tables (benchmarks.studies.study_report) looks these up in its own module.
    monkeypatch.setattr(study_report, "RESULTS_DIR", tmp_path)
    monkeypatch.setattr(study_report, "study_tables", on_disk)
    monkeypatch.setattr(study_report, "collapses", lambda *args: pd.DataFrame())
    monkeypatch.setattr(study, "write_tables", recording_write)
    argv = ["--envs", "CappedBetting-v0", "--arms", "eta_1", "--seeds", "0", "1", "--workers", "1", "--update-results"]
    assert study.main(argv) == 0
    # After the first run (which may already see both: the worker does not wait for it), then once at the end, which
    # covers the last run; the committed row is kept throughout.
    assert len(written) == 2 and written[0] in ([1.0, 10.0], [1.0, 10.0, 11.0])
    assert written[1] == [1.0, 10.0, 11.0]
    assert (tmp_path / "study.md").read_text().startswith("#")
    # Without --update-results nothing is written.
    (tmp_path / "study.csv").unlink()
    pd.DataFrame([_study_row("x", 0, 1.0)]).to_csv(tmp_path / "study.csv", index=False)
    written.clear()
    finished.clear()
    assert study.main(argv[:-1]) == 0
    assert written == [[1.0]]


def test_seed_figure_panels_take_each_arm_and_guard_with_its_target_and_route_lines(tmp_path: Path) -> None:
    from benchmarks.analysis.figures import plot_seed_panels
    from benchmarks.studies.study_report import SEED_FIGURES, seed_figure_panels

    env, algo, arms, variants, ylim = SEED_FIGURES["study_CappedGuardedMaze-v0_seeds"]
    reference = "penalty_steps_32_guard_prob_0.05_fixed_guard_cost_64.0"
    rows = [
        {"arm": arm, "env": env, "algo": algo, "variant": variant, "seed": seed, "env_steps": step, "batch_cvar": -seed}
        for arm in (arms[0], "other_arm")
        for variant in ("default", reference)
        for seed in (0, 1, 2)
        for step in (10_000, 20_000)
    ]
    rows.append({**rows[0], "algo": "maskable_cvar_ppo", "seed": 7})  # another algorithm's run: not in the panels
    panels = seed_figure_panels(pd.DataFrame(rows), env, algo, arms, variants)
    assert [len(row) for row in panels] == [len(variants)] * len(arms)
    paper, ref = panels[0]
    assert sorted(paper.curves["seed"].unique()) == [0, 1, 2] and set(paper.curves["variant"]) == {"default"}
    assert set(ref.curves["variant"]) == {reference} and "3 seeds" in ref.title
    assert panels[1][0].curves.empty  # an arm without runs gets an empty panel
    # The study's target (-7) and the guard route's line: half the bound on a guard-route policy's CVaR (-65.4 at the
    # paper's guard, 11 - 64 = -53 at the reference code's fixed cost 64).
    lines = [{label: value for value, label in panel.lines} for panel in (paper, ref)]
    assert lines[0] == pytest.approx({"target": -7.0, "guard route below": -32.7}, abs=0.05)
    assert lines[1] == pytest.approx({"target": -7.0, "guard route below": -26.5})
    path = plot_seed_panels(panels, "t", tmp_path / "f.png", ylim=ylim)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="panels must be a non-empty grid"):
        plot_seed_panels([panels[0], panels[1][:1]], "t", tmp_path / "g.png")
