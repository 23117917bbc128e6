"""Fresh-seed evaluation blocks: every shipped row, frozen, run once on seeds no one chose.

The protocol is ``benchmarks/evaluation.md``: a row, frozen, runs once on a *block* of 10 seeds no row chose
(1000-1009, then 2000-2009 for a revised row, ...); every run is reported; the headline is each row's latest block.

Commands::

    python -m benchmarks.evaluation.blocks run --rows discrete_maze_masked vehicle_masked   # each row's block, resumably
    python -m benchmarks.evaluation.blocks run --rows discrete_maze_masked --block 2000
    python -m benchmarks.evaluation.blocks collect     # results/evaluation.csv, evaluation_curves.csv, evaluation.md
    python -m benchmarks.evaluation.blocks list        # the rows, their criteria and the blocks each has used
    python -m benchmarks.evaluation.blocks plan        # the runs left of every row's block, with estimated CPU time
    python -m benchmarks.evaluation.blocks figures     # results/paper_figures.md and its PNGs, from evaluation.csv

The committed ``results/evaluation.csv`` and ``evaluation_curves.csv`` are the record of finished runs: a run they
hold as done is never run again (its folder under ``benchmarks/blocks/`` may be on another machine), and ``collect``
keeps their rows for runs whose folders are not here.

``run`` records the block in ``results/blocks.json`` before its first run: the row's YAML entry as it was, its
hash and the commit. Resuming a block whose row has changed since is an error (a revised row takes the next block);
so is a block below 1000. Runs are ordinary ``benchmarks.runner.grid`` runs under ``benchmarks/blocks/``; rows whose
env has an exact solver (``sb3_cvar.exact``) run with RL Zoo's CVaR evaluation on (its ``best_model.zip``), which
leaves the training run unchanged (the callbacks evaluate on their own random streams).
"""

from __future__ import annotations

import argparse
import fcntl
import hashlib
import json
import subprocess
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

import pandas as pd

from benchmarks.evaluation import paper_figures
from benchmarks.evaluation.collect import collect as collect_blocks
from benchmarks.evaluation.collect import rebuilt_matches, recorded_keys_of
from benchmarks.evaluation.plan import remaining, remaining_markdown
from benchmarks.evaluation.rows import BLOCK_SIZE, FIRST_BLOCK, ROWS, EvalRow
from benchmarks.evaluation.table import headline_markdown, history_markdown, latest_of, summarise
from benchmarks.paths import BLOCKS_DIR, REPO_ROOT, RESULTS_DIR
from benchmarks.runner.run import Run, is_done, run_one, yaml_rows

__all__ = [
    "MANIFEST",
    "block_seeds",
    "collect",
    "main",
    "next_block",
    "read_manifest",
    "recorded_runs",
    "row_hash",
    "same_row",
    "start_block",
    "write_outputs",
]

#: The record of every block started: its row's YAML entry as it was, the entry's hash, the commit.
MANIFEST = RESULTS_DIR / "blocks.json"


def block_seeds(block: int, size: int = BLOCK_SIZE, least: int = BLOCK_SIZE) -> list[int]:
    """
    The seeds of a block.

    :param block: Its first seed, a multiple of 1000, at least 1000.
    :param size: Seeds per block.
    :param least: The fewest seeds allowed (a row's ``least_block_size``: 10 for a row with a target, 5 for a line
        that only a figure draws).
    :raises ValueError: For a selection seed (below 1000), a block not on a multiple of 1000, or too few seeds.
    """
    if block < FIRST_BLOCK or block % FIRST_BLOCK != 0:
        raise ValueError(f"block must be a multiple of {FIRST_BLOCK} and >= {FIRST_BLOCK} (seeds below it are for "
                         f"selection), got {block!r}")  # fmt: skip
    if not least <= size < FIRST_BLOCK:
        raise ValueError(f"size must be in [{least}, {FIRST_BLOCK}), got {size!r}")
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
    Whether a block's row is the YAML row now: the same hash (:func:`row_hash`).

    :param entry: The block's ``blocks.json`` entry.
    :param row_now: The row's mapping in ``hyperparams/<algo>.yml`` now.
    """
    return entry["yaml_hash"] == row_hash(row_now)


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


def _git_commit() -> str:
    out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO_ROOT, capture_output=True, text=True, check=False)
    return out.stdout.strip() or "unknown"


def start_block(row: EvalRow, block: int | None, size: int | None = None, path: Path | None = None) -> dict:
    """
    The manifest entry of the row's block: a new one for a new block (written to ``blocks.json`` at once), or the
    existing one to resume, after checking that the row has not changed since it started.

    :param row: The row.
    :param block: Its first seed; ``None``: the row's latest block if the row is unchanged since it started (resumed,
        or nothing to do), else the next unused block (an error while the latest block is unfinished).
    :param size: Seeds of a new block (default: the row's ``block_size``).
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
            or (row.name, latest["block"], seed) in recorded_keys_of(recorded_runs(path.parent)[0])
            for seed in latest["seeds"]
        ):
            raise ValueError(
                f"{row.name}: hyperparams/{row.algo}.yml's {row.env} row has changed while its block "
                f"{latest['block']} is unfinished; finish that block with the row it started with, or start the "
                f"revised row's block explicitly (--block {next_block(row.name, manifest)})"
            )
    if block is None:
        block = next_block(row.name, manifest)
    seeds = block_seeds(block, row.block_size if size is None else size, row.least_block_size)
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
    with path.with_name(path.name + ".lock").open("w") as lock:  # two `run` commands started at once: both entries kept
        fcntl.flock(lock, fcntl.LOCK_EX)
        current = read_manifest(path)
        if not any(other["row"] == row.name and other["block"] == block for other in current):
            path.write_text(json.dumps({"blocks": [*current, entry]}, indent=1, default=str) + "\n")
    return entry


def collect(
    manifest: Sequence[dict],
    runs_dir: Path | None = None,
    recorded: tuple[pd.DataFrame, pd.DataFrame] | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    One row per run of every started block (unfinished runs with ``status`` ``"not run"``), and the curves
    (:func:`benchmarks.evaluation.collect.collect`).

    :param manifest: The started blocks.
    :param runs_dir: Root of the blocks' runs (default: ``benchmarks/blocks``).
    :param recorded: ``(evaluation, curves)`` of runs finished elsewhere (``recorded_runs()``); ``None``: none.
    :return: ``(evaluation, curves)``.
    """
    return collect_blocks(manifest, blocks_dir() if runs_dir is None else runs_dir, recorded)


def _block_todo(row: EvalRow, entry: dict) -> list[tuple[EvalRow, Run]]:
    """The runs of a started block that are neither done here nor recorded as done elsewhere."""
    runs = [row.run(seed) for seed in entry["seeds"]]
    print(f"{row.name}: block {entry['block']} (seeds {entry['seeds'][0]}-{entry['seeds'][-1]}, row {entry['yaml_hash']})")
    recorded = recorded_keys_of(recorded_runs(MANIFEST.parent)[0])
    here = blocks_dir()
    elsewhere = [run.seed for run in runs if (row.name, entry["block"], run.seed) in recorded and not is_done(run, here)]
    if elsewhere:
        print(f"{row.name}: seeds {elsewhere} are done in results/evaluation.csv (run elsewhere); not run again")
    return [(row, run) for run in runs if not is_done(run, here) and run.seed not in elsewhere]


def _todo(names: Sequence[str], block: int | None, size: int | None, ray: bool) -> tuple[list, dict]:
    """
    The runs to do for the rows ``names`` (their blocks started if new), and the recorded source runs of their
    dependent runs (``start_from``): those not here are trained again, only to give a dependent run its model.
    """
    todo: list[tuple[EvalRow, Run]] = []
    recorded_sources: dict[Run, tuple[EvalRow, dict]] = {}
    for name in names:
        row = ROWS[name]
        entry = start_block(row, block, size)
        source, dependents = row.start_from, _block_todo(row, entry)
        if source is not None:  # the runs it starts from: the same block of their own row, run first
            if ray:
                raise SystemExit(f"{name} starts from {source.name}'s models, which a Ray worker does not have; run it here")
            source_entry = start_block(source, entry["block"], len(entry["seeds"]))
            todo += [item for item in _block_todo(source, source_entry) if item not in todo]
            # A source run recorded elsewhere has no model here: trained again (its record is kept). Every recorded
            # source is checked against its record before a dependent run starts from its model.
            recorded = recorded_keys_of(recorded_runs(MANIFEST.parent)[0])
            for _, run in dependents:
                key, item = (source.name, source_entry["block"], run.seed), (source, source.run(run.seed))
                if key in recorded:
                    recorded_sources[item[1]] = (source, source_entry)
                    if not is_done(item[1], blocks_dir()) and item not in todo:
                        todo.append(item)
        todo += dependents
    return todo, recorded_sources


def _differs_from_record(source: EvalRow, entry: dict, run: Run) -> bool:
    """Whether a source run trained again here is not its recorded run; if so its ``done.json`` is set aside, so
    that ``collect`` keeps the record and no dependent run starts from it."""
    if rebuilt_matches(source, entry, run.seed, blocks_dir(), recorded_runs(MANIFEST.parent)[0]):
        return False
    folder = run.directory(blocks_dir())
    (folder / "done.json").rename(folder / "done.rebuild_differs.json")
    return True


def _run(args: argparse.Namespace) -> int:
    unknown = [name for name in args.rows if name not in ROWS]
    if unknown:
        raise SystemExit(f"unknown rows {unknown}; known: {sorted(ROWS)}")
    todo, recorded_sources = _todo(args.rows, args.block, args.size, args.ray is not None)
    differs: dict[Run, bool] = {}
    # Seed by seed across rows, so that a stopped session leaves every row part-way rather than one row untouched;
    # a run that starts from another waits for the first wave to end.
    todo.sort(key=lambda item: (item[1].start_from is not None, item[1].seed))
    print(f"{len(todo)} runs to do with {args.workers} workers", flush=True)
    failures = 0
    rows = {run: row for row, run in todo}

    def report(run: Run, record: dict) -> None:
        nonlocal failures
        status = "skipped" if record.get("skipped") else ("ok" if record["returncode"] == 0 else "FAILED")
        failures += status == "FAILED"
        print(f"{rows[run].name} seed {run.seed}: {status} in {record['wall_time_s']:.0f}s", flush=True)

    if args.ray is not None:
        from benchmarks.runner.ray_runner import run_on_ray  # Ray is an optional extra: imported only when asked for

        freqs = {run: row.zoo_eval_freq for row, run in todo}
        run_on_ray([run for _, run in todo], blocks_dir(), args.ray, args.n_timesteps, (), freqs, on_result=report)
        return 1 if failures else 0
    for wave in (False, True):  # first the runs that start from scratch, then those that start from one of them
        batch = [(row, run) for row, run in todo if (run.start_from is not None) == wave]
        waiting = [(row, run) for row, run in batch if wave and not is_done(run.start_from, blocks_dir())]
        for row, run in waiting:
            print(f"{row.name} seed {run.seed}: not started, the run it starts from is not done here", flush=True)
        checked = [(row, run) for row, run in batch if run.start_from in recorded_sources and (row, run) not in waiting]
        for row, run in checked:
            source, source_entry = recorded_sources[run.start_from]
            if run.start_from not in differs:
                differs[run.start_from] = _differs_from_record(source, source_entry, run.start_from)
            if differs[run.start_from]:
                print(f"{row.name} seed {run.seed}: not started, {source.name}'s seed {run.seed} trained again here "
                      f"is not its recorded run (other floating point?)", flush=True)  # fmt: skip
                waiting.append((row, run))
        failures += len(waiting)
        with ThreadPoolExecutor(max_workers=max(1, args.workers)) as pool:
            futures = {pool.submit(run_one, run, blocks_dir(), args.n_timesteps, (), row.zoo_eval_freq): run
                       for row, run in batch if (row, run) not in waiting}  # fmt: skip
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
    history = summarise(evaluation, manifest, every_block=True)
    table = latest_of(history)
    generated = "<!-- Generated by `python -m benchmarks.evaluation.blocks collect`. -->"
    lines = ["# Fresh-seed evaluation blocks", "", generated, ""]
    body = [*headline_markdown(table), "", *history_markdown(history)]
    (results_dir / "evaluation.md").write_text("\n".join([*lines, *body, ""]))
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
    run.add_argument("--size", type=int, default=None, help="seeds of a new block (default: the row's block size)")
    run.add_argument("--workers", type=int, default=2, help="parallel training processes (one per core)")
    run.add_argument("--ray", metavar="ADDRESS", default=None, help="run on a Ray cluster (as benchmarks.runner.grid --ray)")
    run.add_argument("-n", "--n-timesteps", type=int, default=None, help=argparse.SUPPRESS)  # smoke tests only
    commands.add_parser("collect", help="write results/evaluation.csv, evaluation_curves.csv and evaluation.md")
    commands.add_parser("figures", help="draw the paper's figures from the committed results/evaluation.csv alone")
    commands.add_parser("list", help="the rows and the blocks each has used")
    commands.add_parser("plan", help="the runs left of every row's block, with estimated CPU time")
    args = parser.parse_args(argv)
    if args.command == "run":
        return _run(args)
    if args.command == "collect":
        print("\n".join(headline_markdown(write_outputs())))
        return 0
    if args.command == "figures":
        print(paper_figures.write(RESULTS_DIR))
        return 0
    manifest = read_manifest()
    if args.command == "plan":
        summary = RESULTS_DIR / "summary.csv"
        selection = pd.read_csv(summary) if summary.exists() else None
        print("\n".join(remaining_markdown(remaining(manifest, recorded_runs()[0], selection))))
        return 0
    for name, row in ROWS.items():
        used = [str(entry["block"]) for entry in manifest if entry["row"] == name]
        print(f"{name}: {row.env} {row.algo} {row.run(0).variant}; {row.criterion}; target {row.target}; "
              f"blocks {', '.join(used) or 'none'}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
