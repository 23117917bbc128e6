"""Reading the blocks' runs into the evaluation table: one row per run (``results/evaluation.csv``) and its curve.

``benchmarks.evaluation.blocks collect`` calls :func:`collect`; a run whose folder is not on this machine keeps the row the
committed ``evaluation.csv`` holds for it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from benchmarks.analysis.logs import RunLogs
from benchmarks.analysis.stats import ENV_ALPHA
from benchmarks.analysis.summary import analyse_run
from benchmarks.evaluation.rows import EXACT_ENVS, ROWS, EvalRow
from benchmarks.runner.run import is_done

__all__ = [
    "EXACT_COLUMNS",
    "collect",
    "exact_columns",
    "exact_cvar",
    "rebuilt_matches",
    "recorded_exact_of",
    "recorded_keys_of",
    "recorded_same_run",
    "type_value",
]


def recorded_keys_of(recorded: pd.DataFrame) -> set[tuple[str, int, int]]:
    """``(row, block, seed)`` of every run in a recorded ``evaluation.csv`` table."""
    if recorded.empty:
        return set()
    return {(str(r), int(b), int(s)) for r, b, s in zip(recorded["row"], recorded["block"], recorded["seed"], strict=True)}


def _of_run(frame: pd.DataFrame, row: str, block: int, seed: int) -> pd.DataFrame:
    """The lines of a recorded table (``evaluation.csv`` or its curves) that belong to one run of a block."""
    return frame[(frame["row"] == row) & (frame["block"] == block) & (frame["seed"] == seed)]


def recorded_same_run(recorded: pd.DataFrame, base: dict, summary: dict) -> dict | None:
    """
    The recorded ``evaluation.csv`` row of this same run, ``None`` if the record holds none.

    The same run: the same row, block, seed and frozen YAML (``yaml_hash``), and the same env steps and last-10
    batch CVaR read from its logs now, so a rerun that differs or a changed row is scored afresh. A run rebuilt here
    to give a dependent run its model (:func:`rebuilt_matches`) is the same run.

    :param recorded: The recorded ``evaluation.csv`` rows (may be empty).
    :param base: The run's ``row``, ``block``, ``seed`` and ``yaml_hash``.
    :param summary: The run's summary (``env_steps``, ``last10_batch_cvar``) from its logs.
    """
    needed = {"row", "block", "seed", "yaml_hash", "env_steps", "last10_batch_cvar"}
    if recorded.empty or not needed <= set(recorded.columns):
        return None
    same = _of_run(recorded, base["row"], base["block"], base["seed"])
    for _, old in same[same["yaml_hash"] == base["yaml_hash"]].iterrows():
        if int(old["env_steps"]) == int(summary["env_steps"]) and math.isclose(
            float(old["last10_batch_cvar"]), float(summary["last10_batch_cvar"]), rel_tol=1e-9, abs_tol=1e-9
        ):
            return old.to_dict()
    return None


#: The exact CVaR_α columns of a run on an env with a finite model: (saved model, greedy policy) of each.
EXACT_COLUMNS = {
    "exact_cvar_final": ("final", False),  # the final model's stochastic policy
    "exact_cvar_greedy": ("final", True),  # its greedy (mode) version: what a deterministic deployment gets
    "exact_cvar_best_model": ("best_model", False),  # RL Zoo's best_model.zip, stochastic
}


def recorded_exact_of(recorded: pd.DataFrame, base: dict, summary: dict) -> dict[str, float]:
    """
    The exact CVaRs (:data:`EXACT_COLUMNS`) a recorded ``evaluation.csv`` row already holds for this same run
    (:func:`recorded_same_run`): those it holds and that are not NaN. The exact solve of a betting model takes
    seconds; reusing it keeps ``collect`` cheap while blocks train.

    :param recorded: The recorded ``evaluation.csv`` rows (may be empty).
    :param base: The run's ``row``, ``block``, ``seed`` and ``yaml_hash``.
    :param summary: The run's summary (``env_steps``, ``last10_batch_cvar``) from its logs.
    :return: Column -> value, for the columns recorded.
    """
    old = recorded_same_run(recorded, base, summary)
    if old is None:
        return {}
    return {key: float(old[key]) for key in EXACT_COLUMNS if key in old and not pd.isna(old[key])}


def exact_columns(env: str, algo: str, zoo_dir: Path, env_kwargs: dict, alpha: float,
                  known: dict[str, float] | None = None) -> dict[str, float]:  # fmt: skip
    """
    Every column of :data:`EXACT_COLUMNS` for one finished run: ``known`` values as they are, the others computed
    from the run's saved models (NaN where the env has no finite model or the model file is absent).

    :param env: Env id.
    :param algo: RL Zoo algorithm name.
    :param zoo_dir: RL Zoo's save folder of the run.
    :param env_kwargs: The row's env keyword arguments (as RL Zoo's ``--env-kwargs`` strings or values).
    :param alpha: The CVaR level.
    :param known: Values already recorded.
    """
    known = known or {}
    files = {"final": zoo_dir / f"{env}.zip", "best_model": zoo_dir / "best_model.zip"}
    return {key: known[key] if key in known else exact_cvar(env, algo, files[model], env_kwargs, alpha, greedy)
            for key, (model, greedy) in EXACT_COLUMNS.items()}  # fmt: skip


def rebuilt_matches(row: EvalRow, entry: dict, seed: int, runs_dir: Path, recorded: pd.DataFrame) -> bool:
    """
    Whether a run trained again here, to give a dependent run (``start_from``) its model, is its recorded run: the
    same env steps and last-10 batch CVaR to the last bit (:func:`recorded_same_run`). A dependent run must start
    from the model the record describes; on another machine's floating point a rebuild can be another run.

    :param row: The rebuilt run's evaluation row.
    :param entry: Its block (``results/blocks.json``).
    :param seed: Its seed.
    :param runs_dir: Root of the blocks' runs.
    :param recorded: The recorded ``evaluation.csv`` rows.
    """
    run = row.run(seed)
    if not is_done(run, runs_dir):
        return False
    folder = run.directory(runs_dir)
    done = json.loads((folder / "done.json").read_text())
    analysed = analyse_run(RunLogs(folder, row.env, row.algo, run.variant, seed, done))
    base = {"row": row.name, "block": entry["block"], "seed": seed, "yaml_hash": entry["yaml_hash"]}
    return analysed is not None and recorded_same_run(recorded, base, analysed[0]) is not None


def exact_cvar(
    row_env: str, algo: str, model_path: Path, env_kwargs: dict, alpha: float, deterministic: bool = False
) -> float:
    """
    Exact CVaR_α of a saved model's policy (``sb3_cvar.exact.return_distribution``), NaN if absent.

    :param deterministic: The greedy (mode) policy instead of the stochastic one.
    """
    if row_env not in EXACT_ENVS or not model_path.is_file():
        return math.nan
    from sb3_contrib import MaskablePPO
    from stable_baselines3 import PPO

    import sb3_cvar
    from sb3_cvar.exact import return_distribution

    classes = {"capped_ppo": sb3_cvar.CappedPPO, "maskable_capped_ppo": sb3_cvar.MaskableCappedPPO,
               "cvar_ppo": sb3_cvar.CVaRPPO, "maskable_cvar_ppo": sb3_cvar.MaskableCVaRPPO, "cvar_pg": sb3_cvar.CVaRPG,
               "maskable_cvar_pg": sb3_cvar.MaskableCVaRPG, "ppo": PPO, "ppo_mask": MaskablePPO}  # fmt: skip
    if algo not in classes:
        return math.nan
    model = classes[algo].load(model_path, device="cpu")
    kwargs = {key: type_value(value) for key, value in env_kwargs.items()}
    return float(return_distribution(row_env, model, deterministic=deterministic, **kwargs).cvar(alpha))


def type_value(value: object) -> object:
    """An env keyword value as RL Zoo's ``--env-kwargs`` parses it (``"0.88"`` -> 0.88), others unchanged."""
    if isinstance(value, str):
        try:
            return json.loads(value)
        except json.JSONDecodeError:
            return value
    return value


def collect(
    manifest: Sequence[dict],
    runs_dir: Path,
    recorded: tuple[pd.DataFrame, pd.DataFrame] | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    One row per run of every started block (unfinished runs with ``status`` ``"not run"``), and the curves.

    :param manifest: The started blocks.
    :param runs_dir: Root of the blocks' runs.
    :param recorded: ``(evaluation, curves)`` of runs finished elsewhere (``recorded_runs()``), used for a run whose
        folder is not under ``runs_dir``; ``None``: none.
    :return: ``(evaluation, curves)``.
    """
    recorded_rows, recorded_curves = recorded if recorded is not None else (pd.DataFrame(), pd.DataFrame())
    recorded_keys = recorded_keys_of(recorded_rows)
    rows, curves = [], []
    for entry in manifest:
        row = ROWS[entry["row"]]
        alpha = ENV_ALPHA[row.env]
        for seed in entry["seeds"]:
            run = row.run(seed)
            base = {"row": row.name, "env": row.env, "algo": row.algo, "variant": run.variant, "block": entry["block"],
                    "seed": seed, "yaml_hash": entry["yaml_hash"], "alpha": alpha}  # fmt: skip
            folder = run.directory(runs_dir)
            done = json.loads((folder / "done.json").read_text()) if is_done(run, runs_dir) else None
            logs = RunLogs(folder, row.env, row.algo, run.variant, seed, done) if done else None
            analysed = analyse_run(logs) if logs is not None else None
            if analysed is None and (row.name, entry["block"], seed) in recorded_keys:
                rows.append(_of_run(recorded_rows, row.name, entry["block"], seed).iloc[0].to_dict())
                if not recorded_curves.empty:
                    curves.append(_of_run(recorded_curves, row.name, entry["block"], seed))
                continue
            if analysed is None:
                rows.append({**base, "status": "not run"})
                continue
            summary, curve = analysed
            assert logs is not None and logs.zoo_dir is not None
            zoo_dir = logs.zoo_dir
            kwargs = dict(row.env_kwargs)
            reused = recorded_exact_of(recorded_rows, base, summary)
            same = recorded_same_run(recorded_rows, base, summary)
            # The CPU time of the run's first training, not of a rebuild of it.
            cpu_time = done.get("cpu_time_s", math.nan) if same is None else same.get("cpu_time_s", math.nan)
            exact = exact_columns(row.env, row.algo, zoo_dir, kwargs, alpha, reused)
            rows.append({
                **base, "status": "done", "env_steps": summary["env_steps"],
                "last10_batch_cvar": summary["last10_batch_cvar"], "final_batch_cvar": summary["final_batch_cvar"],
                "success": bool(summary["last10_batch_cvar"] >= row.threshold),
                **exact,
                "optimum": summary["optimum"], "cpu_time_s": cpu_time,
            })  # fmt: skip
            curves.append(
                curve.assign(row=row.name, block=entry["block"])[["row", "block", "seed", "update", "env_steps", "batch_cvar"]]
            )
    evaluation = pd.DataFrame(rows)
    curve_frame = pd.concat(curves, ignore_index=True) if curves else pd.DataFrame()
    return evaluation, curve_frame
