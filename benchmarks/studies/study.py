"""Return Capping training study (issue 9): one change at a time from SB3's PPO defaults, several seeds per arm.

Each arm is a set of RL Zoo ``-params`` overrides of the shipped YAML row (the options of
:mod:`sb3_cvar.common.training` and a few SB3 arguments). Every (arm, env, algo, seed) is an ordinary run of
``benchmarks.runner.grid`` under ``benchmarks/runs/study/<arm>/`` (resumable: finished runs are skipped), so the
summary and per-update curves come from :mod:`benchmarks.analysis.metrics`, as for the paper's grid.

This module runs the arms and promotes an arm's runs into the grid; the arms, as data, are in
:mod:`benchmarks.studies.study_arms`, the items they share in :mod:`benchmarks.studies.study_params`, the tables and
figures in :mod:`benchmarks.studies.study_report`. The selection rules, fixed session by session before
the runs they govern, and why each arm was added are in ``benchmarks/study_protocol.md``; what the runs found is in
``benchmarks/RESULTS.md`` (its training-study section, from ``benchmarks/study_findings.md``).

Examples::

    python -m benchmarks.studies.study --envs CappedGuardedMazeDiscrete-v0 --arms all --seeds 0 1 2 3 4
    python -m benchmarks.studies.study --envs CappedAutonomousVehicle-v0 --algo maskable_capped_ppo \
        --arms sb3_default reference
    python -m benchmarks.studies.study --table-only        # rewrite results/study.{csv,md} from the runs on disk

``--update-results`` writes ``benchmarks/results/study.csv`` (one row per run), ``study_curves.csv`` (per-update
batch CVaR) and ``study.md``, after every finished run; without it the table is only printed.
"""

from __future__ import annotations

import argparse
import ast
import shutil
import sys
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from benchmarks.analysis.logs import RunLogs, discover
from benchmarks.paths import RESULTS_DIR, RUNS_DIR, STUDY_DIR
from benchmarks.runner.run import Run, is_done, run_one, yaml_rows
from benchmarks.studies.arms import Arm
from benchmarks.studies.study_arms import ARMS
from benchmarks.studies.study_params import SB3_OPTIONS, SB3_TRAINING
from benchmarks.studies.study_report import write_tables

__all__ = ["arm_params", "config_mismatch", "main", "promote"]

#: The algorithms with :mod:`sb3_cvar.common.training`'s options (the arms set them).
TRAINING_ALGOS = ("capped_ppo", "maskable_capped_ppo", "cvar_ppo", "maskable_cvar_ppo")


def arm_params(arm: Arm) -> tuple[str, ...]:
    """
    :param arm: An arm of the study (:data:`~benchmarks.studies.study_arms.ARMS`).
    :return: The RL Zoo ``-params`` items of the arm's runs: :data:`SB3_TRAINING`, then the arm's own items, with
        their ``training_options:`` items folded into one (each changes the fields it names, in order) and their
        ``callback:`` items into the last one, both at the end.
    :raises ValueError: For a ``retired`` arm.
    """
    if arm.retired is not None:
        raise ValueError(f"arm {arm.name} cannot be run again: {arm.retired}")
    kept: list[str] = []
    fields: dict[str, Any] = {}
    callbacks = "[]"
    for item in (*SB3_TRAINING, *arm.params):
        key, _, value = item.partition(":")
        if key == "training_options":
            fields.update(ast.literal_eval(value))
        elif key == "callback":
            callbacks = value
        else:
            kept.append(item)
    return (*kept, f"training_options:{fields!r}", f"callback:{callbacks}")


#: What a run's config holds when a YAML row leaves these keys out (SB3's update, no callback, SB3's PPO values).
_IMPLICIT: dict[str, Any] = {"training_options": None, "callback": [], "vf_coef": 0.5, "target_kl": None}


def _normalised(config: dict) -> dict:
    """A config with the implicit defaults made explicit (strings compared without spacing differences; training
    options with every field, ``None`` as SB3's)."""
    merged = {**_IMPLICIT, **config}
    merged["training_options"] = {**SB3_OPTIONS, **(merged["training_options"] or {})}
    return {key: " ".join(value.split()) if isinstance(value, str) else value for key, value in merged.items()}


def config_mismatch(run: RunLogs, row: dict) -> dict[str, tuple[Any, Any]]:
    """
    Where a finished run's resolved hyperparameters (its ``config.yml``) differ from a YAML row.

    :param run: The run.
    :param row: The YAML row (``hyperparams/<algo>.yml[env]``).
    :return: ``{key: (run's value, row's value)}``; empty when the run is a run of that row.
    """
    have, want = _normalised(run.config()), _normalised(row)
    return {key: (have.get(key), want.get(key)) for key in sorted(set(have) | set(want)) if have.get(key) != want.get(key)}


def promote(
    arm: str,
    envs: Sequence[str],
    algo: str,
    runs_dir: Path = RUNS_DIR,
    study_dir: Path = STUDY_DIR,
    rows: dict | None = None,
) -> list[Path]:
    """
    Copy an arm's finished runs into the grid's layout once the shipped YAML row carries the arm's settings, so that
    ``python -m benchmarks.analysis.metrics --merge`` counts them as runs of the shipped row. A run whose resolved
    hyperparameters differ from the row in any key is refused (the differences are printed); a grid run of the same
    (env, algo, variant, seed) is replaced.

    :param arm: A key of :data:`ARMS`.
    :param envs: Env ids.
    :param algo: RL Zoo algorithm name.
    :param runs_dir: The grid's runs folder.
    :param study_dir: The study's runs folder (one folder per arm).
    :param rows: The YAML rows by env id (``None``: this package's ``hyperparams/<algo>.yml``).
    :return: The grid folders written.
    """
    written = []
    rows = yaml_rows(algo) if rows is None else rows
    for run in discover(study_dir / arm):
        if run.env not in envs or run.algo != algo or run.done is None or run.zoo_dir is None:
            continue
        if run.env not in rows:
            print(f"{run.root}: no {run.env} row in hyperparams/{algo}.yml, not promoted")
            continue
        mismatch = config_mismatch(run, rows[run.env])
        if mismatch:
            print(f"{run.root}: differs from the shipped row, not promoted: {mismatch}")
            continue
        target = runs_dir / run.env / run.algo / run.variant / run.root.name
        if target.exists():
            print(f"replacing {target}")
            shutil.rmtree(target)
        shutil.copytree(run.root, target)
        written.append(target)
    return written


def _runs(envs: Sequence[str], algo: str, arms: Sequence[str], seeds: Sequence[int], env_kwargs: tuple) -> list:
    return [(arm, Run(env, algo, seed, env_kwargs=env_kwargs)) for seed in seeds for arm in arms for env in envs]


def main(argv: Sequence[str] | None = None) -> int:
    """
    Command-line entry point.

    :param argv: Arguments (``sys.argv[1:]`` when ``None``).
    :return: 0 when every requested run finished.
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", nargs="+", default=["CappedGuardedMazeDiscrete-v0"])
    parser.add_argument("--algo", default="capped_ppo")
    parser.add_argument("--arms", nargs="+", default=["all"], help=f"'all' or some of {list(ARMS)}")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--env-kwargs", nargs="+", default=[], metavar="KEY:VALUE")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--table-only", action="store_true", help="train nothing, only summarise the runs on disk")
    parser.add_argument("--update-results", action="store_true", help="write benchmarks/results/study.{csv,md}")
    parser.add_argument("--promote", metavar="ARM", help="copy ARM's finished runs of --envs/--algo into the grid "
                        "layout when they match the shipped YAML row (then run "
                        "benchmarks.analysis.metrics --merge)")  # fmt: skip
    args = parser.parse_args(argv)
    arms = list(ARMS) if args.arms == ["all"] else args.arms
    if args.algo not in TRAINING_ALGOS:
        parser.error(f"--algo must be one of {list(TRAINING_ALGOS)} (the algorithms with the training options)")
    unknown = [arm for arm in arms if arm not in ARMS]
    if unknown:
        parser.error(f"unknown arms {unknown}; known: {list(ARMS)}")
    env_kwargs = tuple(tuple(item.split(":", 1)) for item in args.env_kwargs)
    if args.promote:
        if args.promote not in ARMS:
            parser.error(f"unknown arm {args.promote!r}; known: {list(ARMS)}")
        written = promote(args.promote, args.envs, args.algo)
        print(f"promoted {len(written)} runs" + "".join(f"\n  {path}" for path in written))
        return 0
    failures = 0
    if not args.table_only:
        todo = [(arm, run) for arm, run in _runs(args.envs, args.algo, arms, args.seeds, env_kwargs)
                if not is_done(run, STUDY_DIR / arm)]  # fmt: skip
        print(f"study: {len(todo)} runs to do", flush=True)
        with ThreadPoolExecutor(max_workers=max(1, args.workers)) as pool:
            futures = {
                pool.submit(run_one, run, STUDY_DIR / arm, None, arm_params(ARMS[arm])): (arm, run) for arm, run in todo
            }
            for finished, future in enumerate(as_completed(futures), 1):
                arm, run = futures[future]
                record = future.result()
                failures += record.get("returncode") not in (0, None)
                print(f"{arm} {run.env} {run.variant} seed {run.seed}: rc={record.get('returncode')} "
                      f"in {record.get('wall_time_s', 0):.0f}s", flush=True)  # fmt: skip
                if args.update_results and finished < len(futures):
                    # After every finished run (the last one's are written below), so that a machine stopped
                    # mid-study loses only the runs in progress.
                    write_tables(RESULTS_DIR, write=True)
    text = write_tables(RESULTS_DIR, write=args.update_results)
    if text is None:
        print("no finished study runs yet")
        return 1 if failures else 0
    print(text)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
