"""Fresh-seed evaluation blocks: every shipped row, frozen, run once on seeds no one chose.

The protocol is ``benchmarks/evaluation.md``: a row, frozen, runs once on a *block* of 10 seeds no row chose
(1000-1009, then 2000-2009 for a revised row, ...); every run is reported; the headline is each row's latest block.

Commands::

    python -m benchmarks.evaluate run --rows discrete_maze_masked vehicle_masked   # each row's block, resumably
    python -m benchmarks.evaluate run --rows discrete_maze_masked --block 2000
    python -m benchmarks.evaluate collect     # results/evaluation.csv, evaluation_curves.csv, evaluation.md
    python -m benchmarks.evaluate list        # the rows, their criteria and the blocks each has used

The committed ``results/evaluation.csv`` and ``evaluation_curves.csv`` are the record of finished runs: a run they
hold as done is never run again (its folder under ``benchmarks/blocks/`` may be on another machine), and ``collect``
keeps their rows for runs whose folders are not here.

``run`` records the block in ``results/blocks.json`` before its first run: the row's YAML entry as it was, its
hash and the commit. Resuming a block whose row has changed since is an error (a revised row takes the next block);
so is a block below 1000. Runs are ordinary ``benchmarks.run_grid`` runs under ``benchmarks/blocks/``; rows whose
env has an exact solver (``sb3_cvar.exact``) run with RL Zoo's CVaR evaluation on (its ``best_model.zip``), which
leaves the training run unchanged (the callbacks evaluate on their own random streams).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import subprocess
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

import pandas as pd

if __package__ in (None, ""):  # run as a script: make ``benchmarks`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks import paper_figures
from benchmarks.evaluation_rows import EXACT_ENVS, ROWS, EvalRow
from benchmarks.evaluation_table import headline_markdown, summarise, wilson_interval
from benchmarks.legacy_params import translate_row
from benchmarks.logs import RunLogs
from benchmarks.run_grid import REPO_ROOT, Run, is_done, run_one, yaml_rows
from benchmarks.stats import ENV_ALPHA
from benchmarks.summary import analyse_run

__all__ = [
    "BLOCK_SIZE",
    "ROWS",
    "EvalRow",
    "block_seeds",
    "collect",
    "headline_markdown",
    "main",
    "next_block",
    "row_hash",
    "summarise",
    "wilson_interval",
]

BLOCKS_DIR = REPO_ROOT / "benchmarks" / "blocks"
RESULTS_DIR = REPO_ROOT / "benchmarks" / "results"
MANIFEST = RESULTS_DIR / "blocks.json"
BLOCK_SIZE = 10
#: Seeds below this are for selection (screens, studies); blocks start at multiples of it.
FIRST_BLOCK = 1000


def block_seeds(block: int, size: int = BLOCK_SIZE) -> list[int]:
    """
    The seeds of a block.

    :param block: Its first seed, a multiple of 1000, at least 1000.
    :param size: Seeds per block (at least 10).
    :raises ValueError: For a selection seed (below 1000), a block not on a multiple of 1000, or fewer than 10 seeds.
    """
    if block < FIRST_BLOCK or block % FIRST_BLOCK != 0:
        raise ValueError(f"block must be a multiple of {FIRST_BLOCK} and >= {FIRST_BLOCK} (seeds below it are for "
                         f"selection), got {block!r}")  # fmt: skip
    if not BLOCK_SIZE <= size < FIRST_BLOCK:
        raise ValueError(f"size must be in [{BLOCK_SIZE}, {FIRST_BLOCK}), got {size!r}")
    return list(range(block, block + size))


def row_hash(entry: dict) -> str:
    """
    Hash of a YAML row (its entry as ``yaml.safe_load`` reads it), key order ignored: what "frozen" means.

    :param entry: The row's mapping.
    """
    text = json.dumps(entry, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def same_row(entry: dict, row_now: dict) -> bool:
    """
    Whether a block's row is the YAML row now: the same hash, or the same row once the words of the package's earlier
    vocabulary it was recorded in are translated (:func:`benchmarks.legacy_params.translate_row`, one for one; a
    row whose words alone changed trains to the last bit as before: ``tests/test_behaviour_unchanged.py``).

    :param entry: The block's ``blocks.json`` entry.
    :param row_now: The row's mapping in ``hyperparams/<algo>.yml`` now.
    """
    now = row_hash(row_now)
    return entry["yaml_hash"] == now or row_hash(translate_row(entry["yaml_row"])) == now


def read_manifest(path: Path | None = None) -> list[dict]:
    """
    The blocks started so far, in order (``[]`` before the first).

    :param path: ``blocks.json`` (default: ``results/blocks.json``).
    """
    path = MANIFEST if path is None else path
    return json.loads(path.read_text())["blocks"] if path.is_file() else []


def next_block(row: str, manifest: Sequence[dict]) -> int:
    """
    The first block this row has not used.

    :param row: The row's name.
    :param manifest: The started blocks.
    """
    used = {entry["block"] for entry in manifest if entry["row"] == row}
    block = FIRST_BLOCK
    while block in used:
        block += FIRST_BLOCK
    return block


def blocks_dir() -> Path:
    """Root of the blocks' runs (``BLOCKS_DIR``, read at call time so that tests can move it)."""
    return BLOCKS_DIR


def recorded_runs(results_dir: Path | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    The finished runs of the committed record (``evaluation.csv``'s ``status == "done"`` rows) and their curves.

    :param results_dir: Folder of the committed results (default: ``benchmarks/results``).
    :return: ``(evaluation, curves)``, empty frames when there is no record yet.
    """
    results_dir = RESULTS_DIR if results_dir is None else results_dir
    paths = results_dir / "evaluation.csv", results_dir / "evaluation_curves.csv"
    evaluation, curves = (pd.read_csv(path) if path.is_file() else pd.DataFrame() for path in paths)
    if evaluation.empty:
        return evaluation, curves
    return evaluation[evaluation["status"] == "done"].reset_index(drop=True), curves


def _recorded_keys(recorded: pd.DataFrame) -> set[tuple[str, int, int]]:
    if recorded.empty:
        return set()
    return {(str(r), int(b), int(s)) for r, b, s in zip(recorded["row"], recorded["block"], recorded["seed"], strict=True)}


def _git_commit() -> str:
    out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO_ROOT, capture_output=True, text=True, check=False)
    return out.stdout.strip() or "unknown"


def start_block(row: EvalRow, block: int | None, size: int = BLOCK_SIZE, path: Path | None = None) -> dict:
    """
    The manifest entry of the row's block: a new one for a new block (written to ``blocks.json`` at once), or the
    existing one to resume, after checking that the row has not changed since it started.

    :param row: The row.
    :param block: Its first seed; ``None``: the row's latest block if the row is unchanged since it started (resumed,
        or nothing to do), else the next unused block (an error while the latest block is unfinished).
    :param size: Seeds of a new block.
    :param path: ``blocks.json`` (default: ``results/blocks.json``).
    :raises ValueError: For a selection seed, or a block whose YAML row has changed since it started.
    """
    path = MANIFEST if path is None else path
    entry_now = yaml_rows(row.algo).get(row.env)
    if entry_now is None:
        raise ValueError(f"{row.name}: hyperparams/{row.algo}.yml has no row for {row.env}")
    manifest = read_manifest(path)
    mine = [entry for entry in manifest if entry["row"] == row.name]
    if block is None and mine:
        latest = mine[-1]
        if same_row(latest, entry_now):
            block = latest["block"]  # the frozen row has its block: resume it (or nothing left to do)
        elif not all(
            is_done(row.run(seed), blocks_dir())
            or (row.name, latest["block"], seed) in _recorded_keys(recorded_runs(path.parent)[0])
            for seed in latest["seeds"]
        ):
            raise ValueError(
                f"{row.name}: hyperparams/{row.algo}.yml's {row.env} row has changed while its block "
                f"{latest['block']} is unfinished; finish that block with the row it started with, or start the "
                f"revised row's block explicitly (--block {next_block(row.name, manifest)})"
            )
    if block is None:
        block = next_block(row.name, manifest)
    seeds = block_seeds(block, size)
    existing = next((entry for entry in mine if entry["block"] == block), None)
    if existing is not None:
        if not same_row(existing, entry_now):
            raise ValueError(
                f"{row.name}: hyperparams/{row.algo}.yml's {row.env} row has changed since block {block} started "
                f"(hash {existing['yaml_hash']}, now {row_hash(entry_now)}); a revised row takes the next unused "
                f"block ({next_block(row.name, manifest)})"
            )
        return existing
    entry = {
        "row": row.name, "env": row.env, "algo": row.algo, "env_kwargs": dict(row.env_kwargs), "block": block,
        "seeds": seeds, "yaml_hash": row_hash(entry_now), "yaml_row": entry_now, "commit": _git_commit(),
        "started_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "zoo_eval_freq": row.zoo_eval_freq,
    }  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"blocks": [*manifest, entry]}, indent=1, default=str) + "\n")
    return entry


def _exact_cvar(row_env: str, algo: str, model_path: Path, env_kwargs: dict, alpha: float) -> float:
    """Exact CVaR_α of a saved model's stochastic policy (``sb3_cvar.exact.return_distribution``), NaN if absent."""
    if row_env not in EXACT_ENVS or not model_path.is_file():
        return math.nan
    import sb3_cvar
    from sb3_cvar.exact import return_distribution

    classes = {"capped_ppo": sb3_cvar.CappedPPO, "maskable_capped_ppo": sb3_cvar.MaskableCappedPPO,
               "cvar_ppo": sb3_cvar.CVaRPPO, "maskable_cvar_ppo": sb3_cvar.MaskableCVaRPPO}  # fmt: skip
    if algo not in classes:
        return math.nan
    model = classes[algo].load(model_path, device="cpu")
    kwargs = {key: type_value(value) for key, value in env_kwargs.items()}
    return float(return_distribution(row_env, model, **kwargs).cvar(alpha))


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
    runs_dir: Path | None = None,
    recorded: tuple[pd.DataFrame, pd.DataFrame] | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    One row per run of every started block (unfinished runs with ``status`` ``"not run"``), and the curves.

    :param manifest: The started blocks.
    :param runs_dir: Root of the blocks' runs (default: ``benchmarks/blocks``).
    :param recorded: ``(evaluation, curves)`` of runs finished elsewhere (``recorded_runs()``), used for a run whose
        folder is not under ``runs_dir``; ``None``: none.
    :return: ``(evaluation, curves)``.
    """
    runs_dir = blocks_dir() if runs_dir is None else runs_dir
    recorded_rows, recorded_curves = recorded if recorded is not None else (pd.DataFrame(), pd.DataFrame())
    recorded_keys = _recorded_keys(recorded_rows)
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
            analysed = analyse_run(RunLogs(folder, row.env, row.algo, run.variant, seed, done)) if done else None
            if analysed is None and (row.name, entry["block"], seed) in recorded_keys:
                mine = (recorded_rows["row"] == row.name) & (recorded_rows["block"] == entry["block"])
                rows.append(recorded_rows[mine & (recorded_rows["seed"] == seed)].iloc[0].to_dict())
                if not recorded_curves.empty:
                    same = (recorded_curves["row"] == row.name) & (recorded_curves["block"] == entry["block"])
                    curves.append(recorded_curves[same & (recorded_curves["seed"] == seed)])
                continue
            if analysed is None:
                rows.append({**base, "status": "not run"})
                continue
            summary, curve = analysed
            zoo_dir = RunLogs(folder, row.env, row.algo, run.variant, seed, done).zoo_dir
            assert zoo_dir is not None
            kwargs = dict(row.env_kwargs)
            rows.append({
                **base, "status": "done", "env_steps": summary["env_steps"],
                "last10_batch_cvar": summary["last10_batch_cvar"], "final_batch_cvar": summary["final_batch_cvar"],
                "success": bool(summary["last10_batch_cvar"] >= row.threshold),
                "exact_cvar_final": _exact_cvar(row.env, row.algo, zoo_dir / f"{row.env}.zip", kwargs, alpha),
                "exact_cvar_best_model": _exact_cvar(row.env, row.algo, zoo_dir / "best_model.zip", kwargs, alpha),
                "optimum": summary["optimum"], "cpu_time_s": done.get("cpu_time_s", math.nan),
            })  # fmt: skip
            curves.append(
                curve.assign(row=row.name, block=entry["block"])[["row", "block", "seed", "update", "env_steps", "batch_cvar"]]
            )
    evaluation = pd.DataFrame(rows)
    curve_frame = pd.concat(curves, ignore_index=True) if curves else pd.DataFrame()
    return evaluation, curve_frame


def _run(args: argparse.Namespace) -> int:
    unknown = [name for name in args.rows if name not in ROWS]
    if unknown:
        raise SystemExit(f"unknown rows {unknown}; known: {sorted(ROWS)}")
    todo: list[tuple[EvalRow, Run]] = []
    for name in args.rows:
        row = ROWS[name]
        entry = start_block(row, args.block, args.size)
        runs = [row.run(seed) for seed in entry["seeds"]]
        print(f"{name}: block {entry['block']} (seeds {entry['seeds'][0]}-{entry['seeds'][-1]}, row {entry['yaml_hash']})")
        recorded = _recorded_keys(recorded_runs(MANIFEST.parent)[0])
        elsewhere = [
            run.seed for run in runs if (name, entry["block"], run.seed) in recorded and not is_done(run, blocks_dir())
        ]
        if elsewhere:
            print(f"{name}: seeds {elsewhere} are done in results/evaluation.csv (run elsewhere); not run again")
        todo += [(row, run) for run in runs if not is_done(run, blocks_dir()) and run.seed not in elsewhere]
    # Seed by seed across rows, so that a stopped session leaves every row part-way rather than one row untouched.
    todo.sort(key=lambda item: item[1].seed)
    print(f"{len(todo)} runs to do with {args.workers} workers", flush=True)
    failures = 0
    rows = {run: row for row, run in todo}

    def report(run: Run, record: dict) -> None:
        nonlocal failures
        status = "skipped" if record.get("skipped") else ("ok" if record["returncode"] == 0 else "FAILED")
        failures += status == "FAILED"
        print(f"{rows[run].name} seed {run.seed}: {status} in {record['wall_time_s']:.0f}s", flush=True)

    if args.ray is not None:
        from benchmarks.ray_runner import run_on_ray  # Ray is an optional extra: imported only when asked for

        freqs = {run: row.zoo_eval_freq for row, run in todo}
        run_on_ray([run for _, run in todo], blocks_dir(), args.ray, args.n_timesteps, (), freqs, on_result=report)
        return 1 if failures else 0
    with ThreadPoolExecutor(max_workers=max(1, args.workers)) as pool:
        futures = {pool.submit(run_one, run, blocks_dir(), args.n_timesteps, (), row.zoo_eval_freq): run for row, run in todo}
        for future in as_completed(futures):
            report(futures[future], future.result())
    return 1 if failures else 0


def write_outputs(results_dir: Path | None = None) -> pd.DataFrame:
    """
    Collect every started block and write ``evaluation.csv``, ``evaluation_curves.csv`` and ``evaluation.md``.

    :param results_dir: Folder of the committed results (default: ``benchmarks/results``).
    :return: The headline table.
    """
    results_dir = RESULTS_DIR if results_dir is None else results_dir
    manifest = read_manifest(results_dir / "blocks.json")
    evaluation, curves = collect(manifest, recorded=recorded_runs(results_dir))
    evaluation.to_csv(results_dir / "evaluation.csv", index=False)
    curves.to_csv(results_dir / "evaluation_curves.csv", index=False, float_format="%.4f")
    table = summarise(evaluation, manifest)
    lines = ["# Fresh-seed evaluation blocks", "", "<!-- Generated by `python -m benchmarks.evaluate collect`. -->", ""]
    (results_dir / "evaluation.md").write_text("\n".join([*lines, *headline_markdown(table), ""]))
    paper_figures.write(results_dir, table)  # the paper's figures drawn from the blocks (issue 28)
    return table


def main(argv: Sequence[str] | None = None) -> int:
    """
    Command-line entry point (see the module docstring).

    :param argv: Arguments (``sys.argv[1:]`` when ``None``).
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="run (or resume) blocks of the given rows")
    run.add_argument("--rows", nargs="+", required=True, help=f"rows: {', '.join(ROWS)}")
    run.add_argument(
        "--block", type=int, default=None, help="first seed of the block (default: the row's frozen block, or its next unused)"
    )
    run.add_argument("--size", type=int, default=BLOCK_SIZE, help="seeds of a new block")
    run.add_argument("--workers", type=int, default=2, help="parallel training processes (one per core)")
    run.add_argument("--ray", metavar="ADDRESS", default=None, help="run on a Ray cluster (as benchmarks.run_grid --ray)")
    run.add_argument("-n", "--n-timesteps", type=int, default=None, help=argparse.SUPPRESS)  # smoke tests only
    commands.add_parser("collect", help="write results/evaluation.csv, evaluation_curves.csv and evaluation.md")
    commands.add_parser("list", help="the rows and the blocks each has used")
    args = parser.parse_args(argv)
    if args.command == "run":
        return _run(args)
    if args.command == "collect":
        print("\n".join(headline_markdown(write_outputs())))
        return 0
    manifest = read_manifest()
    for name, row in ROWS.items():
        used = [str(entry["block"]) for entry in manifest if entry["row"] == name]
        print(f"{name}: {row.env} {row.algo} {row.run(0).variant}; {row.criterion}; target {row.target}; "
              f"blocks {', '.join(used) or 'none'}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
